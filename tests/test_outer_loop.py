"""Outer-loop building blocks (Sec. III.C.2), the failure-scenario plumbing, and
the measured limitation of the full three-input inner loop (docs/outer_loop.md)."""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.outer_design import NominalDesign, OuterLoopDesign
from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.simulator import Simulator


@pytest.fixture(scope="module", params=(1, 2, 3, 4))
def case(request, clib):
    return FailureCase(request.param, library=clib)


def outer_references(case, x, accel):
    """The onboard controller's outer loop (Eqs. 29b, 31), through its public
    API, with a pure proportional loop of gain 1 so that the commanded
    Earth-frame acceleration is exactly ``accel``: one rl_step in the fault-
    tolerant mode, then read the references it set.  Every failed rotor flies
    its own law here (pitch_frame 0: the equations in the vehicle's angles;
    the reflected frame of rotors 2 and 4: tests/test_pitch_frame.py)."""
    v = case.vehicle
    design = build_design(v)
    D = design.struct
    D.pitch_frame = 0
    # a = kd (pv e - v) + ki int(e) with kd = pv = 1, ki = 0, no speed limit: a = e at rest
    D.kd_xy, D.pv_xy, D.ki_xy, D.kd_z, D.pv_z, D.ki_z = 1.0, 1.0, 0.0, 1.0, 1.0, 0.0
    D.v_max_xy = D.v_max_z = 0.0
    D.tilt_ref_max, D.spin_band, D.spin_slew = 1.0, 0.9, 0.0
    x = np.asarray(x, dtype=float)
    ctl = OnboardController(design, position=x[6:9], yaw=x[2])
    ctl.set_target(x[6:9] + np.asarray(accel))
    ctl.report_failure(case.rotor)
    # at rest: the drag compensation (kt/m v) is zero
    code, _f = ctl.step(x)
    assert code == 1
    phi_d, theta_d, r_d = ctl.references
    return np.array([phi_d, theta_d, r_d - case.r_bar])


@pytest.mark.parametrize("psi", np.linspace(0, 2 * np.pi, 13)[:-1])
def test_rotation_of_eq31_produces_the_commanded_acceleration(case, psi):
    """At every yaw angle, (phi_d, theta_d) from Eq. 31 + 29b give back the
    commanded Earth-frame acceleration through Eqs. 28d-e."""
    v = case.vehicle
    x = np.zeros(12)
    x[2], x[5], x[6:9] = psi, case.r_bar, (1.0, -2.0, 3.0)
    a = np.array([0.4, -0.7, 1.1])
    phi_d, theta_d, dr_d = outer_references(case, x, a)
    ut3 = a[2] + v.g
    ax = (theta_d * np.cos(psi) + phi_d * np.sin(psi)) * ut3   # Eq. 28d, u_1/m = u~3
    ay = (theta_d * np.sin(psi) - phi_d * np.cos(psi)) * ut3   # Eq. 28e
    np.testing.assert_allclose([ax, ay], a[:2], atol=1e-12)
    # altitude through the spin rate (Eq. 29b), with this case's spin direction
    r_d = dr_d + case.r_bar
    assert np.sign(r_d) == np.sign(case.r_bar)
    assert abs(r_d) == pytest.approx(ut3 * v.d * v.m / v.kr, rel=1e-12)


def test_spin_direction_of_the_set_point(clib):
    """Rotors 1, 3 spin clockwise (r < 0), rotors 2, 4 counter-clockwise."""
    for j, sign in ((1, -1), (2, 1), (3, -1), (4, 1)):
        case = FailureCase(j, library=clib)
        x = np.zeros(12)
        x[5] = case.r_bar
        assert np.sign(outer_references(case, x, (0, 0, 0))[2] + case.r_bar) == sign


def test_healthy_quadrotor_holds_hover_under_the_nominal_law(clib):
    """The no-failure case (derive/nominal.py) before any failure."""
    case = FailureCase(2, library=clib)
    sim = Simulator(case)
    x0 = np.zeros(12)
    x0[[0, 1, 8]] = (0.05, -0.03, 2.0)
    outer = {**OuterLoopDesign().gains(), "target": (0.3, -0.2, 2.5)}
    failure = {"t_fail": 1e9, "detect_delay": 0.1, **NominalDesign().gains()}
    r = sim.run(30.0, x0=x0, outer=outer, failure=failure)
    assert r.status == "ok"
    assert np.all(r["mode"] == 0)
    np.testing.assert_allclose([r["x"][-1], r["y"][-1], r["z"][-1]], (0.3, -0.2, 2.5), atol=2e-3)
    assert abs(r["phi"][-1]) < 1e-4 and abs(r["theta"][-1]) < 1e-4


