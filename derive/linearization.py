"""Classical and robust feedback linearization of the inner model (Sec. III.B).

For x' = f(x) + G(x) u, y = h(x) with vector relative degree (2, 2, 1):

* Lie derivatives and the decoupling matrix M(x) (Eq. 16 / Eq. 25);
* the classical law u = alpha_c + beta_c w, alpha_c = -M^-1 b,
  beta_c = M^-1, with b_i = L_f^{r_i} h_i, and Brunovsky coordinates
  x_c = phi_c(x) = (h1, L_f h1, h2, L_f h2, h3) (Eqs. 17-18);
* the robust law of Eq. (21): T = d phi_c(0), L = -M(0) d alpha_c(0),
  R = M(0)^-1, alpha = alpha_c + beta_c L T^-1 phi_c, beta = beta_c R^-1,
  phi = T^-1 phi_c, which lands on the Jacobian linearization
  x_r' = A_r x_r + B_r v with A_r = d f(0), B_r = G(0) (Eqs. 19, 26).

Nothing is `simplify`-ed except constant (x-independent) matrices; the big
state-dependent expressions are left for CasADi's CSE.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from .failure import FailedQuadrotor

EXPECTED_RELATIVE_DEGREE = (2, 2, 1)


def lie_derivative(h, vector_field, states):
    """L_v h = (dh/dx) v for a scalar h."""
    return sum(sp.diff(h, s) * v for s, v in zip(states, vector_field))


def is_identically_zero(expr):
    return sp.simplify(expr) == 0


def relative_degree(h, f, G, states, max_degree):
    """Smallest r with L_g L_f^{r-1} h not identically zero (row of M)."""
    lf = h
    for k in range(1, max_degree + 1):
        row = [lie_derivative(lf, G[:, i], states) for i in range(G.shape[1])]
        if not all(is_identically_zero(e) for e in row):
            return k
        lf = lie_derivative(lf, f, states)
    raise AssertionError(f"relative degree of {h} exceeds {max_degree}")


def _at_origin(expr_matrix, states):
    return expr_matrix.subs({s: 0 for s in states})


@dataclass(frozen=True)
class InnerLinearization:
    """Everything of Sec. III.B-C.1 for the quadrotor with ``rotor`` failed."""

    rotor: int

    @cached_property
    def vehicle(self):
        return FailedQuadrotor(self.rotor)

    @cached_property
    def states(self):
        return self.vehicle.x_hat

    @cached_property
    def model(self):
        return self.vehicle.inner_model  # (f_hat, G_hat, h_hat)

    # -- classical feedback linearization ----------------------------------
    @cached_property
    def relative_degrees(self):
        f, G, h = self.model
        n = len(self.states)
        return tuple(relative_degree(hi, f, G, self.states, n) for hi in h)

    def _check_relative_degree(self):
        if self.relative_degrees != EXPECTED_RELATIVE_DEGREE:
            raise AssertionError(
                f"rotor {self.rotor}: relative degree {self.relative_degrees}, "
                f"expected {EXPECTED_RELATIVE_DEGREE}")

    @cached_property
    def lie_chains(self):
        """For each output, [h, L_f h, ..., L_f^{r_i} h]."""
        self._check_relative_degree()
        f, _G, h = self.model
        chains = []
        for hi, ri in zip(h, self.relative_degrees):
            chain = [hi]
            for _ in range(ri):
                chain.append(sp.expand(lie_derivative(chain[-1], f, self.states)))
            chains.append(chain)
        return chains

    @cached_property
    def decoupling_matrix(self):
        """M(x_hat), Eq. (16) / Eq. (25): M_ik = L_{g_k} L_f^{r_i - 1} h_i."""
        _f, G, _h = self.model
        rows = []
        for chain in self.lie_chains:
            top = chain[-2]
            rows.append([sp.expand(lie_derivative(top, G[:, k], self.states))
                         for k in range(G.shape[1])])
        return sp.Matrix(rows)

    @cached_property
    def lie_drift(self):
        """b(x_hat) = (L_f^{r_i} h_i)_i."""
        return sp.Matrix([chain[-1] for chain in self.lie_chains])

    @cached_property
    def classical_coords(self):
        """phi_c(x_hat) = (h1, L_f h1, h2, L_f h2, h3): Brunovsky coordinates."""
        return sp.Matrix([e for chain in self.lie_chains for e in chain[:-1]])

    @cached_property
    def decoupling_inverse(self):
        # Adjugate over the determinant: no pivoting on entries that vanish at
        # the origin (LU does, and yields 0/0 for rotors 1 and 3).
        M = self.decoupling_matrix
        det = sp.factor(M.det(method="berkowitz"))
        return M.adjugate().applyfunc(sp.expand) / det

    @cached_property
    def classical_law(self):
        """(alpha_c, beta_c) of Eq. (17): alpha_c = -M^-1 b, beta_c = M^-1."""
        Minv = self.decoupling_inverse
        return -Minv * self.lie_drift, Minv

    @cached_property
    def brunovsky(self):
        """(A_c, B_c) of Eq. (18): chains of integrators of lengths r_i."""
        n = sum(self.relative_degrees)
        A = sp.zeros(n, n)
        B = sp.zeros(n, len(self.relative_degrees))
        i = 0
        for k, ri in enumerate(self.relative_degrees):
            for j in range(ri - 1):
                A[i + j, i + j + 1] = 1
            B[i + ri - 1, k] = 1
            i += ri
        return A, B

    # -- robust feedback linearization, Eq. (21) ----------------------------
    @cached_property
    def robust_matrices(self):
        """(T, L, R) of Eqs. (21d)-(21f), simplified (they are constant)."""
        alpha_c, _beta_c = self.classical_law
        M0 = _at_origin(self.decoupling_matrix, self.states)
        T = _at_origin(self.classical_coords.jacobian(self.states), self.states)
        dalpha0 = _at_origin(alpha_c.jacobian(self.states), self.states)
        L = (-M0 * dalpha0).applyfunc(sp.simplify)        # Eq. 21d
        R = M0.inv().applyfunc(sp.simplify)               # Eq. 21e
        return T.applyfunc(sp.simplify), L, R             # Eq. 21f

    @cached_property
    def robust_linearizing_law(self):
        """(alpha, beta, phi) of Eqs. (21a)-(21c): u_hat = alpha + beta v."""
        alpha_c, beta_c = self.classical_law
        T, L, R = self.robust_matrices
        Tinv = T.inv()
        phi = Tinv * self.classical_coords                 # Eq. 21c
        alpha = alpha_c + beta_c * (L * phi)               # Eq. 21a
        beta = beta_c * R.inv()                            # Eq. 21b
        return alpha, beta, phi

    @cached_property
    def jacobian_linearization(self):
        """(A_r, B_r, C_r) of Eqs. (19), (26): the target linear system."""
        f, G, h = self.model
        A = _at_origin(f.jacobian(self.states), self.states).applyfunc(sp.simplify)
        B = _at_origin(G, self.states).applyfunc(sp.simplify)
        C = h.jacobian(self.states)
        return A, B, C
