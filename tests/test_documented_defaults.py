"""The controller's defaults are the ones the documents state (a documented default is a promise).

Sources, by number: docs/robustness.md ("what changed and why": the current
outer loop, healthy law and their "before" designs), docs/fault_detection.md
(the detector's method and thresholds).  A default moved in the code, or in
the documents alone, fails here; the claims the values serve (poles, flights)
are tested elsewhere.
"""
import pytest

from rotorloss.outer_design import DetectorDesign, NominalDesign, OuterLoopDesign


def test_outer_loop_defaults():
    """robustness.md: horizontal bandwidth 0.2 rad/s, tilt 0.15 rad, vertical speed
    limit 1 m/s, the spin trim outside the +-40 % band (+-0.8 g), the spin set
    point slewing at 0.5 rad/s^2 (no hold), the trim rising through the band's
    top while its integrand asks for lift (below the target or sinking too
    fast), the altitude loop at 1.3 rad/s; the inner loop scheduled at rho =
    0.85, 1, 1.15, 1.3, 1.45, 1.6, moving between neighbours at the midpoints
    but the lightest below 0.88, with 0.02 of hysteresis and the propellers' gyroscopic moment at 1.5
    times the model's in the lightest design and 1.3 in the others (designing for a weaker coupling), the
    descent far above the target at up to sqrt(2 * 0.3 m/s^2 * e), torque
    priority off, the tilt set points washed out in the spinning frame at
    0.1 rad/s; outer_loop.md: the outer loop at 100 Hz."""
    o = OuterLoopDesign()
    assert (o.w_xy, o.tilt_ref_max, o.v_max_z) == (0.2, 0.15, 1.0)
    assert (o.spin_band, o.trim_band, o.spin_slew) == (0.4, 0.8, 0.5)
    assert (o.schedule, o.schedule_hysteresis, o.gyroscopic) == ((0.85, 1.0, 1.15, 1.3, 1.45, 1.6), 0.02, True)
    assert o.gyro_scale == (1.5, 1.3, 1.3, 1.3, 1.3, 1.3)
    assert o.schedule_bounds == (0.88, 1.075, 1.225, 1.375, 1.525)
    assert o.ref_washout == 0.1
    assert (o.w_z, o.spin_hold, o.trim_rise) == (1.3, False, True)
    assert (o.descent_accel, o.torque_priority) == (0.3, False)
    assert o.period == 0.01


def test_thrust_ceiling_defaults():
    """robustness.md ("A thrust ceiling learned in flight"): on, judged once per
    0.1 s window when the pair's model sits above 0.75 f_max, steady within
    0.1 N, and the vertical speed falls 0.5 N of total thrust short; never
    below 0.7 f_max; creeping back up at 0.1 N/s; the healthy weight
    low-passed over 0.25 s and trusted after 0.5 s of healthy flight.  Off in
    the designs before it."""
    o = OuterLoopDesign()
    assert o.thrust_ceiling is True
    assert (o.ceiling_window, o.ceiling_check, o.ceiling_shortfall, o.ceiling_steady) == (0.1, 0.75, 0.5, 0.1)
    assert (o.ceiling_floor, o.ceiling_leak, o.weight_time) == (0.7, 0.1, 0.25)
    assert o.ceiling(5.0, 1000.0, 10)["ceil_w_samples"] == 500
    assert not OuterLoopDesign.fixed().thrust_ceiling and not OuterLoopDesign.legacy().thrust_ceiling


def test_weight_trim_defaults():
    """robustness.md ("The weight's trim"): on, on the ceiling's weight; off
    in the designs before it."""
    o = OuterLoopDesign()
    assert o.weight_trim is True and o.ceiling(5.0, 1000.0, 10)["weight_trim"] == 1
    assert not OuterLoopDesign.fixed().weight_trim and not OuterLoopDesign.legacy().weight_trim


def test_outer_loop_before_the_scheduling():
    """robustness.md: one fixed design without the gyroscopic moment, the 1 m/s
    descent throughout, the +-30 % spin band, the 0.25 rad/s horizontal loop,
    the 1 rad/s altitude loop braking the spin without a hold and the trim
    stopping at the band's top within +-0.6 g; the rest as the defaults."""
    o, d = OuterLoopDesign.fixed(), OuterLoopDesign()
    assert (o.schedule, o.gyroscopic, o.descent_accel, o.spin_band, o.w_xy) == ((1.0,), False, 0.0, 0.3, 0.25)
    assert (o.tilt_ref_max, o.trim_band, o.int_zone_xy) == (d.tilt_ref_max, 0.6, 2.0)
    assert (o.w_z, o.spin_hold, o.trim_rise, o.gyro_scale) == (1.0, False, False, 1.0)


def test_outer_loop_before_the_campaigns():
    """robustness.md: 0.4 rad/s and 0.25 rad, no vertical speed limit, the
    integral inside the spin band (no trim outside it), the spin set point
    stepping at the hand-over."""
    o = OuterLoopDesign.legacy()
    assert (o.w_xy, o.tilt_ref_max, o.v_max_z, o.trim_band, o.spin_slew) == (0.4, 0.25, 0.0, 0.0, 0.0)
    assert (o.w_z, o.spin_band, o.period) == (1.0, 0.3, 0.01)
    assert (o.spin_hold, o.trim_rise, o.gyro_scale) == (False, False, 1.0)


