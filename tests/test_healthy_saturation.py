"""The healthy law before a hand-over: its saturation by priority and its boost
(csrc/rotorloss.c: mix_priority, healthy_step; docs/robustness.md, "The healthy
law before the hand-over").

Expected values are invariants of the rules, never the code's own output: the
raw command is the same law with bounds too wide to clip (a design whose
f_min, f_max are +-1e12 N), and the priority command must keep its collective
and tilt patterns, scale only its yaw pattern, and stay within the bounds.
The closed-loop checks are measured facts of the ideal world.
"""
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.outer_design import DetectorDesign, NominalDesign

SIGN = np.array([1.0, -1.0, 1.0, -1.0])   # the yaw pattern f1 - f2 + f3 - f4
RAW_BOUND = 1e12   # N: the raw law's bounds (at 0.8 rad and 4 rad/s it asks for about 1e3 N)


@lru_cache(maxsize=None)
def designs():
    """(priority, raw): the default healthy law, and the clipping one with bounds that never clip."""
    prio = build_design(nominal=NominalDesign(), detector=DetectorDesign(enable=False))
    raw = build_design(nominal=NominalDesign(mixer="clip"), detector=DetectorDesign(enable=False))
    raw.struct.f_min, raw.struct.f_max = -RAW_BOUND, RAW_BOUND
    return prio, raw


def command(design, meas):
    ctl = OnboardController(design, position=(0.0, 0.0, 2.0))
    code, f = ctl.step(meas)
    assert code == 0
    assert np.abs(f).max() < 1e-3 * RAW_BOUND   # the raw design never clipped
    return f


def patterns(f):
    """collective, the two tilt differences, the yaw share."""
    return f.sum(), f[0] - f[2], f[1] - f[3], 0.25 * (f @ SIGN)


angles = st.floats(-0.8, 0.8)
rates = st.floats(-6.0, 6.0)
offsets = st.floats(-3.0, 3.0)


@settings(max_examples=300, deadline=None)
@given(phi=angles, theta=angles, psi=st.floats(-3.0, 3.0), p=rates, q=rates, r=st.floats(-4.0, 4.0),
       dx=offsets, dy=offsets, dz=offsets, vz=st.floats(-3.0, 3.0))
def test_priority_keeps_collective_and_tilt_and_gives_up_yaw(phi, theta, psi, p, q, r, dx, dy, dz, vz):
    prio, raw_design = designs()
    lo, hi = prio.struct.f_min, prio.struct.f_max
    meas = np.array([phi, theta, psi, p, q, r, dx, dy, 2.0 + dz, 0.0, 0.0, vz])
    raw = command(raw_design, meas)
    out = command(prio, meas)
    tol = 1e-12 * (1.0 + np.abs(raw).max())
    assert np.all(out >= lo) and np.all(out <= hi)
    if np.all((raw >= lo) & (raw <= hi)):
        np.testing.assert_array_equal(out, raw)           # within range: untouched
        return
    c_raw, t1_raw, t2_raw, y_raw = patterns(raw)
    c, t1, t2, y = patterns(out)
    yaw_free = raw - y_raw * SIGN
    if np.all((yaw_free >= lo) & (yaw_free <= hi)):
        # only the yaw share gives way, to the largest part that fits
        assert (c, t1, t2) == pytest.approx((c_raw, t1_raw, t2_raw), abs=4 * tol)
        s = y / y_raw
        assert -1e-12 <= s <= 1.0 + 1e-12
        assert np.min(np.minimum(out - lo, hi - out)) <= 4 * tol   # a rotor at its bound
        return
    # the rest saturates: no yaw, and all four move together (their differences
    # kept) until the lowest reaches f_min, or, with only the top out, the
    # highest f_max as far as the bottom allows; a rotor still out is clipped
    unclipped = (out > lo + 4 * tol) & (out < hi - 4 * tol)
    moved = out - yaw_free
    if unclipped.sum() >= 2:
        assert np.ptp(moved[unclipped]) <= 8 * tol                # one shift for all
    if yaw_free.min() < lo:
        assert out.min() == pytest.approx(lo, abs=4 * tol)
        assert np.all(moved[unclipped] >= 0.0)
        return
    # only the top out: down, but never pushing the lowest below f_min
    assert np.all(moved[unclipped] <= 8 * tol)
    assert np.all(moved[unclipped] >= lo - yaw_free.min() - 8 * tol)
    if yaw_free.max() - yaw_free.min() <= hi - lo:
        assert out.max() == pytest.approx(hi, abs=4 * tol)
        assert (c, t1, t2, y) == pytest.approx((c_raw - 4 * (yaw_free.max() - hi), t1_raw, t2_raw, 0.0),
                                               abs=8 * tol)


