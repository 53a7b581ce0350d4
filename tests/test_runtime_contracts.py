"""Small promises of the runtime's Python face that no flight would notice.

Each expected value comes from the documented contract (a docstring, a C
rule, an inverse), not from the code under test: the controller's default
hold point, the attitude reference of the inner scenario, the struct
(de)serialization round trip, the export capacities (C has no zero-length
arrays) and the "0: no motor model" convention of the design.
"""
import math

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.controller import OnboardController
from rotorloss.cstruct import LayoutError, from_dict, to_dict
from rotorloss.design import build_design


@pytest.fixture(scope="module")
def design():
    return build_design()


def test_controller_holds_the_origin_by_default(design):
    """``OnboardController(design)``: the healthy hold point (0, 0, 0) m, yaw 0
    (the same state as passing them explicitly)."""
    a = OnboardController(design)
    b = OnboardController(design, position=(0.0, 0.0, 0.0), yaw=0.0)
    assert list(a.state.hold) == [0.0, 0.0, 0.0] and a.state.yaw_hold == 0.0
    assert bytes(a.state) == bytes(b.state)


def test_attitude_reference_is_what_the_fault_tolerant_loop_tracks(design):
    """rl_set_attitude_reference takes (phi_d, theta_d, r_d): three numbers,
    used as they are in the inner-loop-only flight."""
    case = FailureCase(2)
    ref = (0.01, -0.02, case.r_bar + 0.1)
    ctl = OnboardController(design, position=(0, 0, 2))
    assert ctl.set_attitude_reference(ref) == 0
    ctl.report_failure(2)
    x = np.zeros(12)
    x[5], x[8] = case.r_bar, 2.0
    code, _ = ctl.step(x)
    assert code == 1
    np.testing.assert_array_equal(ctl.references, ref)
    with pytest.raises(ValueError, match="expected 3 numbers"):
        ctl.set_attitude_reference((0.0, 0.0, 0.0, 0.0))


def test_struct_round_trip_is_exact(design):
    """from_dict is the inverse of to_dict: the whole design image (nested
    structs, arrays of structs, full arrays) comes back byte for byte."""
    D = design.struct
    again = from_dict(type(D), to_dict(D))
    assert bytes(again) == bytes(D)
    # a partial array fills its head; one value too many is refused
    data = to_dict(D)
    data["params"] = data["params"][:3]
    head = from_dict(type(D), data)
    assert list(head.params[:3]) == list(D.params[:3]) and list(head.params[3:]) == [0.0] * (len(D.params) - 3)
    data["params"] = [1.0] * (len(D.params) + 1)
    with pytest.raises(LayoutError, match="values for"):
        from_dict(type(D), data)


@pytest.mark.parametrize("inner", ["parked", "full"])
def test_capacities_hold_the_design_and_are_never_zero(inner):
    """The tight bundle capacities: at least each block's order, and at least 1
    (a C array cannot have zero length, C99 6.7.5.2)."""
    d = build_design(inner=inner)
    caps = d.capacities
    ins = d.struct.inner
    for key, attr in (("RL_NK_MAX", "nks"), ("RL_NW1_MAX", "nw1"), ("RL_NW2_MAX", "nw2")):
        need = max(getattr(i, attr) for i in ins)
        assert caps[key] == max(1, need), (key, caps[key], need)
    if inner == "parked":
        assert max(i.nw2 for i in ins) == 0 and caps["RL_NW2_MAX"] == 1   # static W2: no states


def test_motor_model_lag_and_none(design):
    """motor_lag = 1 - exp(-Ts / tau) per sample; tau_motor_model = 0 means no lag model (1)."""
    Ts = 1.0 / design.rate_hz
    assert design.struct.motor_lag == pytest.approx(1.0 - math.exp(-Ts / 0.015), rel=1e-15)
    assert build_design(tau_motor_model=0.0).struct.motor_lag == 1.0


def test_detector_thrust_model_is_eulers_equation(rng):
    """The detector predicts (p', q') from the design's l/I_xx, k_r/I_xx and
    (I_zz - I_xx)/I_xx: the same as the Newton-Euler model (tests/newton_euler.py)
    with the propellers' inertia left out, at random rates and thrusts."""
    import newton_euler as ne
    from rotorloss.vehicle import Vehicle
    v = Vehicle.paper(Izz=1.7e-2, Ixx=1.1e-2, kr=3e-3)      # I_zz - I_xx and k_r well above zero
    D = build_design(v).struct
    q = dict(zip(ne.PARAM_ORDER, v.params), IR=0.0)
    for _ in range(20):
        x = np.zeros(12)
        x[3:6] = rng.uniform(-3.0, 3.0, 3)
        f = rng.uniform(0.0, 3.0, 4)
        p0, q0, r0 = x[3:6]
        pp = D.l_over_Ixx * (f[3] - f[1]) - D.kr_over_Ixx * p0 - D.gyro_coupling * q0 * r0
        pq = D.l_over_Ixx * (f[2] - f[0]) - D.kr_over_Ixx * q0 + D.gyro_coupling * p0 * r0
        np.testing.assert_allclose([pp, pq], ne.xdot_reference(x, f, q)[3:5], rtol=1e-12, atol=1e-12)


def test_speed_limited_loops_integrate_the_equivalent_position_error(design):
    """Beyond its speed limit an axis integrates (v_ref - v) / pv, the position
    error the speed error corresponds to: ipv is the inverse of pv for every loop."""
    D = design.struct
    for k in ("pos", "alt", "xy", "z"):
        pv, ipv = getattr(D, f"pv_{k}"), getattr(D, f"ipv_{k}")
        assert pv > 0 and ipv == pytest.approx(1.0 / pv, rel=1e-15), k


