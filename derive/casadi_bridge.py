"""Translate SymPy expression trees into CasADi SX graphs.

A direct tree walk (no string round trip, no lambdify): every SymPy node maps
to one CasADi operation, shared subtrees map to shared SX nodes (memoized),
and CasADi's own CSE (Function option ``cse``) merges the rest.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

_UNARY = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.Abs: ca.fabs,
}


def _secant(c):
    """1 / c as one division shared by every use (memoized): 1/c would be an
    OP_INV node, which CasADi folds into each product (x * inv(c) -> x / c, a
    division per use).  2 / (2 c) is bitwise the same value (scaling by 2 is
    exact) and is not folded."""
    return 2 / (2 * c)


def _versine(s, c):
    """1 - cos from its sine s and cosine c, as s^2 / (1 + c) (no cancellation)."""
    return s ** 2 / (1 + c)


class SympyToCasadi:
    """Memoizing converter bound to a table {sympy.Symbol: casadi.SX}."""

    def __init__(self, symbols: dict):
        self._cache = dict(symbols)

    def __call__(self, expr):
        expr = sp.sympify(expr)
        hit = self._cache.get(expr)
        if hit is not None:
            return hit
        out = self._convert(expr)
        self._cache[expr] = out
        return out

    def _convert(self, e):
        if e.is_Symbol:
            raise KeyError(f"symbol {e} has no CasADi counterpart")
        if e.is_Number:
            if not e.is_finite:
                raise ValueError(f"non-finite constant {e} in a generated expression")
            return ca.SX(float(e))
        if e.is_Add:
            terms = [self(a) for a in e.args]
            acc = terms[0]
            for t in terms[1:]:
                acc = acc + t
            return acc
        if e.is_Mul:
            num, den = [], []
            for a in e.args:
                base, ex = a.as_base_exp()
                if ex.is_Integer and ex < 0:
                    den.append(self(base ** -ex))
                else:
                    num.append(self(a))
            acc = num[0] if num else ca.SX(1.0)
            for t in num[1:]:
                acc = acc * t
            for t in den:
                acc = acc / t
            return acc
        if e.is_Pow:
            base, ex = e.args
            if ex == sp.Rational(1, 2):
                return ca.sqrt(self(base))
            if ex == -sp.Rational(1, 2):
                return 1 / ca.sqrt(self(base))
            if ex.is_Integer:
                n = int(ex)
                if n < 0:
                    return 1 / self(base ** -n)
                return self(base) ** n   # CasADi emits sq() for n = 2
            return ca.power(self(base), self(ex))
        if isinstance(e, (sp.Max, sp.Min)):
            op = ca.fmax if isinstance(e, sp.Max) else ca.fmin
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = op(acc, a)
            return acc
        if isinstance(e, sp.sec):
            return _secant(ca.cos(self(e.args[0])))
        if type(e).__name__ == "sec_of":   # derive/trig_normal.py: sec from a given cos
            return _secant(self(e.args[0]))
        if type(e).__name__ == "versin":   # derive/trig_normal.py: 1 - cos, no cancellation
            x = self(e.args[0])
            return _versine(ca.sin(x), ca.cos(x))
        if type(e).__name__ == "versin_of":   # the same from a given (sin, cos)
            return _versine(self(e.args[0]), self(e.args[1]))
        for fn, cfn in _UNARY.items():
            if isinstance(e, fn):
                return cfn(self(e.args[0]))
        raise NotImplementedError(f"no CasADi translation for {type(e).__name__}: {e}")
