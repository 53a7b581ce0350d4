"""The propellers' gyroscopic moment at the spinning hover (docs/robustness.md,
"The net gyroscopic coupling"): inner_design.propeller_gyroscopic_terms against a
finite-difference Jacobian of the verification plant, which has Eq. 5 (the
control model does not)."""
import control
import numpy as np
import pytest

from rotorloss.design import scheduled_vehicle
from rotorloss.failure_case import FailureCase, plant
from rotorloss.inner_design import design_parked_rotor_loop, propeller_gyroscopic_terms
from rotorloss.loopshaping import _loop
from rotorloss.outer_design import OuterLoopDesign
from rotorloss.vehicle import Vehicle


def hover(vehicle, rotor):
    """The spinning hover written out: failed and partner rotor at 0 N, the pair
    at m g / 2 each, r = +m g d / k_r for rotors 2, 4 and - for 1, 3 (README)."""
    f = np.full(4, vehicle.m * vehicle.g / 2)
    f[rotor - 1] = 0.0
    f[(rotor + 1) % 4] = 0.0
    x = np.zeros(12)
    x[5] = (1 if rotor in (2, 4) else -1) * vehicle.m * vehicle.g * vehicle.d / vehicle.kr
    x[8] = 2.0
    return x, f


def rate_jacobian(vehicle, rotor, h=1e-6):
    """d(p', q') / d(p, q) of the verification plant at the hover (central differences)."""
    x, f = hover(vehicle, rotor)
    J = np.zeros((2, 2))
    for k in (0, 1):
        e = np.zeros(12)
        e[3 + k] = h
        J[:, k] = (np.asarray(plant(x + e, f, vehicle)).ravel()[3:5]
                   - np.asarray(plant(x - e, f, vehicle)).ravel()[3:5]) / (2 * h)
    return J


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_gyroscopic_terms_are_the_plants(rotor):
    v = Vehicle.paper()
    without = Vehicle.paper(IR=1e-12)      # the same plant without the blades' momentum
    expected = rate_jacobian(v, rotor) - rate_jacobian(without, rotor)
    dA = propeller_gyroscopic_terms(FailureCase(rotor, v))
    assert np.allclose(dA[2:4, 2:4], expected, rtol=1e-6, atol=1e-9)
    # nothing else changes: the moment acts on p' and q' only, through p and q
    mask = np.ones((5, 5), bool)
    mask[2, 3] = mask[3, 2] = False
    assert not dA[mask].any()


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_gyroscopic_terms_oppose_the_body_coupling(rotor):
    """The working pair turns against the body's spin: its momentum takes away
    I_R 2 sqrt(m g / 2 b) / ((I_zz - I_xx) |r_bar|) = 75 % of the coupling (paper vehicle)."""
    v = Vehicle.paper()
    case = FailureCase(rotor, v)
    A, _B, _C = case.linearization()
    dA = propeller_gyroscopic_terms(case)
    share = v.IR * 2 * np.sqrt(v.m * v.g / (2 * v.b)) / ((v.Izz - v.Ixx) * v.m * v.g * v.d / v.kr)
    assert share == pytest.approx(0.7509, abs=1e-3)
    for i, k in ((2, 3), (3, 2)):
        assert np.sign(dA[i, k]) == -np.sign(A[i, k])
        assert abs(dA[i, k]) == pytest.approx(share * abs(A[i, k]), rel=1e-9)


def test_gyroscopic_design_option_is_off_by_default():
    case = FailureCase(2)
    plain = design_parked_rotor_loop(case)
    with_gyro = design_parked_rotor_loop(case, gyroscopic=True)
    assert np.allclose(plain.G.A, case.linearization()[0])
    assert np.allclose(with_gyro.G.A, case.linearization()[0] + propeller_gyroscopic_terms(case))
    assert with_gyro.report()["closed_loop_stable"]


