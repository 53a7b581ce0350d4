"""The onboard laws: the flight controller's functions with constant k.

The onboard controller (runtime/rotorloss/csrc/rotorloss.h) evaluates, every
sample, the robust linearizing law (Eq. 21: alpha and beta in one function,
so that CSE shares their work), the allocation (Eq. 9 and analogues) and the
healthy vehicle's law and output rates (derive/nominal.py).  These are the
same mathematics as the regular functions of derive/functions.py, but every
parameter-only subexpression is replaced by an entry of one constant vector
k = law_constants(params), computed once in double (the ``law_constants``
unit of generated/), so that the per-sample code does no parameter
arithmetic.

Each entry of every output is brought to the canonical form of
derive/trig_normal.py, sum_i c_i(params) s_i(x): the exact cancellations
(sin^2 + cos^2 = 1, -1/d + 1/d) happen there, symbolically; each distinct
coefficient c_i (up to sign) becomes one entry of k; the only divisions left
are sec(phi), sec(theta) = 1 / cos, once per function.

The fault-tolerant laws take the sines and cosines of phi and theta as
inputs (``xt``: x_hat, then sin phi, cos phi, sin theta, cos theta; the
angles themselves enter the laws polynomially too): the same arithmetic, with the four
trigonometric calls left to the caller, which computes them once per sample
and, for the reflected frame of csrc/rotorloss.c, exactly from those of the
measured attitude without any call at all.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import model
from .failure import ROTORS
from .functions import GeneratedFunction, PARAMS_IN, Signal
from .linearization import InnerLinearization
from .nominal import nominal_linearization
from .trig_normal import normal_form, with_trig_inputs

ONBOARD_UNIT = "rl_laws"
CONSTANTS_UNIT = "law_constants"


@dataclass(frozen=True)
class Constant:
    """One entry of k: its symbol and its value as a function of params."""

    symbol: sp.Symbol
    value: sp.Expr

    @property
    def name(self):
        return self.symbol.name


class ConstantTable:
    """The layout of k, in order of first use; one entry per distinct coefficient up to sign."""

    def __init__(self):
        self.entries = []
        self._by_value = {}

    def term(self, coefficient):
        """``coefficient`` (parameter-only) as +-k_i, or as itself when it is a number."""
        if coefficient.is_Number:
            return coefficient
        sign = 1
        if coefficient.could_extract_minus_sign():
            sign, coefficient = -1, -coefficient
        hit = self._by_value.get(coefficient)
        if hit is None:
            hit = Constant(sp.Symbol(f"k{len(self.entries)}", real=True), coefficient)
            self.entries.append(hit)
            self._by_value[coefficient] = hit
        return sign * hit.symbol

    @property
    def symbols(self):
        return tuple(c.symbol for c in self.entries)

    @property
    def names(self):
        return tuple(c.name for c in self.entries)

    @property
    def layout(self):
        """[{"name": "k0", "value": "2*Ixx/l"}, ...] for manifest.json and the header."""
        return [{"name": c.name, "value": str(c.value)} for c in self.entries]

    @property
    def values(self):
        return sp.Matrix([c.value for c in self.entries])


def with_constants(expr, variables, table):
    """``expr`` as sum of +-k_i * monomial (derive/trig_normal.py), k_i entries of ``table``."""
    nf = normal_form(expr, list(variables), model.PARAMS)
    return sp.Add(*[table.term(c) * mono for c, mono in nf.terms_with_versine()])


def _onboard_specs(table):
    specs = []
    for j in ROTORS:
        il = InnerLinearization(j)
        fq = il.vehicle
        alpha, beta, _coords = il.robust_linearizing_law
        phi, theta, *rates = il.states
        trig = {phi: TRIG_SYMBOLS[:2], theta: TRIG_SYMBOLS[2:]}
        xt = Signal("xt", (phi, theta, *rates, *TRIG_SYMBOLS),
                    "[phi, theta, p, q, r - r_bar, sin phi, cos phi, sin theta, cos theta]")
        u_in = Signal("u", fq.inputs, "[" + ", ".join(fq.input_names) + "]")
        def rewrite(mat, variables):
            return mat.applyfunc(lambda e: with_constants(e, variables, table))
        def law(mat):
            # the caller hands in the sines and cosines (it has them: the
            # reflected frame of csrc/rotorloss.c computes them exactly)
            return rewrite(mat, il.states).applyfunc(lambda e: with_trig_inputs(e, trig))
        specs.append(("law", j, f"rl_rotor{j}_law",
                      f"rotor {j} failed: robust linearizing law (Eq. 21), u_hat = alpha + beta v",
                      (xt,), (Signal("alpha", law(alpha)), Signal("beta", law(beta)))))
        specs.append(("allocation", j, f"rl_rotor{j}_allocation",
                      f"rotor {j} failed: thrusts from u, f_{j} = 0 (Eq. 9 and analogues)",
                      (u_in,), (Signal("f", rewrite(fq.thrusts, fq.inputs)),)))
    w, thrusts, h, rates, _det = nominal_linearization()
    x = Signal("x", model.STATE, "[phi, theta, psi, p, q, r, x, y, z, vx, vy, vz]")
    w_in = Signal("w", w, "[phi'', theta'', psi'', z''] commanded")
    xw = (*model.STATE, *w)
    specs.append(("nominal_law", None, "rl_nominal_law",
                  "healthy quadrotor: thrusts for (phi, theta, psi, z)'' = w",
                  (x, w_in), (Signal("f", thrusts.applyfunc(
                      lambda e: with_constants(e, xw, table))),)))
    specs.append(("nominal_outputs", None, "rl_nominal_outputs",
                  "healthy quadrotor: outputs (phi, theta, psi, z) and their rates L_f h",
                  (x,), (Signal("y", h.applyfunc(lambda e: with_constants(e, model.STATE, table))),
                         Signal("dy", rates.applyfunc(
                             lambda e: with_constants(e, model.STATE, table))))))
    return specs


# inputs of the fault-tolerant laws: sin phi, cos phi, sin theta, cos theta
TRIG_SYMBOLS = tuple(sp.Symbol(n, real=True) for n in ("s_phi", "c_phi", "s_theta", "c_theta"))

_CACHE = {}


def onboard_laws():
    """(table, [GeneratedFunction]) of the onboard unit, inputs (..., k)."""
    if "laws" not in _CACHE:
        table = ConstantTable()
        raw = _onboard_specs(table)
        k_in = Signal("k", table.symbols, "law_constants(params), RL_LAW_NK entries")
        funs = []
        for kind, rotor, name, doc, ins, outs in raw:
            for s in outs:
                bad = s.symbols_or_expr.free_symbols & set(model.PARAMS)
                if bad:
                    raise AssertionError(f"{name}.{s.name}: parameters left outside k: {bad}")
            extra = {"kind": kind, **({"rotor": rotor} if rotor else {})}
            funs.append(GeneratedFunction(name, doc, (*ins, k_in), outs, ONBOARD_UNIT, extra))
        _CACHE["laws"] = (table, funs)
    return _CACHE["laws"]


def law_constants_function():
    """The regular (double) function law_constants(params) -> k."""
    table, _funs = onboard_laws()
    return GeneratedFunction(
        "law_constants", "parameter-only constants k of the onboard laws "
        "(generated/onboard/<precision>/rl_laws_api.h)",
        (PARAMS_IN,), (Signal("k", table.values),), CONSTANTS_UNIT,
        {"k": table.layout})
