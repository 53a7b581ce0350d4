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

This first cut uses k = params and their obvious reciprocals.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import model
from .failure import ROTORS
from .functions import GeneratedFunction, PARAMS_IN, Signal
from .linearization import InnerLinearization
from .nominal import nominal_linearization

ONBOARD_UNIT = "rl_laws"
CONSTANTS_UNIT = "law_constants"


@dataclass(frozen=True)
class Constant:
    """One entry of k: its name and its value as a function of params."""

    name: str
    symbol: sp.Symbol
    value: sp.Expr


class ConstantTable:
    """The layout of k, built up as expressions are rewritten."""

    def __init__(self):
        self.entries = []
        for name, sym in zip(model.PARAM_NAMES, model.PARAMS):
            self.entries.append(Constant(name, sp.Symbol(f"k_{name}", real=True), sym))
        self._by_value = {c.value: c for c in self.entries}

    def symbol(self, value, name=None):
        """The k symbol standing for the parameter-only expression ``value``."""
        hit = self._by_value.get(value)
        if hit is None:
            name = name or f"k{len(self.entries)}"
            hit = Constant(name, sp.Symbol(f"k_{name}", real=True), value)
            self.entries.append(hit)
            self._by_value[value] = hit
        return hit.symbol

    @property
    def symbols(self):
        return tuple(c.symbol for c in self.entries)

    @property
    def names(self):
        return tuple(c.name for c in self.entries)

    @property
    def values(self):
        return sp.Matrix([c.value for c in self.entries])


def _rewrite_first_cut(expr, table):
    """Parameters -> k entries; negative powers of a parameter -> its reciprocal."""
    repl = {}
    for name, p in zip(model.PARAM_NAMES, model.PARAMS):
        inv = table.symbol(1 / p, f"inv_{name}")
        for n in range(1, 7):
            repl[p ** -n] = inv ** n
    expr = expr.xreplace(repl)
    return expr.xreplace({c.value: c.symbol for c in table.entries[:len(model.PARAMS)]})


def _onboard_specs(table):
    rewrite = lambda mat: mat.applyfunc(lambda e: _rewrite_first_cut(e, table))  # noqa: E731
    specs = []
    k_in = None  # filled after the table is complete (see onboard_functions)
    for j in ROTORS:
        il = InnerLinearization(j)
        fq = il.vehicle
        alpha, beta, _coords = il.robust_linearizing_law
        xh = Signal("xh", il.states, "[phi, theta, p, q, r - r_bar]")
        u_in = Signal("u", fq.inputs, "[" + ", ".join(fq.input_names) + "]")
        specs.append(("law", j, f"rl_rotor{j}_law",
                      f"rotor {j} failed: robust linearizing law (Eq. 21), u_hat = alpha + beta v",
                      (xh,), (Signal("alpha", rewrite(alpha)), Signal("beta", rewrite(beta)))))
        specs.append(("allocation", j, f"rl_rotor{j}_allocation",
                      f"rotor {j} failed: thrusts from u, f_{j} = 0 (Eq. 9 and analogues)",
                      (u_in,), (Signal("f", rewrite(fq.thrusts)),)))
    w, thrusts, h, rates, _det = nominal_linearization()
    x = Signal("x", model.STATE, "[phi, theta, psi, p, q, r, x, y, z, vx, vy, vz]")
    w_in = Signal("w", w, "[phi'', theta'', psi'', z''] commanded")
    specs.append(("nominal_law", None, "rl_nominal_law",
                  "healthy quadrotor: thrusts for (phi, theta, psi, z)'' = w",
                  (x, w_in), (Signal("f", rewrite(thrusts)),)))
    specs.append(("nominal_outputs", None, "rl_nominal_outputs",
                  "healthy quadrotor: outputs (phi, theta, psi, z) and their rates L_f h",
                  (x,), (Signal("y", rewrite(h)), Signal("dy", rewrite(rates)))))
    del k_in
    return specs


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
        {"k": list(table.names)})
