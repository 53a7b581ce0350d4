"""A canonical form of the laws: sums of state monomials with parameter coefficients.

The onboard laws (derive/onboard.py) are rational in the states, in sin and
cos of the angles and in the parameters, with denominators that are powers of
cos (and parameter-only factors).  This module brings one such expression to

    sum_i  c_i(params) * s_i(x),

where each c_i is a rational function of the parameters only (it becomes an
entry of k) and each s_i is a monomial

    x^e * sin(a)^i * cos(a)^(0 or 1) * sec(a)^n      (per angle a).

Every step is structure-aware and exact (no `simplify`):

* tan(a) -> sin(a) sec(a), 1/cos(a) -> sec(a); the expression is expanded
  into a Laurent polynomial in cos(a), factor by factor (products and
  powers of already-reduced sums; a denominator must reduce to a single
  monomial, e.g. the nominal law's sin^2 + cos^2 -> 1);
* per angle, the polynomial numerator P of P / cos(a)^n is reduced modulo
  sin(a)^2 + cos(a)^2 = 1 by cos^2 -> 1 - sin^2 (never the other way round:
  1 - sin^2 >= cos(0.5)^2 > 0.77 for |a| <= 0.5, no cancellation), which makes
  it unique in the basis sin^i cos^(0|1); so terms that cancel exactly, such
  as -1/d + (1/d + small) in beta, cancel here, symbolically;
* the coefficient of each monomial is collected and `cancel`-ed;
* a pair c cos^m X - c cos^(m+1) X (e.g. c sec - c, which loses digits for
  small a) is written c cos^m X versin(a), versin = 1 - cos = sin^2/(1 + cos).
"""
from __future__ import annotations

from collections import defaultdict

import sympy as sp


class versin(sp.Function):
    """versin(a) = 1 - cos(a), evaluated as sin(a)^2 / (1 + cos(a)) (no cancellation)."""

    nargs = 1

    def _eval_rewrite_as_cos(self, a, **kwargs):
        return 1 - sp.cos(a)


class sec_of(sp.Function):
    """sec(a) = 1 / c from c = cos(a) handed in as a value (the onboard laws' trig inputs)."""

    nargs = 1


class versin_of(sp.Function):
    """versin(a) = 1 - c from s = sin(a), c = cos(a) handed in: s^2 / (1 + c) (no cancellation)."""

    nargs = 2


def with_trig_inputs(expr, trig):
    """``expr`` (a normal form's terms) with sin, cos, sec and versin of each angle
    replaced by functions of given values: ``trig`` {angle: (s, c)} with symbols
    s = sin(angle), c = cos(angle).  The same arithmetic, the trigonometric
    functions evaluated by the caller (who may have them already); the
    angles themselves may remain as polynomial variables."""
    mapping = {}
    for a, (s, c) in trig.items():
        mapping.update({sp.sin(a): s, sp.cos(a): c, sp.sec(a): sec_of(c), versin(a): versin_of(s, c)})
    out = expr.xreplace(mapping)
    left = [f for f in out.atoms(sp.Function) if f.free_symbols & set(trig)]
    if left:
        raise ValueError(f"trigonometric functions left after the trig inputs: {left}")
    return out


