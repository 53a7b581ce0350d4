"""The onboard controller's (csrc/rotorloss.c) documented rules, one call at a time.

Expected behaviour from the header and the documents: rl_init_design refuses a
design whose inner loop of any failure case is out of range; the attitude
reference must be finite in all three components; the law is refused
*beyond* |phi|, |theta| = tilt_max_law (the bound itself is evaluated); the
detector isolates a rotor only when "the residual on the other axis is
smaller than the one along its signature" (docs/fault_detection.md) and has
no score before its window is full; the healthy position loop works at any
yaw; the spin trim holds a lighter or heavier vehicle (docs/robustness.md:
the trim outside the +-30 % band, +-0.6 g); and the world seeds the
controller's thrust model with the thrusts it starts from.
"""
from dataclasses import replace

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.controller import ControllerError, OnboardController
from rotorloss.design import build_design
from rotorloss.failure_case import TILT_MAX_LAW
from rotorloss.outer_design import OuterLoopDesign
from rotorloss.simulator import Simulator
from rotorloss.vehicle import Vehicle


@pytest.fixture(scope="module")
def design():
    return build_design()


@pytest.mark.parametrize("slot", [0, 1, 2, 3])
def test_a_bad_inner_design_of_any_rotor_is_refused(slot):
    d = build_design()
    d.struct.inner[slot].ny = 4                 # neither 3 (outputs) nor 5 (state feedback)
    with pytest.raises(ControllerError, match="rl_init_design"):
        OnboardController(d)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_attitude_reference_must_be_finite_in_every_component(design, k):
    ctl = OnboardController(design)
    ref = [0.0, 0.0, 1.0]
    ref[k] = np.nan
    with pytest.raises(ControllerError, match="rl_set_attitude_reference"):
        ctl.set_attitude_reference(ref)


def test_the_tilt_bound_itself_is_evaluated(design):
    """Refused beyond tilt_max_law (error -2), evaluated at it."""
    assert design.struct.tilt_max_law == TILT_MAX_LAW
    for k in (0, 1):
        x = np.zeros(12)
        x[8] = 2.0
        x[k] = TILT_MAX_LAW
        assert OnboardController(design, position=(0, 0, 2)).step(x)[0] == 0
        x[k] = np.nextafter(TILT_MAX_LAW, 2.0)
        assert OnboardController(design, position=(0, 0, 2)).step(x)[0] == -2


def test_detector_isolates_only_along_the_signature(design):
    """A residual with Rq > Rp > 0: rotor 1 (+q) has the larger residual along its
    signature and a smaller one across it; rotor 2 (+p) scores higher (its thrust is
    lower, so its complete loss is smaller) but its across component exceeds its
    along one.  The candidate must be rotor 1, with rotor 1's score."""
    D = design.struct
    n = D.det_window
    ctl = OnboardController(design, position=(0, 0, 2))
    f = np.array([3.0, 0.5, 3.0, 0.5])          # f4 - f2 = f3 - f1 = 0: no predicted change
    ctl.set_thrust_estimate(f)
    st = ctl.state
    st.det_filled, st.det_head, st.det_candidate, st.det_count = 10 * n, 0, 0, 0
    st.det_rate[:2 * n] = [0.0] * (2 * n)
    st.det_pred[:2 * n] = [0.0] * (2 * n)
    st.det_thrust[:4 * n] = list(np.tile(f, n))
    k = (n - 1) * D.Ts * D.l_over_Ixx           # residual of a complete loss per newton
    Rq = D.det_noise + 0.6 * k * f[0]           # rotor 1's score 0.6
    Rp = D.det_noise + 0.9 * k * f[1]           # rotor 2's score 0.9, but |Rq| > Rp
    assert Rq > Rp > 0
    x = np.zeros(12)
    x[3], x[4], x[8] = Rp, Rq, 2.0
    assert ctl.step(x)[0] == 0
    assert st.det_candidate == 1
    assert st.det_score == pytest.approx(0.6, rel=1e-9)


def test_detector_has_no_score_before_its_window_is_full(design):
    ctl = OnboardController(design, position=(0, 0, 2))
    x = np.zeros(12)
    x[8] = 2.0
    for _ in range(design.struct.det_window):
        ctl.step(x)
        assert ctl.state.det_score == 0.0 and ctl.state.det_candidate == 0


