"""The Python face of one failure case: the generated quantities as arrays."""
from __future__ import annotations

import numpy as np

from .native import GeneratedLibrary, default_library
from .vehicle import Vehicle

ROTORS = (1, 2, 3, 4)
INNER_STATES = ("phi", "theta", "p", "q", "r - r_bar")
INNER_OUTPUTS = ("phi", "theta", "r - r_bar")


# |phi|, |theta| beyond which the law is refused (the onboard controller's limit too)
TILT_MAX_LAW = 1.45


def _vector(name, value, n):
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must be a vector of {n} numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def check_rotor(rotor):
    if isinstance(rotor, bool) or not isinstance(rotor, (int, np.integer)) or rotor not in ROTORS:
        raise ValueError(f"failed rotor must be 1, 2, 3 or 4, got {rotor!r}")
    return int(rotor)


class FailureCase:
    """Quadrotor ``vehicle`` with rotor ``rotor`` lost (Sec. III of the paper).

    Parameters
    ----------
    rotor : int
        The failed rotor, 1..4 (M1 front, M3 rear clockwise; M2, M4 CCW).
    vehicle : Vehicle, optional
        Defaults to ``Vehicle.paper()``.
    backend : {'auto', 'c', 'interpreter'}
        'auto' compiles the generated C and falls back to CasADi's VM.

    Notes
    -----
    State x_hat = (phi, theta, p, q, r - r_bar); inputs u = (u_f, tau_q, tau_r)
    for rotors 2, 4 and (u_f, tau_p, tau_r) for rotors 1, 3;
    u_hat = u - u_eq with u_eq = (m g, 0, k_r r_bar).
    """

    def __init__(self, rotor, vehicle: Vehicle | None = None, backend="auto",
                 library: GeneratedLibrary | None = None):
        self.rotor = check_rotor(rotor)
        self.vehicle = vehicle or Vehicle.paper()
        self.library = library or default_library(backend)
        self.params = self.vehicle.params
        self.input_names = (("u_f", "tau_q", "tau_r") if self.rotor in (2, 4)
                            else ("u_f", "tau_p", "tau_r"))
        self._fn = {q: self.library.function(f"rotor{self.rotor}_{q}") for q in (
            "drift", "input_matrix", "decoupling", "alpha", "beta", "coords",
            "coords_jacobian", "linearization", "allocation", "equilibrium")}
        self.r_bar = float(np.asarray(self._fn["equilibrium"](self.params)).ravel()[0])
        v = self.vehicle
        self.u_eq = np.array([v.m * v.g, 0.0, v.kr * self.r_bar])

    def __repr__(self):
        return (f"FailureCase(rotor={self.rotor}, vehicle={self.vehicle.name!r}, "
                f"r_bar={self.r_bar:+.4f} rad/s, backend={self.library.backend!r})")

    # -- the inner model (Eqs. 23-24) --------------------------------------------
    def drift(self, xh):
        """f_hat(x_hat)."""
        return self._fn["drift"](xh, self.params)

    def input_matrix(self, xh):
        """G_hat(x_hat), 5x3."""
        return self._fn["input_matrix"](xh, self.params)

    def decoupling_matrix(self, xh):
        """M(x_hat), Eq. (25)."""
        return self._fn["decoupling"](xh, self.params)

    # -- robust feedback linearization (Eq. 21) -------------------------------------
    def alpha(self, xh):
        return self._fn["alpha"](xh, self.params)

    def beta(self, xh):
        return self._fn["beta"](xh, self.params)

    def coords(self, xh):
        """x_r = phi(x_hat)."""
        return self._fn["coords"](xh, self.params)

    def coords_jacobian(self, xh):
        return self._fn["coords_jacobian"](xh, self.params)

    def robust_linearizing_law(self, xh, v):
        """u = u_eq + alpha(x_hat) + beta(x_hat) v: the full input (u_f, torque, tau_r).

        ``xh`` and ``v`` are vectors of 5 and 3 finite numbers; an attitude
        with |phi| or |theta| beyond TILT_MAX_LAW (the decoupling matrix is
        singular at pi/2) is refused rather than answered with 1e16.
        """
        xh = _vector("x_hat", xh, 5)
        v = _vector("v", v, 3)
        if max(abs(xh[0]), abs(xh[1])) > TILT_MAX_LAW:
            raise ValueError(f"|phi| or |theta| beyond {TILT_MAX_LAW} rad: the law is near its "
                             "singularity at pi/2 (M(x_hat) is not invertible there)")
        return self.u_eq + self.alpha(xh) + self.beta(xh) @ v

    def linearization(self):
        """(A_r, B_r, C_r) of Eq. (26)."""
        return self._fn["linearization"](self.params)

    def state_space(self):
        """The linearized inner plant as a ``control.StateSpace``."""
        import control
        A, B, C = self.linearization()
        return control.ss(A, B, C, np.zeros((3, 3)),
                          inputs=[f"v{i}" for i in (1, 2, 3)],
                          outputs=list(INNER_OUTPUTS), states=list(INNER_STATES),
                          name=f"rotor{self.rotor}_inner")

    def allocation(self, u):
        """The four rotor thrusts for input u (the failed one is 0)."""
        return self._fn["allocation"](u, self.params)

    def inner_state(self, x):
        """x_hat from the 12-state x = (phi, theta, psi, p, q, r, ...)."""
        x = np.asarray(x, dtype=float)
        return np.array([x[0], x[1], x[3], x[4], x[5] - self.r_bar])


def plant(x, f, vehicle: Vehicle | None = None, library: GeneratedLibrary | None = None):
    """Verification-model derivative xdot(x, f) (Sec. II.B, gyroscopic moment included)."""
    vehicle = vehicle or Vehicle.paper()
    lib = library or default_library()
    return lib.function("plant")(x, f, vehicle.params)
