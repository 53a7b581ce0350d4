"""The verification plant (Sec. II.B, Eqs. 2-5) written a second time, from first principles.

The generated ``plant`` comes from derive/model.py.  tests/newton_euler.py
writes the same physics independently in plain numpy, from the geometry rather
than from the paper's closed forms, and the two are compared at random points; physical
invariants (free fall, drag opposing motion, conservation of angular momentum,
the gyroscopic moment as the reaction to turning the rotors' angular momentum)
then check that the *physics* is right, not only that two codes agree.

Conventions (the paper's): Earth frame z up, gravity along -z; Z-Y-X Euler
angles, R = Rz(psi) Ry(theta) Rx(phi) maps body to Earth; thrust along z_B;
rotors M1 at +l x_B (front), M2 at -l y_B, M3 at -l x_B, M4 at +l y_B
(Eq. 2: tau_p = l(f4 - f2), tau_q = l(f3 - f1)); M1, M3 spin clockwise and
M2, M4 counter-clockwise seen from above; f_j = b w_j^2.
"""
import ctypes

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from newton_euler import P, params_vector, rotation, rotor_angular_momentum, xdot_reference
from rotorloss.native import default_library


@pytest.fixture(scope="module")
def plant():
    return default_library().function("plant")


def random_state(rng):
    x = np.empty(12)
    x[0:2] = rng.uniform(-1.2, 1.2, 2)       # |theta| < pi/2: Euler rates defined
    x[2] = rng.uniform(-np.pi, np.pi)
    x[3:6] = rng.uniform(-6, 6, 3)
    x[6:9] = rng.uniform(-10, 10, 3)
    x[9:12] = rng.uniform(-8, 8, 3)
    return x


def test_plant_matches_newton_euler(plant, rng):
    """Generated plant = this file's Newton-Euler model at 500 random states and
    thrusts (failed rotors included: thrust 0), to 1e-12 relative."""
    p = params_vector()
    worst = 0.0
    for k in range(500):
        x = random_state(rng)
        f = rng.uniform(0.0, 5.0, 4)
        f[k % 4] = 0.0 if k % 5 == 0 else f[k % 4]
        ref = xdot_reference(x, f)
        got = plant(x, f, p)
        worst = max(worst, np.max(np.abs(got - ref) / (1.0 + np.abs(ref))))
    assert worst < 1e-12, worst


@pytest.mark.parametrize("field", ["m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b"])
def test_every_parameter_enters_as_in_newton_euler(plant, rng, field):
    """Each parameter scaled by 1.7 on its own: the two models still agree, so
    no parameter slot is swapped or ignored (at the paper's values some terms are small)."""
    q = {**P, field: 1.7 * P[field]}
    p = params_vector(**q)
    for _ in range(50):
        x, f = random_state(rng), rng.uniform(0.0, 5.0, 4)
        ref = xdot_reference(x, f, q)
        np.testing.assert_allclose(plant(x, f, p), ref, rtol=1e-12, atol=1e-12)


def test_free_fall(plant, rng):
    """No thrust, at rest (so no drag): the vertical acceleration is -g at any attitude and spin."""
    p = params_vector()
    for _ in range(50):
        x = random_state(rng)
        x[9:12] = 0.0
        a = plant(x, np.zeros(4), p)[9:12]
        assert a[0] == 0.0 and a[1] == 0.0
        assert abs(a[2] + P["g"]) <= 4 * np.finfo(float).eps * P["g"], a[2]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_translational_drag_opposes_its_own_velocity_component(plant, rng, axis):
    """Only v_axis changed: only a_axis changes, by -k_t dv/m (drag along, and against, that axis)."""
    p = params_vector()
    for _ in range(20):
        x, f = random_state(rng), rng.uniform(0.0, 5.0, 4)
        x[9:12] = 0.0
        a0 = plant(x, f, p)[9:12]
        for dv in (2.5, -1.5):
            x1 = x.copy()
            x1[9 + axis] = dv
            da = plant(x1, f, p)[9:12] - a0
            expected = np.zeros(3)
            expected[axis] = -P["kt"] * dv / P["m"]
            np.testing.assert_allclose(da, expected, rtol=1e-9, atol=1e-12)
            assert np.sign(da[axis]) == -np.sign(dv)


