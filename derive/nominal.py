"""The no-failure case: the healthy quadrotor's nominal controller law.

Same machinery as the failure cases (Lie derivatives, decoupling matrix,
classical feedback linearization), applied to Eq. (3) with all four rotors:
outputs y = (phi, theta, psi, z), inputs the thrusts f1..f4 through Eq. (4).
Vector relative degree (2, 2, 2, 2); x and y are left to an outer loop.

    f = M^-1 (w - b),   y_i'' = w_i,   b_i = L_f^2 h_i,   M_ik = L_{g_k} L_f h_i.
"""
from __future__ import annotations

from functools import lru_cache

import sympy as sp

from . import model
from .linearization import lie_derivative

OUTPUT_NAMES = ("phi", "theta", "psi", "z")


@lru_cache(maxsize=None)
def nominal_linearization():
    """(w symbols, f(x, w), [h, L_f h]) of the no-failure feedback linearization."""
    f_sym = model.THRUSTS
    F = model.rigid_body_rhs(list(model.ALLOCATION * sp.Matrix(f_sym)))
    drift = F.subs({fk: 0 for fk in f_sym}).applyfunc(sp.expand)
    G = F.jacobian(f_sym)
    states = model.STATE
    h = [states[0], states[1], states[2], states[8]]
    rates = [sp.expand(lie_derivative(hi, drift, states)) for hi in h]
    # relative degree 2 for every output: L_g h = 0
    assert all(sp.simplify(lie_derivative(hi, G[:, k], states)) == 0 for hi in h for k in range(4))
    b = sp.Matrix([sp.expand(lie_derivative(r, drift, states)) for r in rates])
    M = sp.Matrix([[sp.expand(lie_derivative(r, G[:, k], states)) for k in range(4)] for r in rates])
    phi = states[0]
    det = sp.factor(M.det(method="berkowitz"))
    assert sp.simplify(det + 8 * model.d * model.l ** 2 * sp.cos(phi)
                       / (model.Ixx ** 2 * model.Izz * model.m)) == 0  # invertible, |phi| < pi/2
    Minv = M.adjugate().applyfunc(sp.expand) / det
    w = sp.symbols("w1:5", real=True)
    thrusts = Minv * (sp.Matrix(w) - b)
    return w, thrusts, sp.Matrix(h), sp.Matrix(rates), det
