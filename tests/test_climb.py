"""A failure while climbing or descending: the world's commanded set-point ramp,
the campaign's `climb` quantity, the `extends` of dispersion files, the
climb10 preset and the refusals that keep such flights physical."""
import numpy as np
import pytest

from rotorloss import scenarios as sc
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign import flight as fl
from rotorloss.campaign.plan import CLIMB_START_MIN_Z, CampaignError, Plan
from rotorloss.failure_case import FailureCase


def test_the_set_point_ramps_then_becomes_the_target():
    """The logged set point is start + rate t while t < until, the target after
    (arithmetic, not the world's own code)."""
    case = FailureCase(2)
    start, rate, until = (0.5, -0.2, 3.0), (0.1, 0.0, 0.4), 2.0
    x0 = sc.failure_initial_state((0.5, -0.2, 3.0))
    r, _ = sc.run_failure(case, duration=4.0, fail_at=3.5, detect_delay=0.05, x0=x0,
                          ramp=(start, rate, until))
    ref = np.c_[r["x_ref"], r["y_ref"], r["z_ref"]]
    t = r.t
    before = t < until - 1e-9
    expect = np.asarray(start) + np.outer(t[before], rate)
    assert np.allclose(ref[before], expect, atol=1e-12)
    assert np.allclose(ref[(t > until + 1e-9) & (t < 3.5)], sc.FAILURE_TARGET, atol=1e-12)
    # the healthy law follows the commanded climb: at the end of the ramp it rises at ~0.4 m/s
    k = int(np.searchsorted(t, until)) - 1
    assert 0.25 < r["vz"][k] < 0.6


def _plan(tmp_path, text, n=4, **kw):
    f = tmp_path / "d.toml"
    f.write_text(text)
    return Plan(scenarios=["failure"], rotors=[2], n=n, seed=3, duration=kw.pop("duration", 12.0),
                dispersions=dsp.load(f), **kw)


def test_a_campaign_flight_reaches_its_failure_point_climbing(tmp_path):
    plan = _plan(tmp_path, "[scenario]\nt_fail = { uniform = [2.0, 3.0] }\n"
                           "climb = { uniform = [-1.0, 1.0] }\ndz = 3.0\ndetector = 1\n")
    seen = []
    for k in range(4):
        spec = plan.spec(k)
        s = spec["scenario_values"]
        r = fl.simulate(spec, log=True)
        i = int(np.argmax(r.t + 1e-12 >= s["t_fail"]))  # the first sample failed
        z_fail = sc.FAILURE_START[2] + 3.0
        # the vehicle passes near its failure point climbing (or descending) as commanded
        assert abs(r["z"][i] - z_fail) < 0.6
        assert np.sign(r["vz"][i]) == np.sign(s["climb"]) and 0.6 < r["vz"][i] / s["climb"] < 1.6
        # the row reports the speed actually reached
        row = fl.outcome(spec, r)
        assert row["metrics"]["vertical_speed_at_failure_mps"] == pytest.approx(r["vz"][i], abs=1e-9)
        seen.append(s["climb"])
    assert min(seen) < 0 < max(seen)


def test_climbs_the_flight_cannot_fly_are_refused(tmp_path):
    with pytest.raises(CampaignError, match="vertical speed limit"):
        _plan(tmp_path, "[scenario]\nclimb = { uniform = [-2.0, 0.5] }\ndz = 5.0\n")
    with pytest.raises(CampaignError, match=f"starts below {CLIMB_START_MIN_Z:g} m.*dz must be at least 1 m"):  # 0.5 + 0.5 * 5 - 2
        _plan(tmp_path, "[scenario]\nt_fail = 5.0\nclimb = 0.5\n")
    # legacy: no vertical speed limit, so a faster climb is flown
    _plan(tmp_path, "[scenario]\nt_fail = 2.0\nclimb = 1.5\ndz = 3.0\n", controller="legacy")


def test_extends_merges_tables_and_refuses_loops(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text("[vehicle]\nm = { rel_uniform = 0.1 }\n[scenario]\nt_fail = 2.0\n")
    child = tmp_path / "child.toml"
    child.write_text('extends = "base.toml"\n[scenario]\nt_fail = 3.0\nclimb = 0.5\n')
    d = dsp.load(child)
    assert d["m"].form == "rel_uniform" and d["t_fail"].args == (3.0,) and d["climb"].args == (0.5,)
    loop = tmp_path / "loop.toml"
    loop.write_text('extends = "loop.toml"\n')
    with pytest.raises(dsp.DispersionError, match="extends itself"):
        dsp.load(loop)
    bad = tmp_path / "bad.toml"
    bad.write_text("extends = 3\n")
    with pytest.raises(dsp.DispersionError, match="extends must name"):
        dsp.load(bad)
    missing = tmp_path / "missing.toml"
    missing.write_text('extends = "nowhere"\n')
    with pytest.raises(dsp.DispersionError, match="no such file and no such preset"):
        dsp.load(missing)


def test_climb10_is_tolerance10_with_a_climb():
    t10, c10 = dsp.load("tolerance10"), dsp.load("climb10")
    assert set(c10) == set(t10) | {"climb", "dz"}
    assert all(c10[k] == t10[k] for k in t10)
    assert c10["climb"].args == (-1.0, 1.0) and c10["dz"].args == (3.5,)
    Plan(scenarios=["failure"], rotors=[1, 2, 3, 4], n=10, seed=7, duration=60.0, dispersions=c10)