@pytest.mark.parametrize("scale", [1.3, 2.0, 0.0])
def test_gyro_scale_scales_the_blades_term_alone(scale):
    """gyro_scale multiplies the propellers' entries of A_r and nothing else:
    the design's A_r is the model's plus scale times the blades' term (the
    term itself is checked against the plant's Jacobian above), and its
    q' row's p entry is the body's (I_zz - I_xx) r_bar / I_xx less scale
    times the blades' I_R 2 sqrt(m g / (2 b)) / I_xx, computed here from the
    vehicle's parameters (past scale = body / blades, 1.33 on the paper's
    vehicle, the designed coupling reverses)."""
    case = FailureCase(1)
    v = case.vehicle
    d = design_parked_rotor_loop(case, gyroscopic=True, gyro_scale=scale)
    A0 = case.linearization()[0]
    assert np.allclose(d.G.A, A0 + scale * propeller_gyroscopic_terms(case), rtol=0, atol=1e-15)
    blades = v.IR * 2.0 * np.sqrt(v.m * v.g / (2.0 * v.b)) / v.Ixx
    body = (v.Izz - v.Ixx) * abs(case.r_bar) / v.Ixx
    assert d.G.A[3, 2] == pytest.approx(A0[3, 2] * (1.0 - scale * blades / body), rel=1e-12)
    assert abs(A0[3, 2]) == pytest.approx(body, rel=1e-12)
    assert d.report()["closed_loop_stable"]


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_gyro_scale_refuses_what_is_not_a_scale(bad):
    with pytest.raises(ValueError, match="gyro_scale"):
        design_parked_rotor_loop(FailureCase(1), gyroscopic=True, gyro_scale=bad)


@pytest.mark.parametrize("bad, match", [
    ((1.3, 1.3), "one per scheduled design"),
    ((1.5, 1.3, 1.3, 1.3, 1.3, float("nan")), "finite"),
    (-0.5, "finite"),
    ((1.5, 1.3, 1.3, 1.3, 1.3, True), "finite"),
    ("1.3", "finite"),
])
def test_a_bad_per_design_gyro_scale_is_refused(bad, match):
    """OuterLoopDesign.gyro_scale: one number, or one per scheduled design;
    build_design refuses anything else before designing."""
    from rotorloss.design import build_design
    with pytest.raises(ValueError, match=match):
        build_design(outer=OuterLoopDesign(gyro_scale=bad))


# -- the horizontal integrators' zone (OuterLoopDesign.int_zone_xy) --------------

from rotorloss.controller import OnboardController  # noqa: E402
from rotorloss.design import build_design  # noqa: E402


def commanded_ax(zone, error, outer_updates):
    """x acceleration the outer loop commands after ``outer_updates`` outer
    periods at rest with a constant x position error (gains kd = pv = ki = 1,
    so a = e + int(e)), read back through Eqs. 28d, 29b at psi = 0."""
    case = FailureCase(2)
    design = build_design(case.vehicle)
    D = design.struct
    D.kd_xy, D.pv_xy, D.ki_xy, D.kd_z, D.pv_z, D.ki_z = 1.0, 1.0, 1.0, 1.0, 1.0, 0.0
    D.v_max_xy = D.v_max_z = 0.0
    D.tilt_ref_max, D.spin_band, D.spin_slew = 1.0, 0.9, 0.0
    D.int_zone_xy = zone
    D.ref_washout = 0.0     # the set points as commanded (tests/test_washout.py washes them)
    x = np.zeros(12)
    x[5], x[6:9] = case.r_bar, (0.0, 0.0, 2.0)
    ctl = OnboardController(design, position=x[6:9], yaw=0.0)
    ctl.set_target(x[6:9] + np.array([error, 0.0, 0.0]))
    ctl.report_failure(case.rotor)
    for _ in range(outer_updates * D.outer_every):
        code, _f = ctl.step(x)
        assert code == 1
    phi_d, theta_d, _r = ctl.references
    return theta_d * case.vehicle.g, D.Ts * D.outer_every     # u~3 = g (no altitude error)


@pytest.mark.parametrize("zone", [0.0, 2.0])
def test_integrators_run_inside_the_zone(zone):
    e, k = 0.5, 5
    ax, h = commanded_ax(zone, e, k)
    # a = e + ki h e (k - 1): the references of update k use the first k - 1 integrations
    assert ax == pytest.approx(e + h * e * (k - 1), rel=1e-9)


def test_integrators_stop_outside_the_zone():
    e = 0.9     # beyond a 0.5 m zone, and a = e stays inside the tilt bound
    ax, _h = commanded_ax(0.5, e, 5)
    assert ax == pytest.approx(e, rel=1e-9)
    ax_everywhere, h = commanded_ax(0.0, e, 5)
    assert ax_everywhere == pytest.approx(e + 4 * h * e, rel=1e-9)


def test_zone_defaults():
    assert OuterLoopDesign().gains()["int_zone_xy"] == 1.0
    assert OuterLoopDesign.fixed().gains()["int_zone_xy"] == 2.0
    assert OuterLoopDesign.legacy().gains()["int_zone_xy"] == 0.0


