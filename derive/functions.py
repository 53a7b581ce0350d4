"""The generated functions: names, inputs, outputs, as SymPy expressions.

This registry is the single source for code generation (derive/codegen.py)
and for the tests that compare compiled C against SymPy.  Names follow the
public C API of the README: ``rotor<j>_<quantity>`` and ``plant``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from . import model
from .failure import ROTORS
from .linearization import InnerLinearization


@dataclass(frozen=True)
class Signal:
    name: str
    symbols_or_expr: object   # tuple of symbols (inputs) or sympy Matrix (outputs)
    doc: str = ""

    @property
    def shape(self):
        if isinstance(self.symbols_or_expr, sp.MatrixBase):
            return tuple(self.symbols_or_expr.shape)
        return (len(self.symbols_or_expr), 1)


@dataclass(frozen=True)
class GeneratedFunction:
    name: str
    doc: str
    inputs: tuple
    outputs: tuple
    unit: str                          # C file stem the function lives in
    extra: dict = field(default_factory=dict)


PARAMS_IN = Signal("params", model.PARAMS, "[m, g, Ixx, Izz, l, d, kr, kt, IR, b]")


def failure_case_functions(rotor):
    """All functions of one failure case, in generation order."""
    il = InnerLinearization(rotor)
    fq = il.vehicle
    unit = f"rotor{rotor}"
    xh = Signal("xh", il.states, "[phi, theta, p, q, r - r_bar]")
    u_in = Signal("u", fq.inputs, "[" + ", ".join(fq.input_names) + "]")
    f_hat, G_hat, _h = il.model
    alpha, beta, coords = il.robust_linearizing_law
    A_r, B_r, C_r = il.jacobian_linearization

    def fn(quantity, doc, inputs, outputs):
        return GeneratedFunction(f"{unit}_{quantity}", doc, inputs, outputs, unit,
                                 {"rotor": rotor})

    M = sp.Matrix
    return [
        fn("drift", "drift f_hat(x_hat) of the inner model (Eqs. 23-24)",
           (xh, PARAMS_IN), (Signal("f_hat", f_hat),)),
        fn("input_matrix", "input matrix G_hat(x_hat) of the inner model (Eq. 24)",
           (xh, PARAMS_IN), (Signal("G_hat", G_hat),)),
        fn("decoupling", "decoupling matrix M(x_hat) (Eqs. 16, 25)",
           (xh, PARAMS_IN), (Signal("M", il.decoupling_matrix),)),
        fn("alpha", "robust linearizing law, alpha(x_hat) (Eq. 21a); u_hat = alpha + beta v",
           (xh, PARAMS_IN), (Signal("alpha", alpha),)),
        fn("beta", "robust linearizing law, beta(x_hat) (Eq. 21b)",
           (xh, PARAMS_IN), (Signal("beta", beta),)),
        fn("coords", "robust coordinates x_r = phi(x_hat) = T^-1 phi_c(x_hat) (Eq. 21c)",
           (xh, PARAMS_IN), (Signal("xr", coords),)),
        fn("coords_jacobian", "Jacobian d phi / d x_hat of the robust coordinates",
           (xh, PARAMS_IN), (Signal("J", coords.jacobian(il.states)),)),
        fn("linearization", "Jacobian linearization A_r, B_r, C_r (Eq. 26)",
           (PARAMS_IN,), (Signal("A", A_r), Signal("B", B_r), Signal("C", C_r))),
        fn("allocation", "rotor thrusts from u, f_j = 0 (Eq. 9 and analogues)",
           (u_in, PARAMS_IN), (Signal("f", fq.thrusts),)),
        fn("equilibrium", "spin rate r_bar of the spinning hover (Eq. 22a, sign derived)",
           (PARAMS_IN,), (Signal("r_bar", M([fq.r_bar])),)),
    ]


def plant_function():
    """The verification plant, with tan(theta) written sin(theta) sec(theta).

    sin and cos of theta already appear in Eq. 3 (psi' and the translational
    lines), so the tangent costs one shared division instead of a libm call:
    the world evaluates this plant eight times per controller sample.
    """
    x = Signal("x", model.STATE, "[phi, theta, psi, p, q, r, x, y, z, vx, vy, vz]")
    f = Signal("f", model.THRUSTS, "[f1, f2, f3, f4]")
    xdot = model.verification_plant().replace(sp.tan, lambda a: sp.sin(a) * sp.sec(a))
    return GeneratedFunction(
        "plant", "12-state verification model with gyroscopic moment (Sec. II.B, Eqs. 3, 5)",
        (x, f, PARAMS_IN), (Signal("xdot", xdot),), "plant")


def nominal_functions():
    """The no-failure case (derive/nominal.py): law and output rates."""
    from .nominal import nominal_linearization
    w, thrusts, h, rates, _det = nominal_linearization()
    x = Signal("x", model.STATE, "[phi, theta, psi, p, q, r, x, y, z, vx, vy, vz]")
    w_in = Signal("w", w, "[phi'', theta'', psi'', z''] commanded")
    return [
        GeneratedFunction("nominal_law", "healthy-quadrotor feedback linearization, thrusts for "
                          "(phi, theta, psi, z)'' = w", (x, w_in, PARAMS_IN),
                          (Signal("f", thrusts),), "nominal"),
        GeneratedFunction("nominal_outputs", "outputs (phi, theta, psi, z) and their rates L_f h",
                          (x, PARAMS_IN), (Signal("y", h), Signal("dy", rates)), "nominal"),
    ]


def all_functions():
    """Every generated function, grouped in C units, in a fixed order."""
    out = []
    for j in ROTORS:
        out.extend(failure_case_functions(j))
    out.append(plant_function())
    out.extend(nominal_functions())
    from .onboard import law_constants_function  # the onboard laws build on this module
    out.append(law_constants_function())
    return out