def test_failure_is_injected_and_the_controller_switches(clib):
    case = FailureCase(3, library=clib)
    sim = Simulator(case)
    x0 = np.zeros(12)
    x0[8] = 2.0
    outer = {**OuterLoopDesign().gains(), "target": (0, 0, 2)}
    failure = {"t_fail": 2.0, "detect_delay": 0.1, **NominalDesign().gains()}
    r = sim.run(3.0, x0=x0, outer=outer, failure=failure)
    t = r.t
    assert np.all(r["f3"][t >= 2.0] == 0.0) and np.all(r["f3"][t < 1.99] > 1.0)
    assert np.all(r["mode"][t < 2.1 - 1e-9] == 0) and np.all(r["mode"][t >= 2.1 + 1e-9] == 1)
    assert np.all(np.isfinite(r.table))


def test_roll_authority_is_one_sided_at_the_spinning_hover(clib):
    """Measured limitation (docs/outer_loop.md): the opposite rotor sits at
    f_min = 0 at the hover, so a body-roll reference is tracked in one sign only."""
    case = FailureCase(2, library=clib)
    sim = Simulator(case, inner="full")
    x0 = np.zeros(12)
    x0[5], x0[8] = case.r_bar, 20.0
    up = sim.run(20.0, x0=x0, refs=(0.02, 0.0, None), check_ground=False)
    down = sim.run(20.0, x0=x0, refs=(-0.02, 0.0, None), check_ground=False)
    assert abs(up["phi"][-1] - 0.02) < 1e-4
    assert abs(down["phi"][-1]) < 0.1 * 0.02   # not reached: f4 >= 0 cannot roll it back
    assert np.all(down["f4"] >= 0.0)


@pytest.mark.parametrize("rotor", [1, 2])
def test_drag_is_compensated_per_axis_with_its_own_velocity(clib, rotor):
    """Eqs. 30-32 with the drag compensated (outer_design): a = kd (pv e - v) + ki int(e)
    + (k_t/m) v on each axis with that axis' velocity.  With kd = pv = 1, ki = 0 the
    references must reproduce a = e - v + (k_t/m) v through Eqs. 28d-e and 29b,
    at a velocity with three different components and a large k_t."""
    from rotorloss.vehicle import Vehicle
    case = FailureCase(rotor, vehicle=Vehicle.paper(kt=0.4), library=clib)
    v = case.vehicle
    x = np.zeros(12)
    x[2], x[5], x[6:9], x[9:12] = 0.7, case.r_bar, (1.0, -2.0, 3.0), (0.3, -0.5, 0.7)
    e = np.array([0.4, -0.7, 1.1])
    design = build_design(v)
    D = design.struct
    D.kd_xy, D.pv_xy, D.ki_xy, D.kd_z, D.pv_z, D.ki_z = 1.0, 1.0, 0.0, 1.0, 1.0, 0.0
    D.v_max_xy = D.v_max_z = 0.0
    D.tilt_ref_max, D.spin_band, D.spin_slew = 1.0, 0.9, 0.0
    D.pitch_frame = 0   # the vehicle's own angles (the reflected frame: test_reflected_outer_loop)
    ctl = OnboardController(design, position=x[6:9], yaw=x[2])
    ctl.set_target(x[6:9] + e)
    ctl.report_failure(case.rotor)
    assert ctl.step(x)[0] == 1
    phi_d, theta_d, r_d = ctl.references
    a = e - x[9:12] + v.kt / v.m * x[9:12]
    psi, ut3 = x[2], abs(r_d) * v.kr / (v.d * v.m)      # Eq. 29b: r_d = ut3 m d / k_r
    assert ut3 == pytest.approx(a[2] + v.g, rel=1e-12)
    ax = (theta_d * np.cos(psi) + phi_d * np.sin(psi)) * ut3
    ay = (theta_d * np.sin(psi) - phi_d * np.cos(psi)) * ut3
    np.testing.assert_allclose([ax, ay], a[:2], atol=1e-12)