def _stable_with(design, case, blades):
    """Is ``design``'s K, in positive feedback, stable on ``case``'s A_r plus
    ``blades`` times the propellers' term (the state-feedback loop of report())?"""
    A, B, _C = case.linearization()
    G = control.ss(A + blades * propeller_gyroscopic_terms(case), B @ design.S, np.eye(5), np.zeros((5, 2)))
    return bool(np.max(np.linalg.eigvals(np.asarray(_loop(G, design.K, +1).A)).real) < 0)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_weak_coupling_designs_hold_every_linear_hover_of_the_grid(rotor):
    """docs/robustness.md, "Designing for a weaker coupling": each scheduled
    design, with the blades' moment at its default scale (1.5 times the
    model's for the lightest, 1.3 for the others),
    stabilizes the linearized hover of every spin ratio 0.55-1.75 with every
    blades' term 0-2.25 times the model's (reversed net couplings included;
    tolerance20's largest is 1.84: I_R x 1.2, I_xx x 0.8, m / b x 1.5), and
    the designs at 0.85-1.3 up to 3.5 times (the ones at 1.45 and 1.6, for
    the heavy side, lose light hovers from 3.25 and 2.5 times: measured);
    the same designs with the blades' term at the model's (1.0) do not (an
    interval of unstable couplings at every light hover)."""
    v = Vehicle.paper()
    o = OuterLoopDesign()
    plants = [FailureCase(rotor, scheduled_vehicle(v, rho)) for rho in (0.55, 0.75, 1.0, 1.3, 1.75)]
    unstable_before = 0
    for rho_d, scale in zip(o.schedule, o.gyro_scales()):
        blades = np.arange(0.0, (3.5 if rho_d <= 1.3 else 2.25) + 0.01, 0.25)
        case_d = FailureCase(rotor, scheduled_vehicle(v, rho_d))
        d = design_parked_rotor_loop(case_d, gyroscopic=True, gyro_scale=scale)
        before = design_parked_rotor_loop(case_d, gyroscopic=True)
        for case in plants:
            assert all(_stable_with(d, case, k) for k in blades), (rho_d, case.r_bar)
            unstable_before += sum(not _stable_with(before, case, k) for k in blades)
    assert unstable_before > 0


# -- the heavy side (OuterLoopDesign.trim_rise, w_z, the schedule's top, spin_hold) --------

def _heavy_outer(rho, **changes):
    """The outer flight from Table 3 (ideal world) of a true vehicle 10 % heavier
    whose k_r makes it hover at rho times the model's spin; status, error."""
    import dataclasses
    from rotorloss import scenarios as sc
    case = FailureCase(1)
    true = Vehicle.paper(m=0.55, kr=0.0066 / rho, name="true")
    sim = sc.outer_simulator(case, true_vehicle=true,
                             outer_design=dataclasses.replace(OuterLoopDesign(), **changes))
    r, _ = sc.run_outer(case, sim=sim, log=False)
    return r.status, r.summary["max_error_last"]


@pytest.mark.parametrize("rho, change", [
    (1.6, {"trim_rise": False}),
    (1.6, {"w_z": 1.0}),
    (1.65, {"schedule": (0.85, 1.0, 1.15, 1.3), "gyro_scale": (1.5, 1.3, 1.3, 1.3),
            "schedule_bounds": (0.88, 1.075, 1.225)}),
    (1.65, {"schedule": (0.85, 1.0, 1.15, 1.3, 1.45), "gyro_scale": (1.5, 1.3, 1.3, 1.3, 1.3),
            "schedule_bounds": (0.88, 1.075, 1.225, 1.375)}),
    (1.7, {"spin_hold": True}),
])
def test_a_heavy_vehicle_is_caught_only_with_each_part(rho, change):
    """docs/robustness.md, "The heavy side" (rotor 1, ideal world): the
    defaults bring a vehicle that hovers at rho = 1.6-1.7 times the model's
    spin from Table 3 to within 0.1 m over the last 10 s (measured 0.003 m at
    1.6, 0.016 m at 1.7); without the trim's rise (trim_rise off), or with
    the 1 rad/s altitude loop, it crashes; at 1.65 it ends 38.8 m off
    without the designs at 1.45 and 1.6 and 0.32 m off without the one at
    1.6 (measured); with the spin hold of 3258cb6 on it crashes at 1.7
    (measured).  (The rise's condition itself, integrand rather than
    position, is told apart by bench/mutants/heavy_side.txt: with the old
    one the flight crashes at 1.6.)"""
    status, err = _heavy_outer(rho)
    assert status == "ok" and err < 0.1, (status, err)
    status, err = _heavy_outer(rho, **change)
    assert not (status == "ok" and err < 0.1), (status, err)
