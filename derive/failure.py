"""The quadrotor with rotor j lost: reduced inputs, equilibrium, inner model.

Sec. III.A does rotor 2 by hand (Eqs. 6-14, 22-24); here the same steps are
computed for any failed rotor j in {1, 2, 3, 4}:

* the lost torque is the one of tau_p, tau_q that rotor j acts on, and the
  three inputs are u = (u_f, kept torque, tau_r) (Eq. 13 and its analogues);
* the remaining thrusts follow from u by inverting the 3x3 allocation
  (Eq. 6 / Eq. 9), so the lost torque becomes a function of u (Eq. 14d);
* the spinning hover (phi = theta = p = q = 0, u_f = m g) fixes the spin
  r_bar and the input u_eq, signs included (Eqs. 22);
* x_hat = (phi, theta, p, q, r - r_bar), u_hat = u - u_eq,
  y = (phi, theta, r - r_bar) (Eqs. 22-23).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from . import model

ROTORS = (1, 2, 3, 4)
TORQUE_ROWS = (1, 2)  # rows of tau_p and tau_q in model.ALLOCATION

INNER_STATE_NAMES = ("phi", "theta", "p", "q", "dr")  # dr = r - r_bar


@dataclass(frozen=True)
class FailedQuadrotor:
    """The control model (nominal, Sec. II.A) with rotor ``rotor`` failed."""

    rotor: int

    def __post_init__(self):
        if self.rotor not in ROTORS:
            raise ValueError(f"failed rotor must be one of {ROTORS}, got {self.rotor!r}")

    # -- inputs and allocation (Eqs. 6, 9) ---------------------------------
    @cached_property
    def remaining_rotors(self):
        return tuple(k for k in ROTORS if k != self.rotor)

    @cached_property
    def lost_torque_row(self):
        """Row of model.ALLOCATION (1: tau_p, 2: tau_q) that rotor j drives."""
        (row,) = [i for i in TORQUE_ROWS if model.ALLOCATION[i, self.rotor - 1] != 0]
        return row

    @cached_property
    def input_rows(self):
        """Rows of the wrench used as inputs: (u_f, kept torque, tau_r)."""
        kept = next(i for i in TORQUE_ROWS if i != self.lost_torque_row)
        return (0, kept, 3)

    @cached_property
    def input_names(self):
        return tuple(model.WRENCH_NAMES[i] for i in self.input_rows)

    @cached_property
    def inputs(self):
        """Input symbols u1, u2, u3 (Eq. 13)."""
        return sp.symbols("u1:4", real=True)

    @cached_property
    def reduced_allocation(self):
        """3x3 matrix from the remaining thrusts to u (Eq. 6 for rotor 2)."""
        cols = [k - 1 for k in self.remaining_rotors]
        return model.ALLOCATION.extract(list(self.input_rows), cols)

    @cached_property
    def thrusts(self):
        """The four thrusts as functions of u, f_j = 0 (Eq. 9 for rotor 2)."""
        f_rem = self.reduced_allocation.inv() * sp.Matrix(self.inputs)
        f = [sp.Integer(0)] * 4
        for k, fk in zip(self.remaining_rotors, f_rem):
            f[k - 1] = sp.factor(fk)
        return sp.Matrix(f)

    @cached_property
    def wrench(self):
        """(u_f, tau_p, tau_q, tau_r) in terms of u, the lost torque included."""
        return (model.ALLOCATION * self.thrusts).applyfunc(sp.expand)

    @cached_property
    def lost_torque(self):
        """The torque no longer commanded directly (l f4 for rotor 2, Eq. 14d)."""
        return self.wrench[self.lost_torque_row]

    # -- the reduced model (Eq. 14 and analogues) ---------------------------
    @cached_property
    def rhs(self):
        """Eq. (14): 12-state control model driven by u."""
        return model.rigid_body_rhs(list(self.wrench))

    # -- spinning hover (Eq. 22) -------------------------------------------
    @cached_property
    def r_bar_symbol(self):
        return sp.Symbol("r_bar", real=True)

    @cached_property
    def equilibrium(self):
        """(r_bar, u_eq) of the spinning hover, solved from the model.

        phi = theta = p = q = 0 and r = r_bar constant, u_f = m g (vertical
        balance); p' = q' = r' = 0 fix the kept torque, tau_r and r_bar.
        """
        phi, theta, psi, p, q, r = model.STATE[:6]
        rb = self.r_bar_symbol
        u1, u2, u3 = self.inputs
        at_hover = {phi: 0, theta: 0, p: 0, q: 0, r: rb, u1: model.m * model.g}
        eqs = [self.rhs[i].subs(at_hover) for i in (3, 4, 5)]
        (sol,) = sp.solve(eqs, [u2, u3, rb], dict=True)
        r_bar = sp.simplify(sol[rb])
        u_eq = sp.Matrix([model.m * model.g, sol[u2], sol[u3]]).applyfunc(sp.simplify)
        return r_bar, u_eq

    @property
    def r_bar(self):
        return self.equilibrium[0]

    @property
    def u_eq(self):
        return self.equilibrium[1]

    # -- the shifted inner model (Eqs. 22-24) --------------------------------
    @cached_property
    def x_hat(self):
        return sp.symbols(INNER_STATE_NAMES, real=True)

    @cached_property
    def u_hat(self):
        return sp.symbols("uh1:4", real=True)

    @cached_property
    def inner_model(self):
        """(f_hat, G_hat, h_hat): x_hat' = f_hat + G_hat u_hat, y = h_hat (Eq. 23)."""
        phi, theta, psi, p, q, r = model.STATE[:6]
        xh = self.x_hat
        back = {phi: xh[0], theta: xh[1], p: xh[2], q: xh[3], r: xh[4] + self.r_bar}
        u_sub = {u: uh + ue for u, uh, ue in zip(self.inputs, self.u_hat, self.u_eq)}
        rows = (0, 1, 3, 4, 5)  # Eqs. (14a), (14b), (14d)-(14f); psi drops out
        F = sp.Matrix([self.rhs[i].subs(back).subs(u_sub) for i in rows])
        G_hat = F.jacobian(self.u_hat)
        if any(sp.diff(e, uh) != 0 for e in G_hat for uh in self.u_hat):
            raise AssertionError("inner model is not input-affine")
        zero_u = {uh: 0 for uh in self.u_hat}
        f_hat = F.subs(zero_u).applyfunc(sp.expand)
        G_hat = G_hat.subs(zero_u).applyfunc(sp.simplify)
        h_hat = sp.Matrix([xh[0], xh[1], xh[4]])
        return f_hat, G_hat, h_hat
