"""Flight metrics on synthetic signals whose answers are known by construction.

settled_after (rotorloss.metrics) at its boundaries, then the summaries of
rotorloss.scenarios (summarize, summarize_flight) on hand-built logs: each
signal steps in or out of its band at a chosen sample, so every settling,
spin-up, recovery and saturation time is known to the sample.  The sample
period is 2^-7 s, so sample times and their differences are exact in binary.
"""
import numpy as np
import pytest

from rotorloss.metrics import settled_after
from rotorloss.scenarios import summarize, summarize_flight
from rotorloss.simulator import LOG_COLUMNS, SimulationResult
from rotorloss.vehicle import Vehicle

DT = 2.0 ** -7          # s
N = 20 * 128 + 1        # 20 s of samples, t = 0 .. 20 s
T = np.arange(N) * DT


# -- settled_after -----------------------------------------------------------------------

def test_always_inside_settles_at_the_first_sample():
    t = np.array([0.5, 0.7, 1.0, 1.6])
    assert settled_after(t, [True] * 4) == 0.5


def test_never_inside():
    assert settled_after(T, np.zeros(N, bool)) is None


@pytest.mark.parametrize("k", [1, 2, 17, N - 2])
def test_settles_exactly_at_sample_k(k):
    inside = np.arange(N) >= k
    if k >= 2:
        inside[k - 2] = True   # an early visit does not count: it leaves again at k - 1
    assert settled_after(T, inside) == T[k]


def test_leaving_at_the_last_sample_is_not_settled():
    inside = np.ones(N, bool)
    inside[-1] = False
    assert settled_after(T, inside) is None


def test_inside_only_at_the_last_sample():
    inside = np.zeros(N, bool)
    inside[-1] = True
    assert settled_after(T, inside) == T[-1]


def test_uneven_sample_times_and_plain_lists():
    t = [0.0, 0.1, 0.35, 0.4, 1.0]
    assert settled_after(t, [False, True, False, True, True]) == 0.4


# -- hand-built logs ------------------------------------------------------------------------

VEHICLE = Vehicle.paper()
R_BAR = 1.962


def make_result(rotor=2, r_bar=R_BAR, failure=None, outer=False, **columns):
    log = np.zeros((N, len(LOG_COLUMNS)))
    log[:, 0] = T
    log[:, LOG_COLUMNS.index("r")] = r_bar
    log[:, LOG_COLUMNS.index("r_ref")] = r_bar
    for name, values in columns.items():
        log[:, LOG_COLUMNS.index(name)] = values
    settings = {"duration": T[-1], "dt": DT, "rate_hz": 1 / DT, "outer": outer, "failure": failure}
    return SimulationResult(log=log, status="ok", rotor=rotor, r_bar=r_bar, vehicle=VEHICLE,
                            settings=settings)


def step(before, after, k):
    """before for samples < k, after from sample k on."""
    return np.where(np.arange(N) < k, before, after)