@pytest.mark.parametrize("psi", [1.0, 2.5, -2.0])
def test_healthy_position_loop_at_any_yaw(psi):
    """Hold (1, -1, 2.5) m from (0, 0, 2) m with the vehicle yawed: the position
    errors are rotated into the body by the measured yaw."""
    case = FailureCase(2)
    sim = sc.outer_simulator(case)
    x0 = np.zeros(12)
    x0[2], x0[8] = psi, 2.0
    r = sim.run(25.0, x0=x0, outer={"target": (1.0, -1.0, 2.5)}, failure={"t_fail": None})
    assert r.status == "ok" and np.all(r["mode"] == 0)
    np.testing.assert_allclose([r["x"][-1], r["y"][-1], r["z"][-1]], (1.0, -1.0, 2.5), atol=0.02)


@pytest.mark.parametrize("mass", [0.45, 0.55])
def test_spin_trim_holds_a_lighter_and_a_heavier_vehicle(mass):
    """The controller believes 0.5 kg; the true vehicle is 10 % lighter or heavier.
    The hover needs u~3 = 0.9 g or 1.1 g: the trim (within +-0.6 g) must take up
    the 0.1 g either way, so the hover ends at the target."""
    case = FailureCase(2)
    sim = sc.outer_simulator(case, true_vehicle=Vehicle.paper(m=mass, name="off"))
    r, _ = sc.run_outer(case, sim=sim, duration=60.0)
    assert r.status == "ok"
    assert abs(r["z"][-1] - 1.0) < 0.02 and abs(r["x"][-1]) < 0.05 and abs(r["y"][-1]) < 0.05


def test_world_seeds_the_thrust_model_with_its_initial_thrusts():
    """The inner flight (failed from the start) replayed call by call into a fresh
    controller seeded with the world's initial thrusts reproduces every command."""
    case = FailureCase(2)
    sim = Simulator(case)
    x0 = sc.inner_initial_state(case)
    r = sim.run(0.5, x0=x0, check_ground=False, measurements=True)
    f0 = case.allocation(case.u_eq)
    f0[case.rotor - 1] = 0.0
    ctl = OnboardController(sim.onboard, position=x0[6:9], yaw=x0[2])
    ctl.set_attitude_reference((0.0, 0.0, case.r_bar))
    ctl.set_thrust_estimate(np.clip(f0, case.vehicle.f_min, case.vehicle.f_max))
    ctl.report_failure(case.rotor)
    cmds = np.c_[r["f1_cmd"], r["f2_cmd"], r["f3_cmd"], r["f4_cmd"]]
    for k in range(len(r.t)):
        code, f = ctl.step(r.measurements[k])
        assert code == 1
        np.testing.assert_array_equal(f, cmds[k])


def test_a_metrics_only_flight_has_an_empty_log():
    case = FailureCase(2)
    r, _ = sc.run_failure(case, duration=3.0, sim=sc.outer_simulator(case), log=False)
    assert r.log.shape == (0, r.log.shape[1]) and r.summary["rows"] == 3001


def test_a_fresh_controller_models_the_hover_thrust(design):
    """Before any estimate is given, the thrust model is the healthy hover, m g / 4 per rotor."""
    v = design.vehicle
    np.testing.assert_allclose(OnboardController(design).state.f_est[:], [v.m * v.g / 4] * 4, rtol=1e-15)


def test_a_score_of_exactly_the_ratio_is_a_candidate(design):
    """fault_detection.md: a candidate when its score "is at least 0.4": the ratio itself counts."""
    def one_step(ratio):
        d = build_design()
        d.struct.det_ratio = ratio
        ctl = OnboardController(d, position=(0, 0, 2))
        f = np.array([2.0, 2.0, 2.0, 2.0])
        ctl.set_thrust_estimate(f)
        st, n = ctl.state, d.struct.det_window
        st.det_filled, st.det_head, st.det_candidate, st.det_count = 10 * n, 0, 0, 0
        st.det_rate[:2 * n] = [0.0] * (2 * n)
        st.det_pred[:2 * n] = [0.0] * (2 * n)
        st.det_thrust[:4 * n] = list(np.tile(f, n))
        k = (n - 1) * d.struct.Ts * d.struct.l_over_Ixx
        x = np.zeros(12)
        x[4], x[8] = d.struct.det_noise + 0.5 * k * f[0], 2.0      # rotor 1's score about 0.5
        ctl.step(x)
        return st.det_candidate, st.det_score
    _, score = one_step(0.4)
    assert score == pytest.approx(0.5, rel=1e-9)
    assert one_step(score) == (1, score)                          # exactly at the ratio
    assert one_step(np.nextafter(score, 1.0))[0] == 0             # just above it: none