def test_rotational_drag_opposes_each_body_rate(plant, rng):
    """k_r on minus k_r off = -k_r (p/Ixx, q/Iyy, r/Izz) (the paper's rotational drag, Eq. 3)."""
    on, off = params_vector(), params_vector(kr=0.0)
    for _ in range(50):
        x, f = random_state(rng), rng.uniform(0.0, 5.0, 4)
        d = plant(x, f, on)[3:6] - plant(x, f, off)[3:6]
        expected = -P["kr"] * x[3:6] / np.array([P["Ixx"], P["Ixx"], P["Izz"]])
        np.testing.assert_allclose(d, expected, rtol=1e-9, atol=1e-12)
        assert np.all(np.sign(d) == -np.sign(x[3:6]))


def test_gyroscopic_moment_is_the_reaction_to_turning_the_rotor_momentum(plant, rng):
    """I_R on minus I_R off, times the inertia, is -Omega x h with h the propellers'
    angular momentum (sum of s_j I_R w_j e_z, clockwise negative): perpendicular
    to the spin axis and to Omega, and zero when the net rotor momentum is zero."""
    on, off = params_vector(), params_vector(IR=0.0)
    I = np.array([P["Ixx"], P["Ixx"], P["Izz"]])
    for _ in range(50):
        x, f = random_state(rng), rng.uniform(0.0, 5.0, 4)
        mg = I * (plant(x, f, on)[3:6] - plant(x, f, off)[3:6])
        w = np.sqrt(f / P["b"])
        h = P["IR"] * (-w[0] + w[1] - w[2] + w[3])          # along +z_B
        p_, q_ = x[3], x[4]
        np.testing.assert_allclose(mg, [-q_ * h, p_ * h, 0.0], rtol=1e-9, atol=1e-15)
    # one case by hand: only M2 (counter-clockwise) turning, body rolling at +1 rad/s:
    # h = +I_R w2 e_z, -Omega x h = -(1,0,0) x (0,0,h) = (0, +h, 0): a positive pitch moment
    f = np.array([0.0, 2.0, 0.0, 0.0])
    x = np.zeros(12)
    x[3] = 1.0
    mg = I * (plant(x, f, on)[3:6] - plant(x, f, off)[3:6])
    assert mg[1] > 0 and abs(mg[0]) < 1e-15 and abs(mg[2]) < 1e-15
    np.testing.assert_allclose(mg[1], P["IR"] * np.sqrt(2.0 / P["b"]), rtol=1e-12)


def _integrate(plant, x0, f, p, t_end):
    sol = solve_ivp(lambda t, x: plant(x, f, p), (0.0, t_end), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=False, t_eval=np.linspace(0, t_end, 21))
    assert sol.success
    return sol.y.T


def test_body_angular_momentum_conserved_without_torques(plant):
    """Drag and gyroscopic term off, four equal thrusts (no torque): the Earth-frame
    angular momentum R I Omega and the rotational energy are constant along a tumble."""
    p = params_vector(kr=0.0, kt=0.0, IR=0.0)
    x0 = np.zeros(12)
    x0[0:6] = (0.3, -0.2, 0.5, 2.0, -3.0, 1.5)
    I = np.diag([P["Ixx"], P["Ixx"], P["Izz"]])
    traj = _integrate(plant, x0, np.full(4, 1.3), p, 2.0)
    L = np.array([rotation(*x[0:3]) @ I @ x[3:6] for x in traj])
    E = np.array([0.5 * x[3:6] @ I @ x[3:6] for x in traj])
    assert np.max(np.abs(L - L[0])) < 1e-9 * np.linalg.norm(L[0])
    assert np.max(np.abs(E - E[0])) < 1e-9 * E[0]
    # and the motion is not trivial: the body-frame rates do change
    assert np.ptp(traj[:, 3]) > 0.5