def test_a_saturating_command_is_met_by_the_rules():
    """One state that saturates the tilt command (a large roll rate away from level)
    exercises the one-side branch: the test above does not pass vacuously."""
    prio, raw_design = designs()
    meas = np.array([0.05, 0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    yaw_free = raw - patterns(raw)[3] * SIGN
    assert yaw_free.min() < lo and yaw_free.max() < hi   # one side out
    assert patterns(out)[3] == pytest.approx(0.0, abs=1e-12)
    assert patterns(out)[2] == pytest.approx(patterns(raw)[2], rel=1e-12)
    assert out.min() == pytest.approx(lo, abs=1e-12)
    # clipping each rotor on its own would have lost that tilt torque
    clipped = np.clip(raw, lo, hi)
    assert abs(patterns(clipped)[2]) < abs(patterns(raw)[2]) - 0.1


def test_a_command_out_on_both_sides_lifts_the_cut_rotor_to_f_min():
    """A roll rate so large that the tilt command spans more than [f_min, f_max]:
    the rotor asked for less than nothing is lifted to f_min and the others with
    it by as much (the collective gives way upwards), the top one clips."""
    prio, raw_design = designs()
    meas = np.array([0.05, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    yaw_free = raw - patterns(raw)[3] * SIGN
    assert yaw_free.min() < lo and yaw_free.max() - yaw_free.min() > hi - lo
    k_lo, k_hi = int(np.argmin(yaw_free)), int(np.argmax(yaw_free))
    assert out[k_lo] == pytest.approx(lo, abs=1e-12) and out[k_hi] == hi
    rest = [k for k in range(4) if k not in (k_lo, k_hi)]
    np.testing.assert_allclose(out[rest], yaw_free[rest] + (lo - yaw_free[k_lo]), rtol=1e-12)


def test_a_command_out_at_the_top_only_gives_way_downwards():
    """Tilted by 0.7 rad in roll and pitch, sinking at 3 m/s below the hold point:
    the yaw-free command passes f_max on one side only; all four come down
    together until the highest is at f_max (the collective gives way)."""
    prio, raw_design = designs()
    meas = np.array([0.7, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, -3.0])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    yaw_free = raw - patterns(raw)[3] * SIGN
    assert yaw_free.max() > hi and yaw_free.min() > lo and np.ptp(yaw_free) < hi - lo
    np.testing.assert_allclose(out, yaw_free - (yaw_free.max() - hi), rtol=1e-12, atol=1e-12)


def test_a_command_within_range_is_sent_as_it_is_though_its_yaw_free_part_is_not():
    """A fast roll rate with a little pitch rate: the command is within range, its
    yaw share keeping one rotor above f_min; it is sent unchanged (the rule is for
    commands out of range only)."""
    prio, raw_design = designs()
    meas = np.array([0.0, 0.0, 0.0, 4.0, 0.125, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    yaw_free = raw - patterns(raw)[3] * SIGN
    assert np.all((raw >= lo) & (raw <= hi)) and yaw_free.min() < lo
    np.testing.assert_array_equal(out, raw)


def test_a_wide_command_out_at_the_top_comes_down_only_to_f_min():
    """A yaw-free command above f_max on one side, and spanning more than the
    range: all four come down until the lowest is at f_min, not further; the
    rest then clips at f_max."""
    prio, raw_design = designs()
    meas = np.array([0.692, 0.168, 0.0, -5.082, -1.178, -3.35, 0.0, 0.0, -0.032, 0.0, 0.0, -2.593])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    yaw_free = raw - patterns(raw)[3] * SIGN
    assert yaw_free.max() > hi and yaw_free.min() > lo and np.ptp(yaw_free) > hi - lo
    np.testing.assert_allclose(out, np.clip(yaw_free - (yaw_free.min() - lo), lo, hi), rtol=1e-12, atol=1e-12)
    assert out.min() == pytest.approx(lo, abs=1e-12)


def test_a_saturating_yaw_command_is_scaled_to_the_headroom():
    """A yaw error and rate that alone ask for more than the rotors have (the yaw
    branch): the collective stays, two rotors sit at f_min, the yaw share keeps
    its sign and shrinks to what fits."""
    prio, raw_design = designs()
    meas = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    raw, out = command(raw_design, meas), command(prio, meas)
    lo, hi = prio.struct.f_min, prio.struct.f_max
    c_raw, _, _, y_raw = patterns(raw)
    c, t1, t2, y = patterns(out)
    yaw_free = raw - y_raw * SIGN
    assert np.all((yaw_free >= lo) & (yaw_free <= hi)) and not np.all((raw >= lo) & (raw <= hi))
    assert c == pytest.approx(c_raw, rel=1e-12) and (t1, t2) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert 0.0 < y / y_raw < 1.0
    np.testing.assert_allclose(out[[0, 2]] if y < 0 else out[[1, 3]], lo, atol=1e-12)


def boost_after(meas, **nominal):
    d = build_design(nominal=NominalDesign(**nominal), detector=DetectorDesign(enable=False))
    ctl = OnboardController(d, position=(0.0, 0.0, 2.0))
    ctl.step(meas)
    return ctl.state.att_boost, ctl


@pytest.mark.parametrize("axis", [0, 1])
def test_the_boost_engages_on_a_departing_rate_only(axis):
    """At the hold point the set points are level: a rate that moves the tilt away
    from level engages the boost, the same rate back towards level does not, and
    neither does a departing rate below the threshold (0.35 rad/s)."""
    def meas(angle, rate):
        m = np.zeros(12)
        m[8] = 2.0
        m[axis], m[3 + axis] = angle, rate
        return m
    assert boost_after(meas(0.05, 0.5))[0] == 1
    assert boost_after(meas(-0.05, -0.5))[0] == 1
    assert boost_after(meas(0.05, -0.5))[0] == 0          # returning to level
    assert boost_after(meas(0.05, 0.3))[0] == 0           # below the threshold
    # without the departing rule, any large rate engages it (the fixed controller's rule)
    assert boost_after(meas(0.05, -0.5), boost_departing=False, boost_rate=0.35)[0] == 1
    # once engaged it holds until max(|p|, |q|) is below half the threshold
    on, ctl = boost_after(meas(0.05, 0.5))
    ctl.step(meas(0.05, 0.2))
    assert ctl.state.att_boost == 1
    ctl.step(meas(0.05, 0.15))
    assert ctl.state.att_boost == 0


WORLD = {"tau_motor": 0.03}   # the slowest motors of the presets, ideal sensors


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_a_late_report_with_slow_motors_is_recovered(rotor):
    """The paper's vehicle, 30 ms motors, the failure reported 0.15 s late (the
    presets' latest oracle): the healthy law's boost and priority mixer hold it
    until the hand-over, and the flight recovers (docs/robustness.md)."""
    case = FailureCase(rotor)
    r, _ = sc.run_failure(case, sim=sc.outer_simulator(case, world=WORLD), detect_delay=0.15, log=False)
    assert r.status == "ok" and r.summary["final_error"] < 0.1
    assert r.summary["max_tilt_after_fail"] < 1.0


def test_the_same_flight_with_the_fixed_controllers_healthy_law_is_lost():
    """The fixed controller's healthy law (boost critically damped at 30 rad/s on
    any rate above 1 rad/s, each rotor clipped on its own) loses that flight:
    what the change is for."""
    case = FailureCase(2)
    sim = sc.outer_simulator(case, world=WORLD, nominal_design=NominalDesign.fixed())
    r, _ = sc.run_failure(case, sim=sim, detect_delay=0.15, log=False)
    assert r.status == "lost_control"