def outer_step(case, x, e, **fields):
    """One fault-tolerant rl_step right after the hand-over, with a pure PD(+I)
    outer loop (kd = pv = 1) and the given design fields; returns the references
    and the design vehicle."""
    design = build_design(case.vehicle)
    D = design.struct
    D.kd_xy, D.pv_xy, D.ki_xy, D.kd_z, D.pv_z, D.ki_z = 1.0, 1.0, 0.0, 1.0, 1.0, 0.0
    D.v_max_xy = D.v_max_z = 0.0
    D.tilt_ref_max, D.spin_band, D.spin_slew = 1.0, 0.9, 0.0
    D.pitch_frame = 0  # the failed rotor's own law: Eqs. 29b and 31 in the vehicle's angles
    oi = fields.pop("oi", None)
    for k, v in fields.items():
        setattr(D, k, v)
    ctl = OnboardController(design, position=x[6:9], yaw=x[2])
    ctl.set_target(x[6:9] + e)
    ctl.report_failure(case.rotor)
    if oi is not None:
        ctl.state.oi[:3] = list(oi)
    assert ctl.step(x)[0] == 1
    return ctl.references, case.vehicle


def earth_accel(refs, psi, v):
    phi_d, theta_d, r_d = refs
    ut3 = abs(r_d) * v.kr / (v.d * v.m)                     # Eq. 29b
    return np.array([(theta_d * np.cos(psi) + phi_d * np.sin(psi)) * ut3,
                     (theta_d * np.sin(psi) - phi_d * np.cos(psi)) * ut3, ut3 - v.g])


def test_each_horizontal_axis_integrates_its_own_error():
    """a = kd (pv e - v) + ki int(e): x with the x integral, y with the y integral."""
    case = FailureCase(2)
    x = np.zeros(12)
    x[2], x[5], x[6:9] = 0.4, case.r_bar, (1.0, -2.0, 3.0)
    e = np.array([0.3, -0.5, 0.2])
    oi = (0.4, -0.9, 0.0)
    refs, v = outer_step(case, x, e, ki_xy=0.5, oi=oi)
    expect = e + 0.5 * np.array([oi[0], oi[1], 0.0])
    np.testing.assert_allclose(earth_accel(refs, x[2], v), expect, atol=1e-12)


def test_without_slew_the_spin_set_point_steps_to_the_outer_loops():
    """The design before the campaigns (spin_slew = 0): at the hand-over the spin set
    point is Eq. 29b's at once, whatever the measured spin (here 1.5 r_bar)."""
    case = FailureCase(2)
    x = np.zeros(12)
    x[5], x[6:9] = 1.5 * case.r_bar, (0.0, 0.0, 3.0)
    e = np.array([0.0, 0.0, 0.3])
    refs, v = outer_step(case, x, e)
    assert refs[2] == pytest.approx((e[2] + v.g) * v.m * v.d / v.kr, rel=1e-12)


def test_the_acceleration_feedforward_tilts_the_healthy_vehicle(design):
    """rl_set_feedforward, acceleration: at rest on the set point, the healthy
    law's attitude set points are the small-angle tilt that gives the
    fed-forward Earth-frame acceleration, a = g R(psi) (theta, -phi), within
    the documented healthy tilt limit (0.15 rad, robustness.md); NaN and inf
    are refused and leave the feedforward as it was; refused once fault
    tolerant, and cleared by the hand-over."""
    from rotorloss.outer_design import OuterLoopDesign
    g, psi = design.vehicle.g, 0.7
    x = np.zeros(12)
    x[2], x[8] = psi, 2.0
    a = np.array([0.5, -0.3, 0.0])
    ctl = OnboardController(design, position=x[6:9], yaw=psi)
    ctl.set_feedforward(accel=a)
    assert ctl.step(x)[0] == 0
    phi_d, theta_d, _ = ctl.references
    c, s = np.cos(psi), np.sin(psi)
    assert g * (c * theta_d + s * phi_d) == pytest.approx(a[0], abs=1e-12)
    assert g * (s * theta_d - c * phi_d) == pytest.approx(a[1], abs=1e-12)
    for bad in (np.nan, np.inf):
        with pytest.raises(ControllerError, match="rl_set_feedforward"):
            ctl.set_feedforward(accel=(0.0, bad, 0.0))
        assert list(ctl.state.acc_ff) == pytest.approx(list(a), abs=1e-15)
    # far beyond the tilt limit: clamped at it
    ctl.set_feedforward(vel=(0.5, -0.3, 0.2), accel=(100.0, 0.0, 0.0))
    ctl.step(x)
    assert np.max(np.abs(ctl.references[:2])) == pytest.approx(OuterLoopDesign().tilt_ref_max, abs=1e-15)
    ctl.report_failure(2)
    assert list(ctl.state.acc_ff) == [0.0, 0.0, 0.0] and list(ctl.state.vel_ff) == [0.0, 0.0, 0.0]
    with pytest.raises(ControllerError, match="rl_set_feedforward"):
        ctl.set_feedforward(accel=(1.0, 0.0, 0.0))