def test_summarize_inner_flight():
    k_phi, k_r = 300, 1234
    phi = step(0.2, 1e-3, k_phi)      # exactly on the band edge counts as inside (|e| <= band)
    phi[k_phi - 1] = 1.5e-3
    theta = np.full(N, 1e-4)
    theta[-1] = 2e-3                  # leaves at the last sample: not settled
    r = R_BAR + step(0.3, -0.005, k_r)
    r[k_r - 1] = R_BAR + 0.015        # outside 1e-2 (and inside 2e-2)
    r[-1] = R_BAR + 0.002             # the final error is the last sample's
    phi[-1] = -1e-3
    # thrusts: f2 is the failed rotor (always 0); f4 on f_min for samples [100, 612);
    # f1 on f_max for [50, 70) plus one sample within tol (1e-9) below it; f3 clear of both
    f1 = np.full(N, 2.5)
    f1[50:70] = VEHICLE.f_max
    f1[80] = VEHICLE.f_max - 5e-10
    f1[81] = VEHICLE.f_max - 2e-9
    f3 = np.full(N, 2.5)
    f4 = np.full(N, 1.0)
    f4[100:612] = VEHICLE.f_min
    f4[-1] = VEHICLE.f_min            # the last sample carries no time
    z = np.linspace(5.0, 3.5, N)
    s = summarize(make_result(phi=phi, theta=theta, r=r, f1=f1, f3=f3, f4=f4, z=z), window=5.0)

    assert s["settling_time_s"] == {"phi_1e-3": T[k_phi], "theta_1e-3": None, "r_1e-2": T[k_r]}
    assert s["duration_flown_s"] == 20.0
    assert s["failed_rotor"] == 2 and s["status"] == "ok"
    sat = s["saturation_s"]
    assert sat["f2"] == {"at_f_min_s": 20.0, "at_f_max_s": 0.0, "failed_rotor": True}
    assert sat["f4"] == {"at_f_min_s": 512 * DT, "at_f_max_s": 0.0}
    assert sat["f1"] == {"at_f_min_s": 0.0, "at_f_max_s": 21 * DT}
    assert sat["f3"] == {"at_f_min_s": 0.0, "at_f_max_s": 0.0}
    assert s["final_error"] == {"phi": -1e-3, "theta": 2e-3, "r_minus_r_bar": pytest.approx(0.002, abs=1e-15)}
    assert s["max_abs_phi"] == 0.2 and s["max_abs_theta"] == 2e-3 and s["max_tilt"] == 0.2
    assert s["altitude_change_m"] == pytest.approx(-1.5, abs=1e-12)


def test_summarize_window_includes_its_first_sample():
    """The last-window maxima include the sample at t[-1] - window and nothing before it."""
    j = N - 1 - 5 * 128               # t[j] = t[-1] - 5 s exactly
    phi = np.zeros(N)
    phi[j] = 0.01
    phi[j - 1] = 0.5
    s = summarize(make_result(phi=phi))              # default window: the last 5 s
    assert s["max_abs_last_5s"]["phi"] == 0.01
    assert s["max_abs_phi"] == 0.5


def failure_log(k_fail=256, k_spun=700, k_track=900, t_fail=2.0, detect_delay=0.1):
    """A mid-flight failure at sample k_fail (t = 2 s): the spin is within 5 % of
    r_bar from k_spun, roll tracks its reference to 0.05 rad from k_track; before
    the failure both were far out (which must not count).  The sample just before
    each of those lies between the band and twice the band (roll: on the edge,
    0.05 rad, outside a strict band)."""
    assert T[k_fail] == t_fail
    r = step(0.0, 1.04 * R_BAR, k_spun)        # not spinning, then 4 % off r_bar
    if k_spun - 1 > k_fail:
        r[k_spun - 1] = 1.07 * R_BAR
    phi = step(0.3, 0.01, k_track)
    if k_track - 1 > k_fail:
        phi[k_track - 1] = 0.05
    phi_ref = np.zeros(N)
    phi[:k_fail] = 0.4                         # large tilt before the failure: excluded
    phi[k_fail] = phi_ref[k_fail] = 0.35       # largest tilt after (at) the failure, tracked
    z = np.full(N, 2.0)
    z[k_fail:k_fail + 400] = 2.0 - 1.25 * np.sin(np.linspace(0, np.pi, 400))   # dips to 0.75 m
    x = step(3.0, 0.04, 1500)                  # position error 3 m, then 0.04 m <= band
    x[1500] = 0.05                             # on the band edge: inside (err <= band)
    x[-1] = -0.03
    # the target is the last sample's reference (the references before differ)
    refs = {name: np.r_[np.full(N - 1, before), last] for name, before, last in
            (("x_ref", 1.0, 0.0), ("y_ref", -1.0, 0.0), ("z_ref", 3.0, 2.0))}
    vx = step(0.5, 0.0, 1280)
    vx[1280] = 0.3                             # t = 10 s = t[-1] - window: inside the window
    failure = {"t_fail": t_fail, "detect_delay": detect_delay}
    theta = np.full(N, 0.03)                   # pitch tracks its (nonzero) reference exactly
    cols = dict(r=r, phi=phi, phi_ref=phi_ref, theta=theta, theta_ref=theta, z=z, x=x, vx=vx, **refs)
    return make_result(failure=failure, outer=True, **cols), (k_fail, k_spun, k_track)