def test_healthy_law_defaults():
    """robustness.md: the healthy law at 15 rad/s; the boost (kp = 30^2, damping
    ratio 2.5: kd = 150 /s) engages once an Euler rate above 0.35 rad/s moves
    its angle away from the set point; the priority mixer; position loops PID
    with 0.3 rad/s integral action; outer_loop.md: yaw 2 rad/s, position 1 rad/s."""
    n = NominalDesign()
    assert (n.w_att, n.w_att_boost, n.boost_damping, n.boost_rate, n.w_int) == (15.0, 30.0, 2.5, 0.35, 0.3)
    assert (n.boost_departing, n.mixer) == (True, "priority")
    assert (n.w_yaw, n.w_pos) == (2.0, 1.0)
    g = n.gains()
    assert (g["kp_att_boost"], g["kd_att_boost"]) == (900.0, 150.0)
    assert (g["att_boost_departing"], g["mixer_priority"]) == (1, 1)


def test_healthy_law_before_the_campaigns():
    """robustness.md: 30 rad/s attitude, PD position loops, no stiffening, each
    rotor clipped on its own."""
    n = NominalDesign.legacy()
    assert (n.w_att, n.w_int, n.boost_rate, n.mixer) == (30.0, 0.0, 0.0, "clip")
    assert n.gains()["mixer_priority"] == 0


def test_healthy_law_of_the_fixed_controller():
    """robustness.md: the fixed controller keeps the boost of its day, critically
    damped at 30 rad/s on any body rate above 1 rad/s, and the clipping mixer."""
    n = NominalDesign.fixed()
    assert (n.w_att_boost, n.boost_damping, n.boost_rate, n.boost_departing, n.mixer) == \
        (30.0, 1.0, 1.0, False, "clip")
    g = n.gains()
    assert (g["kp_att_boost"], g["kd_att_boost"], g["att_boost_departing"], g["mixer_priority"]) == \
        (900.0, 60.0, 0, 0)


def test_boost_gains_follow_their_frequency_and_damping():
    """The boost's gains place its poles where s^2 + 2 zeta w s + w^2 does."""
    for n in (NominalDesign(), NominalDesign(w_att_boost=41.0), NominalDesign(boost_damping=1.0),
              NominalDesign(w_att_boost=20.0, boost_damping=3.0)):
        g = n.gains()
        w, z = n.w_att_boost, n.boost_damping
        assert g["kp_att_boost"] == pytest.approx(w * w, rel=1e-15)
        assert g["kd_att_boost"] == pytest.approx(2 * z * w, rel=1e-15)
        assert g["att_boost_rate"] == n.boost_rate


@pytest.mark.parametrize("kw", [{"mixer": "px4"}, {"mixer": None}, {"boost_damping": 0.0},
                                {"boost_damping": float("nan")}, {"boost_damping": True},
                                {"boost_damping": "2"}, {"boost_damping": -1.0}])
def test_bad_healthy_law_options_are_refused(kw):
    with pytest.raises(ValueError, match="NominalDesign"):
        NominalDesign(**kw).gains()


def test_detector_defaults():
    """fault_detection.md: N = 10 samples, 2 consecutive samples, score >= 0.4,
    margin 0.6 |predicted change| + 0.05 rad/s, rotors with a mean modelled
    thrust of at least 0.3 N."""
    d = DetectorDesign()
    assert (d.enable, d.window, d.persist, d.ratio) == (True, 10, 2, 0.4)
    assert (d.model_error, d.noise, d.min_thrust) == (0.6, 0.05, 0.3)
    f = d.fields()
    assert (f["det_window"], f["det_persist"], f["det_ratio"], f["det_model_error"], f["det_noise"],
            f["det_min_thrust"], f["det_enable"]) == (10, 2, 0.4, 0.6, 0.05, 0.3, 1)


@pytest.mark.parametrize("rate_hz, steps", [(1000.0, 1), (2000.0, 1), (600.0, 2), (999.9, 2), (250.0, 4),
                                            (100.0, 10), (1.0, 1000)])
def test_default_rk4_step_is_the_period_in_the_fewest_steps_of_at_most_1_ms(rate_hz, steps):
    """docs/world.md: the controller period cut into the fewest whole steps of
    at most 1 ms (1 ms at 1 kHz, 0.5 ms at 2 kHz, 0.833 ms at 600 Hz); the
    simulator and the CLI take it when no step is given."""
    from rotorloss.defaults import default_step
    from rotorloss.failure_case import FailureCase
    from rotorloss.limits import flight_budget
    from rotorloss.simulator import Simulator
    dt = default_step(rate_hz)
    assert dt == pytest.approx(1.0 / rate_hz / steps, rel=1e-12)
    assert flight_budget(1000.0 / rate_hz, rate_hz, dt).steps_per_sample == steps   # 1000 periods
    if rate_hz == 1000.0:
        sim = Simulator(FailureCase(2))
        assert (sim.dt, sim.steps_per_sample) == (1e-3, 1)