def test_the_vertical_feedforward_enters_the_altitude_loop(design):
    """The vertical parts: with the vehicle on its set point at the fed-forward
    velocity, the altitude loop commands exactly the fed-forward acceleration
    (kd (pv e + v_ff - v) + ki int e + a_ff = a_ff at e = 0, int e = 0,
    v = v_ff); without the velocity feedforward the same state commands
    kd v_ff of braking on top."""
    v = design.vehicle
    x = np.zeros(12)
    x[8], x[11] = 2.0, 0.8
    on = OnboardController(design, position=x[6:9], yaw=0.0)
    on.set_feedforward(vel=(0.0, 0.0, 0.8), accel=(0.0, 0.0, 0.5))
    f_on = on.step(x)[1]
    off = OnboardController(design, position=x[6:9], yaw=0.0)
    off.set_feedforward(accel=(0.0, 0.0, 0.5))
    f_off = off.step(x)[1]
    # level, no rates: the collective thrust is m (g + w3) + k_t z' (Eq. 5's drag, which the
    # linearization cancels), w3 the altitude loop's command; kd = 2 w_pos + w_int
    from rotorloss.outer_design import NominalDesign
    n = NominalDesign()
    kd = 2 * n.w_pos + n.w_int
    assert f_on.sum() == pytest.approx(v.m * (v.g + 0.5) + v.kt * 0.8, rel=1e-12)
    assert f_off.sum() == pytest.approx(v.m * (v.g + 0.5 - kd * 0.8) + v.kt * 0.8, rel=1e-12)
    # 0.5 m above a set point climbing at 3 m/s, at 3 m/s: the speed command
    # pv e + v_ff = 3 - 0.5 pv is upwards, so the climb limit (3 m/s) applies, not
    # the descent limit (1 m/s) that the sign of e alone would pick
    kp = n.w_pos ** 2 + 2 * n.w_pos * n.w_int
    x[8], x[11] = 2.5, 3.0
    up = OnboardController(design, position=(0.0, 0.0, 2.0), yaw=0.0)
    up.set_feedforward(vel=(0.0, 0.0, 3.0))
    w3 = kd * (kp / kd * -0.5 + 3.0 - 3.0)
    assert up.step(x)[1].sum() == pytest.approx(v.m * (v.g + w3) + v.kt * 3.0, rel=1e-12)


@pytest.mark.parametrize("weight_trim", [True, False])
@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_the_fault_tolerant_loops_start_from_rest(design, rotor, weight_trim):
    """rl_report_failure does not clear Ks's and W1's states (rotorloss.c:
    the fault-tolerant step alone writes them, entered once from the zeroed
    controller): after a second of healthy flight on varied measurements
    they, and the horizontal integrators, are at rest at the hand-over, and
    the first fault-tolerant sample moves them.  Without the weight's trim
    the altitude integrator is at rest too."""
    if not weight_trim:
        design = build_design(outer=replace(OuterLoopDesign(), weight_trim=False))
    ctl = OnboardController(design, position=(0.0, 0.0, 2.0))
    rng = np.random.default_rng(rotor)
    for _ in range(1000):
        meas = np.concatenate([rng.normal(0.0, 0.05, 6), rng.normal(0.0, 0.2, 3) + (0, 0, 2.0),
                               rng.normal(0.0, 0.2, 3)])
        code, _ = ctl.step(meas)
        assert code == 0
    assert ctl.report_failure(rotor) == 0
    live = ("ks_x", "w1_x", "xw2")
    for name in live:
        assert not np.any(np.array(getattr(ctl.state, name))), name
    # the horizontal integrators at rest; the altitude's holds at most the
    # weight's trim, which only lowers the lift (tests/test_weight_trim.py)
    assert ctl.state.oi[0] == 0.0 and ctl.state.oi[1] == 0.0 and ctl.state.oi[2] <= 0.0
    if not weight_trim:
        assert ctl.state.oi[2] == 0.0
    code, _ = ctl.step(np.concatenate([np.full(6, 0.05), (0.3, -0.2, 1.8), (0.1, 0.1, -0.1)]))
    assert code == 1
    assert np.any(np.array(ctl.state.ks_x)) and np.any(np.array(ctl.state.w1_x))
