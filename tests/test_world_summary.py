"""The world's on-the-fly summary (csrc/world.c) against the log of the same flight.

Campaigns fly without a log and judge flights by the summary the world keeps
as it goes (rl_world_summary).  Here the same flight is logged too and every
summary field is computed a second time from the log, in numpy: maxima over
the whole flight, after the failure and over the last ``window`` seconds
(window = 10 s, the simulator's, and a non-default 3 s through the world's
own configuration), the altitude at the failure, the final error, the end
time, the rows, the declared rotor and time, and the final state.
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc

NOISY = {"noise_attitude": 1e-3, "noise_rate": 5e-3, "noise_position": 5e-3, "noise_velocity": 5e-3,
         "tau_motor": 0.02, "seed": 5}


def fly(window, rotor=3, duration=20.0, fail_at=2.0):
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case, world=NOISY)
    call = sim._call

    def with_window(W, *args):
        W.window = window
        return call(W, *args)

    sim._call = with_window
    r, _ = sc.run_failure(case, duration=duration, fail_at=fail_at, sim=sim)
    return r


@pytest.mark.parametrize("window", [10.0, 3.0])
def test_summary_is_what_the_log_says(window):
    r = fly(window)
    s, t = r.summary, r.t
    assert r.status == "ok" and s["status"] == 0
    pos = np.c_[r["x"], r["y"], r["z"]]
    hold = np.c_[r["x_ref"], r["y_ref"], r["z_ref"]]
    err = np.linalg.norm(pos - hold, axis=1)
    speed = np.linalg.norm(np.c_[r["vx"], r["vy"], r["vz"]], axis=1)
    tilt = np.maximum(np.abs(r["phi"]), np.abs(r["theta"]))
    failed = t >= 2.0 - 1e-12
    last = t >= t[-1] - window - 1e-12
    assert last.sum() == round(window * r.settings["rate_hz"]) + 1     # both ends of the window
    assert s["rows"] == len(t) and s["t_end"] == t[-1]
    assert s["max_tilt"] == tilt.max()
    assert s["max_tilt_after_fail"] == tilt[failed].max()
    assert s["min_z"] == r["z"].min()
    assert s["z_at_fail"] == r["z"][np.argmax(failed)]
    assert s["max_error"] == pytest.approx(err.max(), rel=1e-15)
    assert s["max_error_last"] == pytest.approx(err[last].max(), rel=1e-15)
    assert s["max_speed_last"] == pytest.approx(speed[last].max(), rel=1e-15)
    assert s["final_error"] == pytest.approx(err[-1], rel=1e-15)
    mode = r["mode"]
    k = int(np.argmax(mode == 1))
    assert mode[k] == 1 and np.all(mode[:k] == 0)
    # the detector declares in the sample before the first fault-tolerant command
    # (rl_step hands over after that sample's healthy command)
    assert s["declared_rotor"] == 3 and s["declared_at"] == t[k - 1]
    assert s["ctl_errors"] == 0


def test_the_last_window_is_the_configured_one():
    """A 3 s window and a 10 s window differ on a flight still settling: the
    world uses the window it is given."""
    short, long_ = fly(3.0, duration=25.0), fly(10.0, duration=25.0)
    assert short.summary["max_error_last"] < long_.summary["max_error_last"]


def test_summary_of_a_flight_that_stays_close():
    """A healthy hover 5 cm from its target: every error below 1 m, the maxima still the log's."""
    case = FailureCase(2)
    sim = sc.outer_simulator(case)
    x0 = np.zeros(12)
    x0[6:9] = (0.03, -0.04, 2.0)
    r = sim.run(3.0, x0=x0, outer={"target": (0.0, 0.0, 2.0)}, failure={"t_fail": None})
    err = np.linalg.norm(np.c_[r["x"], r["y"], r["z"] - 2.0], axis=1)
    assert err.max() < 0.1
    assert r.summary["max_error"] == pytest.approx(err.max(), rel=1e-15)
    assert r.summary["max_tilt"] == np.maximum(np.abs(r["phi"]), np.abs(r["theta"])).max()