@pytest.mark.parametrize("rate_hz,every", [(1000.0, 10), (500.0, 5), (2000.0, 20)])
def test_outer_loop_runs_at_its_period(rate_hz, every):
    """OuterLoopDesign.period = 0.01 s (100 Hz): every 10th sample at 1 kHz."""
    assert build_design(rate_hz=rate_hz).struct.outer_every == every


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_robust_law_is_u_eq_plus_alpha_plus_beta_v(rotor, rng):
    """Eq. 21 as documented: u = u_eq + alpha(x_hat) + beta(x_hat) v, with
    u_eq = (m g, 0, k_r r_bar) (README, "The generated laws' C API")."""
    case = FailureCase(rotor)
    veh = case.vehicle
    u_eq = np.array([veh.m * veh.g, 0.0, veh.kr * case.r_bar])
    np.testing.assert_allclose(case.robust_linearizing_law(np.zeros(5), np.zeros(3)), u_eq, rtol=1e-12)
    for _ in range(5):
        xh = rng.uniform(-0.4, 0.4, 5)
        v = rng.uniform(-1.0, 1.0, 3)
        u = case.robust_linearizing_law(xh, v)
        np.testing.assert_allclose(u, u_eq + case.alpha(xh) + case.beta(xh) @ v, rtol=1e-12, atol=1e-12)


def test_robust_law_refuses_either_tilt_near_the_singularity():
    """|phi| or |theta| beyond TILT_MAX_LAW is refused; a large body rate is not a tilt."""
    from rotorloss.failure_case import TILT_MAX_LAW
    case = FailureCase(2)
    big = TILT_MAX_LAW * 1.01
    for xh in ([big, 0, 0, 0, 0], [0, big, 0, 0, 0], [0, -big, 0, 0, 0]):
        with pytest.raises(ValueError, match="singularity"):
            case.robust_linearizing_law(xh, [0, 0, 0])
    assert np.all(np.isfinite(case.robust_linearizing_law([0, 0, 3 * big, 3 * big, 0], [0, 0, 0])))


def test_plant_defaults_to_the_paper_vehicle(rng):
    """rotorloss.failure_case.plant(x, f): the verification model of Vehicle.paper()
    unless told otherwise, equal to the Newton-Euler model (tests/newton_euler.py)."""
    import newton_euler as ne
    from rotorloss.failure_case import plant
    from rotorloss.vehicle import Vehicle
    heavy = Vehicle.paper(m=0.7)
    for _ in range(5):
        x = rng.uniform(-0.5, 0.5, 12)
        f = rng.uniform(0.5, 3.0, 4)
        np.testing.assert_allclose(plant(x, f), ne.xdot_reference(x, f), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(plant(x, f, heavy),
                                   ne.xdot_reference(x, f, dict(zip(ne.PARAM_ORDER, heavy.params))),
                                   rtol=1e-12, atol=1e-12)


def test_detector_prediction_in_the_controller_is_eulers_equation():
    """One healthy step after another: the change of (p, q) the onboard detector
    predicts for the sample that ended is Ts times the Newton-Euler (p', q') at the
    previous rates, the current r and the controller's thrust model (I_R left out),
    far from the origin so that no state but the rates can stand in."""
    import newton_euler as ne
    from rotorloss.vehicle import Vehicle
    v = Vehicle.paper(Izz=1.7e-2, Ixx=1.1e-2, kr=3e-3)
    design = build_design(v)
    ctl = OnboardController(design, position=(5.0, -3.0, 2.0), yaw=0.2)
    m1 = np.array([0.02, -0.01, 0.2, 0.3, -0.2, 1.1, 5.0, -3.0, 2.0, 0.1, 0.2, -0.1])
    m2 = m1.copy()
    m2[3:6] = (0.31, -0.19, 1.5)
    assert ctl.step(m1)[0] == 0
    f_model = np.array(ctl.state.f_est[:])
    assert ctl.step(m2)[0] == 0
    slot = (ctl.state.det_head - 1) % design.struct.det_window
    pred = np.array(ctl.state.det_pred[2 * slot:2 * slot + 2])
    x = np.zeros(12)
    x[3:6] = (m1[3], m1[4], m2[5])
    q = dict(zip(ne.PARAM_ORDER, v.params), IR=0.0)
    np.testing.assert_allclose(pred, ne.xdot_reference(x, f_model, q)[3:5] / design.rate_hz,
                               rtol=1e-12, atol=1e-15)


def test_failed_rotor_must_be_an_integer_1_to_4():
    for bad in (True, False, 2.0, "2", 0, 5, None):
        with pytest.raises(ValueError, match="1, 2, 3 or 4"):
            FailureCase(bad)
    assert FailureCase(np.int64(3)).rotor == 3


def test_inner_state_space_is_named_as_documented():
    """(A_r, B_r, C_r) of Eq. 26 with inputs v1..v3 (the virtual inputs of the log),
    states (phi, theta, p, q, r - r_bar), outputs (phi, theta, r - r_bar), no feedthrough."""
    G = FailureCase(2).state_space()
    assert list(G.input_labels) == ["v1", "v2", "v3"]
    assert list(G.state_labels) == ["phi", "theta", "p", "q", "r - r_bar"]
    assert list(G.output_labels) == ["phi", "theta", "r - r_bar"]
    np.testing.assert_array_equal(np.asarray(G.D), np.zeros((3, 3)))
