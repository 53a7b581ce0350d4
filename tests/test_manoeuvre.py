"""A rotor lost while the vehicle is banked: the `tilt` scenario key.

For the last `manoeuvre` seconds before the failure the guidance feeds an
Earth-frame acceleration of g tilt toward `tilt_heading` forward
(rl_set_feedforward); the healthy law's small-angle set points are
a / g, so the vehicle banks by `tilt` and accelerates at g tan(tilt) on top of
its coast, and reaches the drawn velocity at the failure point.  The expected
values are the drawn ones and that kinematics, not the simulator's."""
import math

import numpy as np
import pytest

from rotorloss import scenarios as sc
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign import flight as fl
from rotorloss.campaign.plan import CampaignError
from campaign_plans import plan_from_toml


def _plan(tmp_path, text, n=3, **kw):
    return plan_from_toml(tmp_path, text, n=n, seed=11, duration=kw.pop("duration", 8.0), **kw)


def test_a_banked_flight_reaches_its_failure_point_banked(tmp_path):
    plan = _plan(tmp_path, "[scenario]\nt_fail = { uniform = [2.0, 4.0] }\nspeed = { uniform = [0.5, 3.0] }\n"
                           "tilt = { uniform = [0.05, 0.15] }\nmanoeuvre = 1.0\ndetect_delay = 0.1\n")
    for k in range(3):
        spec = plan.spec(k)
        s = spec["scenario_values"]
        r = fl.simulate(spec, log=True)
        i = int(np.argmax(r.t + 1e-12 >= s["t_fail"]))  # the first sample failed
        phi, theta = r["phi"][i], r["theta"][i]
        tilt = math.acos(math.cos(phi) * math.cos(theta))
        # banked by the drawn tilt (the attitude loop has settled within the 1 s manoeuvre)
        assert tilt == pytest.approx(s["tilt"], abs=2e-3)
        # toward the drawn direction: small-angle a = g R(psi) (theta, -phi), at psi = 0
        assert abs(math.remainder(math.atan2(-phi, theta) - s["tilt_heading"], 2 * math.pi)) < 0.02
        # at the drawn velocity and the failure point.  The start is computed with the
        # attitude loop's critically damped step response (its ramp lag, 2 / w_att =
        # 0.13 s, would otherwise leave the vehicle 0.13 a short of v_fail)
        v = np.array([r["vx"][i], r["vy"][i]])
        v_fail = s["speed"] * np.array([math.cos(s["heading"]), math.sin(s["heading"])])
        a = 9.81 * math.tan(s["tilt"])
        assert np.linalg.norm(v - v_fail) < 0.01 * a + 0.005
        pos = np.array([r["x"][i], r["y"][i]])
        assert np.linalg.norm(pos - np.asarray(sc.FAILURE_START[:2])) < 0.01
        # level until the manoeuvre starts
        before = r.t < s["t_fail"] - s["manoeuvre"] - 1e-9
        assert np.max(np.abs(r["phi"][before])) < 1e-6 and np.max(np.abs(r["theta"][before])) < 1e-6
        # the row reports the bank flown
        row = fl.outcome(spec, r)
        assert row["metrics"]["tilt_at_failure_rad"] == pytest.approx(tilt, abs=1e-12)
        # the feedforward holds the bank until the hand-over (0.1 s later), then the
        # fault-tolerant loops fly
        j = int(np.argmax(r.t + 1e-12 >= s["t_fail"] + 0.09))
        assert r["mode"][j] == 0 and math.hypot(r["phi_ref"][j], r["theta_ref"][j]) == pytest.approx(s["tilt"], abs=1e-9)
        assert r["mode"][-1] == 1


def test_a_bank_without_speed_and_a_manoeuvre_longer_than_the_healthy_phase(tmp_path):
    """A bank alone (no drawn speed) still coasts with the horizontal loop
    open, and a manoeuvre longer than t_fail starts at t = 0: the vehicle is
    at rest on the failure point at the failure, banked as drawn."""
    plan = _plan(tmp_path, "[scenario]\nt_fail = 1.5\ntilt = 0.1\nmanoeuvre = 3.0\ndetect_delay = 0.1\n", n=1)
    spec = plan.spec(0)
    s = spec["scenario_values"]
    assert s["coast"] and "speed" not in spec["drawn"]
    r = fl.simulate(spec, log=True)
    i = int(np.argmax(r.t + 1e-12 >= s["t_fail"]))
    assert math.acos(math.cos(r["phi"][i]) * math.cos(r["theta"][i])) == pytest.approx(0.1, abs=2e-3)
    assert math.hypot(r["vx"][i], r["vy"][i]) < 0.01 and math.hypot(r["x"][i], r["y"][i]) < 0.01


@pytest.mark.parametrize("text, match", [
    ("tilt = 0.2\n", r"bank of up to 0.2 rad is more than the healthy law's tilt limit \(0.15 rad\)"),
    ("tilt = 0.1\nmanoeuvre = 0.0\n", "a bank needs a manoeuvre of positive duration"),
    ("tilt = -0.1\n", "must be non-negative"),
])
def test_banks_the_flight_cannot_fly_are_refused(tmp_path, text, match):
    with pytest.raises((CampaignError, dsp.DispersionError), match=match):
        _plan(tmp_path, "[scenario]\n" + text)


def test_manoeuvre10_is_tolerance10_with_a_bank():
    t10, m10 = dsp.load("tolerance10"), dsp.load("manoeuvre10")
    assert {k: v for k, v in m10.items() if k not in ("tilt", "manoeuvre")} == t10
    assert m10["tilt"].form == "uniform" and m10["tilt"].args == (0.0, 0.15)