def test_summarize_flight_times_since_failure():
    res, (k_fail, k_spun, k_track) = failure_log()
    s = summarize_flight(res)                  # defaults: window 10 s, band 0.05 m
    assert s["time_to_spin_up_s"] == T[k_spun] - T[k_fail]
    assert s["time_to_recover_s"] == T[k_track] - T[k_fail]
    assert s["fail_at_s"] == 2.0 and s["detect_delay_s"] == 0.1
    assert s["max_tilt_after_failure_rad"] == 0.35
    assert s["altitude_lost_m"] == pytest.approx(1.25, abs=1e-4)   # sampled sine: peak within 4e-5
    assert s["settling_time_0.05m_s"] == T[1500]
    assert s["target"] == [0.0, 0.0, 2.0]
    assert s["final_position_error_m"] == pytest.approx(0.03, abs=1e-15)
    assert s["largest_distance_from_target_m"] == pytest.approx(np.hypot(3.0, 1.25), abs=1e-4)
    assert s["max_speed_last_10s_mps"] == 0.3
    assert s["max_position_error_last_10s_m"] == 3.0
    assert s["min_altitude_m"] == pytest.approx(0.75, abs=1e-4)


def test_recovery_waits_for_the_spin():
    """Roll tracks first, the spin arrives later: recovered when both hold."""
    res, (k_fail, k_spun, _k) = failure_log(k_spun=1000, k_track=900)
    s = summarize_flight(res)
    assert s["time_to_recover_s"] == T[k_spun] - T[k_fail]
    assert s["time_to_spin_up_s"] == T[k_spun] - T[k_fail]


def test_failure_after_the_last_sample():
    """Nothing flown after the failure: it never happened, so no after-failure numbers (null)."""
    res, _ = failure_log()
    res.settings["failure"]["t_fail"] = T[-1] + 1.0
    s = summarize_flight(res)
    assert s["failure_time_s"] is None
    assert s["max_tilt_after_failure_rad"] is None and s["altitude_lost_m"] is None
    assert s["time_to_spin_up_s"] is None and s["time_to_recover_s"] is None


def test_climbing_after_the_failure_loses_no_altitude():
    """Failure between two samples, climbing from there on: 0 m lost (not negative)."""
    res, _ = failure_log()
    res.settings["failure"]["t_fail"] = T[256] + DT / 2
    res["z"][:] = 2.0 + T                      # climbing all the time
    s = summarize_flight(res)
    assert s["altitude_lost_m"] == 0.0


def test_recovered_at_the_failure_counts_zero():
    """Inside both bands at and after the failure sample: 0 s, not negative and not None."""
    res, _ = failure_log(k_spun=256, k_track=256)
    s = summarize_flight(res)
    assert s["time_to_spin_up_s"] == 0.0 and s["time_to_recover_s"] == 0.0


def test_never_recovered_is_none():
    res, _ = failure_log(k_track=N)   # roll never tracks
    s = summarize_flight(res)
    assert s["time_to_recover_s"] is None
    assert s["time_to_spin_up_s"] == T[700] - T[256]


def test_altitude_lost_counts_from_the_failure_height():
    """z at the failure (interpolated between samples) minus the lowest z after it;
    a lower point before the failure is not an altitude loss."""
    res, _ = failure_log(t_fail=2.0)
    z = res["z"]
    z[:100] = 0.1                              # low before the failure
    z[256] = 2.5                               # failure height 2.5 m
    s = summarize_flight(res)
    assert s["altitude_lost_m"] == pytest.approx(2.5 - 0.75, abs=1e-4)
