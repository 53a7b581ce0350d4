"""The 12-state verification model (Sec. II.B, Eqs. 2-5) by Newton-Euler, in plain numpy.

An independent second formulation for the tests: written from the geometry
(rotor positions, spin directions, rotation matrix, Euler-rate map), not from
derive/ and not from the paper's closed forms.

Conventions (the paper's): Earth frame z up, gravity along -z; Z-Y-X Euler
angles, R = Rz(psi) Ry(theta) Rx(phi) maps body to Earth; thrust along z_B;
rotors M1 at +l x_B (front), M2 at -l y_B, M3 at -l x_B, M4 at +l y_B
(Eq. 2: tau_p = l(f4 - f2), tau_q = l(f3 - f1)); M1, M3 spin clockwise and
M2, M4 counter-clockwise seen from above; f_j = b w_j^2; translational drag
k_t v (Earth frame), rotational drag k_r Omega (body frame).
"""
import numpy as np

from rotorloss.vehicle import Vehicle

PARAM_ORDER = ("m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b")
P = dict(zip(PARAM_ORDER, Vehicle.paper().params))

# rotor positions in the body frame (Eq. 2's torques follow from r x f e_z)
ARM = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# spin about +z_B seen from above: M1, M3 clockwise (-1), M2, M4 counter-clockwise (+1)
SPIN = np.array([-1.0, +1.0, -1.0, +1.0])
EZ = np.array([0.0, 0.0, 1.0])


def params_vector(**override):
    q = {**P, **override}
    return np.array([q[k] for k in PARAM_ORDER])


def rotation(phi, theta, psi):
    """Body-to-Earth rotation, Z-Y-X Euler angles: Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    Rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def euler_rate_map(phi, theta):
    """W with (p, q, r) = W (phi', theta', psi'): the body rate is the sum of
    psi' about z_Earth, theta' about the intermediate y and phi' about x_B,
    each expressed in the body frame."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    Rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    e1, e2, e3 = np.eye(3)
    return np.c_[e1, Rx.T @ e2, Rx.T @ Ry.T @ e3]


def rotor_angular_momentum(f, q):
    """Body-frame angular momentum of the four propellers, I_R sum_j s_j w_j e_z, f_j = b w_j^2."""
    w = np.sqrt(np.maximum(np.asarray(f, dtype=float), 0.0) / q["b"])
    return q["IR"] * np.dot(SPIN, w) * EZ


def body_wrench(f, q):
    """(total thrust, body torque) of the four rotors from the geometry.

    Each rotor pushes f_j along z_B at its arm (r_j x f_j e_z) and its drag
    torque, d f_j, turns the body against the rotor's spin (-s_j d f_j e_z)."""
    f = np.asarray(f, dtype=float)
    torque = sum(np.cross(q["l"] * ARM[j], f[j] * EZ) - SPIN[j] * q["d"] * f[j] * EZ for j in range(4))
    return f.sum(), torque


def gyroscopic_moment(omega, f, q):
    """Reaction of the spinning propellers on the body: their angular momentum h
    is fixed in the body, so turning the body at omega needs d h/dt = omega x h
    from the body, which feels -omega x h (Euler's equation of body + rotors)."""
    return -np.cross(omega, rotor_angular_momentum(f, q))


def xdot_reference(x, f, q=P):
    """12-state verification model by Newton-Euler, x = (phi, theta, psi, p, q, r, x, y, z, vx, vy, vz)."""
    phi, theta, psi = x[0:3]
    omega, vel = np.asarray(x[3:6]), np.asarray(x[9:12])
    I = np.diag([q["Ixx"], q["Ixx"], q["Izz"]])
    thrust, tau = body_wrench(f, q)
    accel = (rotation(phi, theta, psi) @ (thrust * EZ) - q["m"] * q["g"] * EZ - q["kt"] * vel) / q["m"]
    domega = np.linalg.solve(I, tau - np.cross(omega, I @ omega) - q["kr"] * omega
                             + gyroscopic_moment(omega, f, q))
    deuler = np.linalg.solve(euler_rate_map(phi, theta), omega)
    return np.concatenate([deuler, domega, vel, accel])


def thrusts_for_inputs(u, rotor, q=P):
    """The four thrusts for u = (u_f, kept torque, tau_r) with rotor ``rotor`` stopped:
    Eq. (4)'s rows (u_f, tau_p or tau_q, tau_r) solved for the three other rotors."""
    l, d = q["l"], q["d"]
    A4 = np.array([[1, 1, 1, 1], [0, -l, 0, l], [-l, 0, l, 0], [d, -d, d, -d]], dtype=float)
    rows = [0, 2, 3] if rotor in (2, 4) else [0, 1, 3]   # M2, M4 act on tau_p; M1, M3 on tau_q
    cols = [k for k in range(4) if k != rotor - 1]
    f = np.zeros(4)
    f[cols] = np.linalg.solve(A4[np.ix_(rows, cols)], np.asarray(u, dtype=float))
    return f
