"""Glover-McFarlane H-infinity loop shaping (python-control has no ncfsyn).

Conventions follow MATLAB's Robust Control Toolbox:

* ``ncfsyn(G, W1, W2)`` shapes Gs = W2 G W1, designs the central controller
  Ks of the normalized-coprime-factor robust stabilization problem at
  gamma = factor * gamma_min, and returns K = W1 Ks W2 for POSITIVE feedback
  (u = K y).
* ``ncfmargin(P, C, sign=-1)`` is the normalized coprime stability margin
  b(P, C) = 1 / || [I; C] (I - sign P C)^-1 [I, P] ||_inf (0 if the loop is
  unstable); sign=-1 is negative feedback (MATLAB's default), +1 positive.

Formulas: K. Glover, D. McFarlane, "Robust stabilization of normalized coprime
factor plant descriptions with H-infinity bounded uncertainty", IEEE TAC 34(8),
1989; S. Skogestad, I. Postlethwaite, Multivariable Feedback Control, 2nd ed.,
Wiley 2005, Sec. 9.4 (Eqs. 9.66-9.71 for the Riccati equations with D != 0 and
the central controller).  The H-infinity norm is computed by the Hamiltonian
bisection of Boyd-Balakrishnan / Bruinsma-Steinbuch (Syst. Control Lett. 1990).
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla


def _ss(sys):
    if isinstance(sys, control.StateSpace):
        return sys
    if isinstance(sys, control.TransferFunction):
        return control.tf2ss(sys)
    if np.isscalar(sys) or isinstance(sys, np.ndarray):
        D = np.atleast_2d(np.asarray(sys, dtype=float))
        return control.ss(np.zeros((0, 0)), np.zeros((0, D.shape[1])),
                          np.zeros((D.shape[0], 0)), D)
    raise TypeError(f"expected a StateSpace, TransferFunction or matrix, got {type(sys).__name__}")


def _mats(sys):
    s = _ss(sys)
    return (np.atleast_2d(s.A).astype(float), np.atleast_2d(s.B).astype(float),
            np.atleast_2d(s.C).astype(float), np.atleast_2d(s.D).astype(float))


def _identity(n):
    return control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n))


def is_stable(sys, tol=1e-9):
    A = _mats(sys)[0]
    return A.size == 0 or bool(np.max(np.linalg.eigvals(A).real) < -tol)


def hinfnorm(sys, rtol=1e-9):
    """H-infinity norm of a stable continuous-time system.

    Returns
    -------
    (norm, peak_frequency)
        ``norm`` is a lower bound within a relative 2 * rtol of the true norm
        (the bisection stops once no frequency exceeds (1 + 2 rtol) norm).
    """
    A, B, C, D = _mats(sys)
    if A.size and not is_stable(sys, tol=0.0):
        return np.inf, np.nan
    sv_max = lambda w: np.linalg.svd(
        C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D, compute_uv=False)[0] \
        if A.size else np.linalg.svd(D, compute_uv=False)[0]
    if A.size == 0:
        return sv_max(0.0), 0.0
    # lower bound from D, DC and the pole frequencies
    eig = np.linalg.eigvals(A)
    cands = [0.0] + [abs(e.imag) if abs(e.real) < 1e-12 else abs(e) for e in eig]
    lb, w_peak = np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0, np.inf
    for w in cands:
        s = sv_max(w)
        if s > lb:
            lb, w_peak = s, w
    for _ in range(200):
        gam = (1 + 2 * rtol) * lb
        R = D.T @ D - gam ** 2 * np.eye(D.shape[1])
        S = D @ D.T - gam ** 2 * np.eye(D.shape[0])
        Ri = np.linalg.inv(R)
        H = np.block([[A - B @ Ri @ D.T @ C, -gam * B @ Ri @ B.T],
                      [gam * C.T @ np.linalg.inv(S) @ C, -(A - B @ Ri @ D.T @ C).T]])
        ev = np.linalg.eigvals(H)
        scale = max(1.0, np.max(np.abs(ev)))
        ws = np.sort([e.imag for e in ev if abs(e.real) < 1e-8 * scale and e.imag >= 0])
        if ws.size < 2:
            return lb, w_peak
        improved = False
        for w in 0.5 * (ws[:-1] + ws[1:]):
            s = sv_max(w)
            if s > lb:
                lb, w_peak, improved = s, w, True
        if not improved:
            return lb, w_peak
    return lb, w_peak


def _loop(P, C, sign):
    """[y_c; u_c] from [w1; w2] for y_c = w1 + P u_p, u_p = w2 + sign C y_c."""
    Ap, Bp, Cp, Dp = _mats(P)
    Ac, Bc, Cc, Dc = _mats(C)
    ny, nu = Dp.shape
    if Dc.shape != (nu, ny):
        raise ValueError(f"controller is {Dc.shape[0]}x{Dc.shape[1]}, plant needs {nu}x{ny}")
    s = float(sign)
    E = np.linalg.inv(np.eye(ny) - s * Dp @ Dc)
    # y_c = E (Cp xp + s Dp Cc xc + w1 + Dp w2)
    Yx = np.hstack([E @ Cp, s * E @ Dp @ Cc])
    Yw = np.hstack([E, E @ Dp])
    # u_c = s (Cc xc + Dc y_c);  u_p = w2 + u_c
    Ux = s * (np.hstack([np.zeros((nu, Ap.shape[0])), Cc]) + Dc @ Yx)
    Uw = s * Dc @ Yw
    Upw = Uw + np.hstack([np.zeros((nu, ny)), np.eye(nu)])
    npx = Ap.shape[0]
    Acl = np.block([[Ap, np.zeros((npx, Ac.shape[0]))],
                    [np.zeros((Ac.shape[0], npx)), Ac]])
    Acl = Acl + np.vstack([Bp @ Ux, Bc @ Yx])
    Bcl = np.vstack([Bp @ Upw, Bc @ Yw])
    return control.ss(Acl, Bcl, np.vstack([Yx, Ux]), np.vstack([Yw, Uw]))


def ncfmargin(P, C, sign=-1):
    """Normalized coprime stability margin b(P, C) of the loop P-C.

    Parameters
    ----------
    P, C : StateSpace or TransferFunction
    sign : {-1, +1}
        -1 for negative feedback (default, as MATLAB), +1 for positive
        feedback (controllers from ``ncfsyn``).

    Returns
    -------
    float in [0, 1]; 0 when the closed loop is not internally stable.
    """
    if sign not in (-1, 1):
        raise ValueError("sign must be -1 (negative feedback) or +1 (positive feedback)")
    cl = _loop(P, C, sign)
    if not is_stable(cl):
        return 0.0
    norm, _w = hinfnorm(cl)
    return 1.0 / norm


@dataclass
class NcfsynResult:
    """Result of :func:`ncfsyn` (MATLAB: [K, CL, gamma, info])."""

    K: control.StateSpace       # W1 Ks W2, positive feedback
    Gs: control.StateSpace      # shaped plant W2 G W1
    Ks: control.StateSpace      # central controller for Gs, positive feedback
    gamma: float                # achieved bound, factor * gamma_min
    gamma_min: float            # sqrt(1 + rho(X Z))
    emax: float                 # 1 / gamma_min, the maximal stability margin of Gs
    X: np.ndarray
    Z: np.ndarray
    W1: control.StateSpace
    W2: control.StateSpace


def ncf_riccati(Gs):
    """X, Z of the normalized coprime factorization of Gs (D != 0 allowed).

    (A - B S^-1 D'C)'X + X(A - B S^-1 D'C) - X B S^-1 B' X + C' R^-1 C = 0
    (A - B S^-1 D'C)Z + Z(A - B S^-1 D'C)' - Z C' R^-1 C Z + B S^-1 B' = 0
    with R = I + D D', S = I + D'D  (Skogestad & Postlethwaite Eqs. 9.67-9.68).
    """
    A, B, C, D = _mats(Gs)
    ny, nu = D.shape
    X = sla.solve_continuous_are(A, B, C.T @ C, np.eye(nu) + D.T @ D, s=C.T @ D)
    Z = sla.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(ny) + D @ D.T, s=B @ D.T)
    return X, Z


def ncfsyn(G, W1=None, W2=None, factor=1.1):
    """Glover-McFarlane loop-shaping controller (MATLAB's ncfsyn).

    Parameters
    ----------
    G : StateSpace
        Plant, p outputs and m inputs.
    W1 : StateSpace or matrix, optional
        Pre-compensator (m x m), default identity.
    W2 : StateSpace or matrix, optional
        Post-compensator (p x p), default identity.
    factor : float
        gamma = factor * gamma_min, factor >= 1 (1.1 as MATLAB's default).

    Returns
    -------
    NcfsynResult with K = W1 Ks W2 for positive feedback.
    """
    if not factor >= 1.0:
        raise ValueError(f"factor must be >= 1, got {factor}")
    G = _ss(G)
    W1 = _identity(G.ninputs) if W1 is None else _ss(W1)
    W2 = _identity(G.noutputs) if W2 is None else _ss(W2)
    Gs = _ss(W2 * G * W1)
    A, B, C, D = _mats(Gs)
    X, Z = ncf_riccati(Gs)
    rho = max(np.linalg.eigvals(X @ Z).real)
    gamma_min = float(np.sqrt(1.0 + rho))
    gamma = factor * gamma_min
    # Central controller (S&P Eq. 9.71), for positive feedback:
    ny, nu = D.shape
    S = np.eye(nu) + D.T @ D
    F = -np.linalg.solve(S, D.T @ C + B.T @ X)
    L = (1 - gamma ** 2) * np.eye(A.shape[0]) + X @ Z
    LtZC = np.linalg.solve(L.T, Z @ C.T)
    Ak = A + B @ F + gamma ** 2 * LtZC @ (C + D @ F)
    Bk = gamma ** 2 * LtZC
    Ck = B.T @ X
    Dk = -D.T
    Ks = control.ss(Ak, Bk, Ck, Dk)
    K = _ss(W1 * Ks * W2)
    return NcfsynResult(K=K, Gs=Gs, Ks=Ks, gamma=gamma, gamma_min=gamma_min,
                        emax=1.0 / gamma_min, X=X, Z=Z, W1=W1, W2=W2)
