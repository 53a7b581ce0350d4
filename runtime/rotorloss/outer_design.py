"""Outer loop (Sec. III.C.2): position control through cyclic attitude references.

With the inner loop tracking (phi_d, theta_d, r_d), Eqs. (28)-(32) reduce the
translational dynamics to decoupled double integrators with drag,

    x'' = uu1 - (k_t/m) x',   y'' = uu2 - (k_t/m) y'   (Eqs. 32a-b, after Eq. 31)
    z'' = u~3 - (k_t/m) z' - g                         (Eq. 30f)

Each axis gets a PID with drag compensation, a = kp e - kd v + ki int(e) +
(k_t/m) v, so that the loop is s^3 + kd s^2 + kp s + ki = (s + w)^3: one
bandwidth parameter per axis, no overshoot of a critically damped cubic,
integral action against model errors (the small-angle inversion, the
gyroscopic moment).  Why not LQR: with drag compensated the plant is a pure
double integrator per axis, for which LQR reduces to a PD/PID with the same
structure; pole placement states the bandwidth directly.

Bandwidths below the tilt loop of the parked-rotor inner design (closed-loop
tilt poles near 1-2 rad/s) and below the spin rate (1.96 rad/s):
w_xy = 0.4 rad/s; the altitude loop is faster, w_z = 1.0 rad/s, because the
spin and the thrust are one input (u_f = tau_r / d at the hover) and braking
an over-fast spin costs altitude that must be won back quickly (a slower z
loop crashes from Table 3, docs/outer_loop.md).  Set points are bounded:
|phi_d|, |theta_d| <= 0.25 rad (small-angle Eq. 28 still within 1%),
u~3 within +-30% of g (the spin within 30% of r_bar) and below 2 f_max / m;
the integrators stop while a set point saturates (conditional integration).

The rotation of Eq. (31) uses the measured yaw without phase advance: an
Earth-fixed tilt is an exact zero-input motion of the spinning vehicle
(p = q = 0), so the state-feedback inner loop tracks it without lag.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class OuterLoopDesign:
    w_xy: float = 0.4          # rad/s
    w_z: float = 1.0           # rad/s
    tilt_ref_max: float = 0.25  # rad
    period: float = 0.01       # s (100 Hz)
    spin_band: float = 0.3     # |u~3/g - 1| <= 0.3: spin set point within 30% of r_bar

    def gains(self):
        """PID gains of (s + w)^3 per axis, in the C configuration's names."""
        wx, wz = self.w_xy, self.w_z
        return {"kp_xy": 3 * wx ** 2, "kd_xy": 3 * wx, "ki_xy": wx ** 3,
                "kp_z": 3 * wz ** 2, "kd_z": 3 * wz, "ki_z": wz ** 3,
                "tilt_ref_max": self.tilt_ref_max, "outer_period": self.period,
                "spin_band": self.spin_band}

    def as_dict(self):
        return asdict(self)


@dataclass(frozen=True)
class NominalDesign:
    """The healthy quadrotor's controller (before the failure): PD gains on the
    derived feedback linearization of (phi, theta, psi, z) (derive/nominal.py)
    and a PD position loop with small-angle attitude set points."""

    w_att: float = 30.0   # rad/s, critically damped roll and pitch
    w_pos: float = 1.0    # rad/s, critically damped position and altitude
    w_yaw: float = 2.0    # rad/s: yaw authority is small (tau_r = d (f1 - f2 + f3 - f4))

    def gains(self):
        return {"kp_att": self.w_att ** 2, "kd_att": 2 * self.w_att,
                "kp_yaw": self.w_yaw ** 2, "kd_yaw": 2 * self.w_yaw,
                "kp_pos": self.w_pos ** 2, "kd_pos": 2 * self.w_pos,
                "kp_alt": self.w_pos ** 2, "kd_alt": 2 * self.w_pos}
