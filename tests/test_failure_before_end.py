"""A failure flight that ends before the rotor fails reports no failure.

A crash or a loss of control before ``fail_at`` means the failure never
happened: ``failure_time_s`` and every metric about the time after it are
null in the summary, never 0.0 (docs/outputs.md); the metrics that do not
depend on the failure stay as they are.
"""
import json

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.scenarios import (failure_initial_state, outer_simulator, run_failure,
                                 summarize_flight)

FAIL_AT = 2.0
AFTER_FAILURE = ("failure_time_s", "time_to_recover_s", "time_to_spin_up_s", "altitude_lost_m",
                 "max_tilt_after_failure_rad")

# the world of the bug report: it loses control at ~0.67 s, long before the failure
NOISY_WORLD = {"noise_attitude": 1.0, "noise_rate": 10.0, "noise_position": 10.0,
               "noise_velocity": 10.0, "gyro_bias": 1.0, "tau_motor": 1.0}


@pytest.fixture(scope="module")
def sim2(clib):
    case = FailureCase(2, library=clib)
    return case, outer_simulator(case)


def _fly(case, sim, duration=4.0, vz=None):
    x0 = failure_initial_state()
    if vz is not None:
        x0[11] = vz
    result, _ = run_failure(case, duration=duration, fail_at=FAIL_AT, x0=x0, sim=sim)
    return result, summarize_flight(result)


def test_crash_before_the_failure_reports_no_failure_metrics(sim2):
    """``--initial vz=-50``: the vehicle hits the ground at 0.04 s, the rotor never fails."""
    case, sim = sim2
    result, s = _fly(case, sim, vz=-50.0)
    assert s["status"] == "crashed"
    assert result.t[-1] < FAIL_AT
    for key in AFTER_FAILURE:
        assert key in s and s[key] is None, (key, s.get(key))
    # the metrics that do not depend on the failure are still there, and numbers
    assert s["duration_flown_s"] == pytest.approx(result.t[-1])
    assert s["duration_flown_s"] < 0.1
    target = np.array(s["target"])
    pos = np.c_[result["x"], result["y"], result["z"]]
    err = np.linalg.norm(pos - target, axis=1)
    assert s["final_position_error_m"] == pytest.approx(err[-1])
    assert s["largest_distance_from_target_m"] == pytest.approx(err.max())
    assert s["min_altitude_m"] == pytest.approx(result["z"].min())
    # the scheduled failure itself stays on record as a setting
    assert s["fail_at_s"] == FAIL_AT
    assert s["settings"]["failure"]["t_fail"] == FAIL_AT
    json.dumps(s, allow_nan=False)          # JSON-ready: null, not NaN


def test_loss_of_control_before_the_failure_reports_no_failure_metrics(clib):
    """The noisy world of the bug report loses control before 2 s."""
    case = FailureCase(2, library=clib)
    sim = outer_simulator(case, world=NOISY_WORLD)
    result, s = _fly(case, sim)
    assert s["status"] != "ok"
    assert result.t[-1] < FAIL_AT
    for key in AFTER_FAILURE:
        assert s[key] is None, (key, s[key])


def test_normal_failure_flight_still_reports_the_failure(sim2):
    """The default 4 s failure flight: the rotor fails at 2 s; the summary's
    after-failure numbers agree with the log, computed here independently."""
    case, sim = sim2
    result, s = _fly(case, sim)
    t = result.t
    assert s["status"] == "ok" and t[-1] >= FAIL_AT
    assert s["failure_time_s"] == FAIL_AT
    after = t >= FAIL_AT
    z_at_fail = result["z"][np.argmin(np.abs(t - FAIL_AT))]   # 2 s is a sample time
    lost = max(0.0, z_at_fail - result["z"][after].min())
    assert isinstance(s["altitude_lost_m"], float)
    assert s["altitude_lost_m"] == pytest.approx(lost, abs=1e-9)
    assert s["altitude_lost_m"] > 0.0              # the failed vehicle sags
    tilt = np.maximum(np.abs(result["phi"]), np.abs(result["theta"]))
    assert s["max_tilt_after_failure_rad"] == pytest.approx(tilt[after].max(), abs=1e-12)
    assert s["max_tilt_after_failure_rad"] > 0.0
    # the rotor's own thrust is gone from the failure on
    assert result[f"f{case.rotor}"][after].max() == 0.0
    for key in ("time_to_spin_up_s", "time_to_recover_s"):
        v = s[key]
        assert v is None or (isinstance(v, float) and 0.0 <= v <= t[-1] - FAIL_AT), (key, v)


def test_flight_ending_at_the_failure_time_counts_the_failure(sim2):
    """A flight whose last sample is the failure's: the world fails the rotor
    at that sample, so the failure happened (the boundary of the rule)."""
    case, sim = sim2
    result, s = _fly(case, sim, duration=FAIL_AT)
    assert result.t[-1] == pytest.approx(FAIL_AT)
    assert s["failure_time_s"] == FAIL_AT
    assert s["max_tilt_after_failure_rad"] is not None and s["altitude_lost_m"] is not None


def test_a_campaign_flight_lost_before_the_failure_has_no_failure_metrics():
    """The campaign's row comes from the world's on-the-fly summary: a flight
    lost before t_fail has no state at a failure nor a time after one (null,
    not the start state and 0.0)."""
    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign.flight import fly
    from rotorloss.campaign.plan import Plan
    late = 6.0   # the failure late in the flight, long after this world has lost the vehicle
    plan = Plan(scenarios=["failure"], rotors=[2], n=1, seed=3, duration=8.0,
                dispersions=dsp.parse({"world": NOISY_WORLD, "scenario": {"t_fail": late}}))
    row = fly(plan.spec(0))
    m = row["metrics"]
    assert row["status"] != "ok" and m["duration_flown_s"] < late, (row["status"], m["duration_flown_s"])
    for key in ("max_tilt_after_failure_rad", "drop_below_failure_altitude_m",
                "vertical_speed_at_failure_mps", "tilt_at_failure_rad"):
        assert m[key] is None, (key, m[key])
    # a flight that lives past the failure keeps them
    plan = Plan(scenarios=["failure"], rotors=[2], n=1, seed=3, duration=4.0,
                dispersions=dsp.parse({"scenario": {"t_fail": FAIL_AT}}))
    m = fly(plan.spec(0))["metrics"]
    assert m["duration_flown_s"] > FAIL_AT and m["max_tilt_after_failure_rad"] > 0.1
    assert m["vertical_speed_at_failure_mps"] == pytest.approx(0.0, abs=1e-6)