def test_total_angular_momentum_with_spinning_propellers_is_conserved(plant):
    """Gyroscopic term on, yaw drag d = 0 and f1 = f3 != f2 = f4 (no torque, net
    rotor momentum h != 0): body + propellers conserve R (I Omega + h).  With the
    sign of Eq. 5 flipped, R (I Omega - h) would be conserved instead."""
    q = {**P, "kr": 0.0, "kt": 0.0, "d": 0.0, "IR": 1e-3}   # a large I_R makes the effect visible
    p = params_vector(**q)
    f = np.array([1.0, 3.0, 1.0, 3.0])
    h = rotor_angular_momentum(f, q)
    assert np.linalg.norm(h) > 0
    x0 = np.zeros(12)
    x0[0:6] = (0.2, 0.1, -0.4, 2.0, -1.0, 0.5)
    I = np.diag([P["Ixx"], P["Ixx"], P["Izz"]])
    traj = _integrate(plant, x0, f, p, 2.0)
    total = np.array([rotation(*x[0:3]) @ (I @ x[3:6] + h) for x in traj])
    flipped = np.array([rotation(*x[0:3]) @ (I @ x[3:6] - h) for x in traj])
    scale = np.linalg.norm(total[0])
    assert np.max(np.abs(total - total[0])) < 1e-9 * scale
    assert np.max(np.abs(flipped - flipped[0])) > 1e-3 * scale   # the test can tell the sign


# -- RK4 of the compiled world (csrc/world.c) --------------------------------------

def _world_rk4():
    """rl_world_rk4 of the flight library (csrc/world.c linked with the generated plant)."""
    from rotorloss.native import flight_library
    fn = flight_library("double").lib.rl_world_rk4
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_long]

    def step(params, x, f, h, steps):
        params = np.ascontiguousarray(params, dtype=float)
        x = np.array(x, dtype=float)
        f = np.ascontiguousarray(f, dtype=float)
        rc = fn(params.ctypes.data, x.ctypes.data, f.ctypes.data, h, steps)
        assert rc == 0, rc
        return x
    return step


def test_world_rk4_is_fourth_order():
    """A tumbling vehicle with unbalanced thrusts for 1 s: the error against a
    tight DOP853 reference falls ~16x per halving of h (a wrong RK4 stage or
    weight drops the order to 1-3: ratios 2-8)."""
    step = _world_rk4()
    p = params_vector()
    x0 = np.array([0.3, -0.2, 0.5, 4.0, -3.0, 2.0, 1.0, 2.0, 3.0, 0.5, -0.5, 1.0])
    f = np.array([0.5, 3.0, 1.5, 4.5])
    ref = solve_ivp(lambda t, x: xdot_reference(x, f), (0.0, 1.0), x0, method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    hs = (0.01, 0.005, 0.0025)   # asymptotic regime: measured 17.1, 16.4 for classical RK4
    errs = [np.max(np.abs(step(p, x0, f, h, round(1.0 / h)) - ref)) for h in hs]
    assert errs[-1] > 1e-10, errs          # well above the reference's own error
    for e1, e2 in zip(errs, errs[1:]):
        assert 13.0 < e1 / e2 < 19.0, errs


# classical RK4 as a Butcher tableau (Kutta 1901): A, b (the nodes c do not enter:
# constant thrusts make the plant autonomous)
RK4_A = ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0))
RK4_B = (1 / 6, 1 / 3, 1 / 3, 1 / 6)


def test_world_rk4_step_is_the_classical_tableau(plant, rng):
    """One step of rl_world_rk4 = the tableau evaluated here on the same plant,
    every state component, at random states and thrusts (catches a stale or
    skipped component in one stage, which the max-error order test can miss
    when that component's error is small)."""
    step = _world_rk4()
    p = params_vector()
    for _ in range(30):
        x, f = random_state(rng), rng.uniform(0.0, 5.0, 4)
        h = 0.01
        k = []
        for a_row in RK4_A:
            k.append(plant(x + h * sum(a * kj for a, kj in zip(a_row, k)), f, p) if a_row else plant(x, f, p))
        ref = x + h * sum(b * kj for b, kj in zip(RK4_B, k))
        got = step(p, x, f, h, 1)
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * np.abs(x).max())


def test_world_rk4_zero_steps_leave_the_state_and_bad_steps_are_refused():
    step = _world_rk4()
    x0 = np.arange(12) * 0.1
    np.testing.assert_array_equal(step(params_vector(), x0, np.ones(4), 0.01, 0), x0)
    from rotorloss.native import flight_library
    fn = flight_library("double").lib.rl_world_rk4
    p, x, f = params_vector(), x0.copy(), np.ones(4)
    for h, n in ((0.0, 1), (-0.01, 1), (float("nan"), 1), (0.01, -1)):
        assert fn(p.ctypes.data, x.ctypes.data, f.ctypes.data, h, n) != 0
    np.testing.assert_array_equal(x, x0)