class TrigPolynomial:
    """dict {exponent tuple: coefficient} over generators (polys, sin, cos per angle)."""

    def __init__(self, gens, angles, terms=None):
        self.gens = gens            # tuple of sympy symbols / sin(a) / cos(a)
        self.angles = angles        # tuple of (index of sin(a), index of cos(a))
        self.terms = dict(terms or {})

    # -- construction --------------------------------------------------
    def _new(self, terms):
        return TrigPolynomial(self.gens, self.angles, terms)

    def constant(self, c):
        return self._new({(0,) * len(self.gens): c} if c != 0 else {})

    def generator(self, i, power=1):
        e = [0] * len(self.gens)
        e[i] = power
        return self._new({tuple(e): sp.Integer(1)})

    # -- ring operations -----------------------------------------------
    def __add__(self, other):
        t = defaultdict(lambda: sp.Integer(0), self.terms)
        for e, c in other.terms.items():
            t[e] = t[e] + c
        return self._new(t)._reduced()

    def __mul__(self, other):
        t = defaultdict(lambda: sp.Integer(0))
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                e = tuple(a + b for a, b in zip(e1, e2))
                t[e] = t[e] + c1 * c2
        return self._new(t)._reduced()

    def power(self, n):
        if n >= 0:
            out = self.constant(sp.Integer(1))
            for _ in range(n):
                out = out * self
            return out
        (e, c), = self._monomial_or_raise().items()
        inv = {tuple(-x for x in e): 1 / c}
        for i, x in enumerate(e):
            if x != 0 and not self._is_cos(i):
                raise ValueError(f"division by {self.gens[i]}: not a cos power")
        return self._new(inv).power(-n)

    def _is_cos(self, i):
        return any(i == ic for _is, ic in self.angles)

    def _monomial_or_raise(self):
        t = {e: c for e, c in self.terms.items() if sp.cancel(c) != 0}
        if len(t) != 1:
            raise ValueError("denominator does not reduce to one monomial: "
                             + str(self.as_expr()))
        return t

    def _reduced(self):
        """Per angle: P / cos^n with P reduced by cos^2 -> 1 - sin^2."""
        terms = {e: c for e, c in self.terms.items() if c != 0}
        for i_s, i_c in self.angles:
            if not terms:
                break
            low = min(e[i_c] for e in terms)
            shift = -low if low < 0 else 0
            work = defaultdict(lambda: sp.Integer(0))
            stack = [(list(e), c) for e, c in terms.items()]
            for e, c in stack:
                e[i_c] += shift
            while stack:
                e, c = stack.pop()
                if e[i_c] >= 2:
                    a = list(e)
                    a[i_c] -= 2
                    b = list(a)
                    b[i_s] += 2
                    stack.append((a, c))
                    stack.append((b, -c))
                else:
                    work[tuple(e)] = work[tuple(e)] + c
            terms = {}
            for e, c in work.items():
                e = list(e)
                e[i_c] -= shift
                terms[tuple(e)] = c
        return self._new(terms)

    def simplified(self):
        """Coefficients cancelled; zero terms dropped."""
        t = {}
        for e, c in self.terms.items():
            c = sp.factor(sp.cancel(c))
            if c != 0:
                t[e] = c
        return self._new(t)

    def terms_with_versine(self):
        """[(coefficient, monomial expression)], pairs c C^m X - c C^(m+1) X as c C^m X versin.

        c (sec(a) - 1) = c sec(a) versin(a) and the like: the two terms of such
        a pair are nearly equal for small a and their difference would lose
        digits; 1 - cos(a) = sin^2/(1 + cos) keeps them.
        """
        left = dict(self.terms)
        out = []
        for e in sorted(self.terms, key=lambda e: tuple(e)):
            if e not in left:
                continue
            for i_s, i_c in self.angles:
                partner = list(e)
                partner[i_c] += 1
                partner = tuple(partner)
                if partner in left and sp.cancel(left[e] + left[partner]) == 0:
                    out.append((left.pop(e), self.monomial(e) * versin(self.gens[i_c].args[0])))
                    left.pop(partner)
                    break
        out += [(c, self.monomial(e)) for e, c in left.items()]
        return out

    def as_expr(self):
        return sp.Add(*[c * self.monomial(e) for e, c in self.terms.items()])

    def monomial(self, e, sec=sp.sec):
        """The monomial of exponents e, negative cos powers as sec powers."""
        out = sp.Integer(1)
        for g, x in zip(self.gens, e):
            if x == 0:
                continue
            if x < 0:
                out *= sec(g.args[0]) ** (-x)
            else:
                out *= g ** x
        return out


def normal_form(expr, variables, params):
    """TrigPolynomial of ``expr`` in ``variables`` (plain symbols and the angles in trig calls).

    Parameters
    ----------
    expr : sympy.Expr
        Rational in variables, sin/cos/tan/sec of variables and params.
    variables : sequence of sympy.Symbol
        The state-like symbols; everything else must be in ``params``.
    params : sequence of sympy.Symbol
    """
    expr = sp.sympify(expr)
    angles = sorted({a.args[0] for a in expr.atoms(sp.sin, sp.cos, sp.tan, sp.sec)},
                    key=lambda s: variables.index(s))
    for a in angles:
        if not a.is_Symbol or a not in variables:
            raise ValueError(f"trig argument {a} is not a state symbol")
    gens = list(variables)
    ang_idx = []
    for a in angles:
        gens += [sp.sin(a), sp.cos(a)]
        ang_idx.append((len(gens) - 2, len(gens) - 1))
    gens = tuple(gens)
    zero = TrigPolynomial(gens, tuple(ang_idx))
    index = {g: i for i, g in enumerate(gens)}
    free = set(params)
    memo = {}

    def walk(e):
        hit = memo.get(e)
        if hit is not None:
            return hit
        if e in index:
            out = zero.generator(index[e])
        elif e.is_Number or (e.free_symbols <= free and not e.atoms(sp.Function)):
            out = zero.constant(e)
        elif isinstance(e, sp.tan):
            a = e.args[0]
            out = zero.generator(index[sp.sin(a)]) * zero.generator(index[sp.cos(a)], -1)
        elif isinstance(e, sp.sec):
            out = zero.generator(index[sp.cos(e.args[0])], -1)
        elif e.is_Add:
            out = zero
            for a in e.args:
                out = out + walk(a)
        elif e.is_Mul:
            out = zero.constant(sp.Integer(1))
            for a in e.args:
                out = out * walk(a)
        elif e.is_Pow and e.exp.is_Integer:
            out = walk(e.base).power(int(e.exp))
        else:
            raise ValueError(f"no normal form for {type(e).__name__}: {e}")
        memo[e] = out
        return out

    return walk(expr).simplified()
