"""Rigid-body quadrotor model of Sec. II (Eqs. 1-5), as SymPy expressions.

Conventions (paper, kept): Earth frame z up, gravity along -z; Z-Y-X Euler
angles (psi, theta, phi); body z axis along the thrust; rotors M1 (front) and
M3 (rear) spin clockwise, M2 and M4 counter-clockwise.
"""
from __future__ import annotations

import sympy as sp

# Parameter vector of every generated function, in this order (README: C API).
PARAM_NAMES = ("m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b")
m, g, Ixx, Izz, l, d, kr, kt, IR, b = PARAMS = sp.symbols(PARAM_NAMES, positive=True)
Iyy = Ixx  # symmetric frame (assumption 1 of Sec. II.A)

# Full state of Eq. (12).
STATE_NAMES = ("phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz")
STATE = sp.symbols(STATE_NAMES, real=True)
THRUSTS = sp.symbols("f1:5", real=True)

# Allocation, Eq. (4): [u_f, tau_p, tau_q, tau_r] = ALLOCATION * [f1, f2, f3, f4].
ALLOCATION = sp.Matrix([
    [1, 1, 1, 1],
    [0, -l, 0, l],
    [-l, 0, l, 0],
    [d, -d, d, -d],
])
WRENCH_NAMES = ("u_f", "tau_p", "tau_q", "tau_r")

# Spin direction of each rotor seen from above: +1 counter-clockwise (M2, M4),
# -1 clockwise (M1, M3), Fig. 1.  Sign of each rotor's angular momentum on z_B.
SPIN_DIRECTION = (-1, +1, -1, +1)


def rigid_body_rhs(wrench, extra_moment=(0, 0, 0)):
    """Right-hand side of Eq. (3) in the state of Eq. (12).

    Parameters
    ----------
    wrench : sequence of 4 sympy expressions
        Body-frame lift and torques (u_f, tau_p, tau_q, tau_r).
    extra_moment : sequence of 3 sympy expressions
        A body-frame moment added to the torques (the gyroscopic moment of
        Eq. 5 in the verification model; zero in the control model).

    Returns
    -------
    sympy.Matrix (12 x 1)
    """
    phi, theta, psi, p, q, r, _x, _y, _z, vx, vy, vz = STATE
    u_f, tau_p, tau_q, tau_r = wrench
    mx, my, mz = extra_moment
    S, C, T = sp.sin, sp.cos, sp.tan
    return sp.Matrix([
        p + q * S(phi) * T(theta) + r * C(phi) * T(theta),                    # Eq. 3, phi'
        q * C(phi) - r * S(phi),                                              # Eq. 3, theta'
        (q * S(phi) + r * C(phi)) / C(theta),                                 # Eq. 3, psi'
        (-kr * p - q * r * (Izz - Iyy) + tau_p + mx) / Ixx,                   # Eq. 3, p'
        (-kr * q - p * r * (Ixx - Izz) + tau_q + my) / Iyy,                   # Eq. 3, q'
        (-kr * r - p * q * (Iyy - Ixx) + tau_r + mz) / Izz,                   # Eq. 3, r'
        vx,
        vy,
        vz,
        # Eq. 3 translational lines, with k_t as translational drag (erratum 1)
        ((C(phi) * C(psi) * S(theta) + S(phi) * S(psi)) * u_f - kt * vx) / m,
        ((C(phi) * S(theta) * S(psi) - C(psi) * S(phi)) * u_f - kt * vy) / m,
        (C(theta) * C(phi) * u_f - m * g - kt * vz) / m,
    ])


def rotor_speeds(thrusts):
    """Rotor speeds w_j >= 0 from the thrusts, f_j = b w_j^2 (docs/derivation.md: an assumed b)."""
    return [sp.sqrt(sp.Max(f, 0) / b) for f in thrusts]


def gyroscopic_moment(thrusts):
    """Blade gyroscopic moment of Eq. (5), body frame.

    m_g = I_R (Omega x e_z)(w1 + w3 - w2 - w4): the clockwise rotors M1, M3
    carry angular momentum -I_R w e_z, and the body feels -Omega x h.
    """
    p, q = STATE[3], STATE[4]
    w = rotor_speeds(thrusts)
    net = -sum(s * wj for s, wj in zip(SPIN_DIRECTION, w))   # w1 + w3 - w2 - w4
    omega_cross_ez = (q, -p, 0)                               # (p, q, r) x (0, 0, 1)
    return [IR * c * net for c in omega_cross_ez]


def verification_plant():
    """12-state verification model of Sec. II.B with the four thrusts as input.

    Includes the gyroscopic moment of Eq. (5).  Saturation and rate limits
    are actuator effects and live in the simulator, not here.
    """
    wrench = list(ALLOCATION * sp.Matrix(THRUSTS))
    return rigid_body_rhs(wrench, gyroscopic_moment(THRUSTS))
