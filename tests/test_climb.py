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
from campaign_plans import plan_from_toml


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
    return plan_from_toml(tmp_path, text, n=n, seed=3, duration=kw.pop("duration", 12.0), **kw)


def test_a_campaign_flight_reaches_its_failure_point_climbing(tmp_path):
    """Climbs up to the healthy law's 3 m/s and descents up to its 1 m/s."""
    plan = _plan(tmp_path, "[scenario]\nt_fail = { uniform = [2.0, 3.0] }\n"
                           "climb = { uniform = [-1.0, 3.0] }\ndz = 8.0\ndetector = 1\n", n=6)
    seen = []
    for k in range(6):
        spec = plan.spec(k)
        s = spec["scenario_values"]
        r = fl.simulate(spec, log=True)
        i = int(np.argmax(r.t + 1e-12 >= s["t_fail"]))  # the first sample failed
        z_fail = sc.FAILURE_START[2] + 8.0
        # the vehicle passes its failure point climbing (or descending) as commanded: the
        # set point moves with it and the climb rate is fed forward (measured: within
        # 2 mm and 0.1 %)
        assert abs(r["z"][i] - z_fail) < 0.01
        assert abs(r["vz"][i] - s["climb"]) < 0.01 * abs(s["climb"]) + 1e-3
        # the row reports the speed actually reached
        row = fl.outcome(spec, r)
        assert row["metrics"]["vertical_speed_at_failure_mps"] == pytest.approx(r["vz"][i], abs=1e-9)
        seen.append(s["climb"])
    assert min(seen) < 0 < 1.0 < max(seen)


def test_climbs_the_flight_cannot_fly_are_refused(tmp_path):
    # the healthy law climbs at up to 3 m/s and descends at up to 1 m/s (NominalDesign)
    with pytest.raises(CampaignError, match=r"descent of up to 2 m/s .* descent limit \(1 m/s\)"):
        _plan(tmp_path, "[scenario]\nclimb = { uniform = [-2.0, 0.5] }\ndz = 5.0\n")
    with pytest.raises(CampaignError, match=r"climb of up to 3.5 m/s .* climb limit \(3 m/s\)"):
        _plan(tmp_path, "[scenario]\nclimb = { uniform = [-1.0, 3.5] }\ndz = 20.0\n")
    _plan(tmp_path, "[scenario]\nt_fail = 2.0\nclimb = { uniform = [-1.0, 3.0] }\ndz = 6.0\n")
    # the controller before the scheduling: 1 m/s both ways
    with pytest.raises(CampaignError, match=r"climb of up to 1.5 m/s .* climb limit \(1 m/s\)"):
        _plan(tmp_path, "[scenario]\nt_fail = 2.0\nclimb = 1.5\ndz = 3.0\n", controller="fixed")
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


@pytest.mark.parametrize("controller, up, down", [("robust", 3.0, 1.0), ("fixed", 1.0, 1.0)])
def test_the_healthy_law_climbs_and_descends_at_its_own_limits(controller, up, down):
    """A healthy flight to a target 40 m above, then back down: between 10 m
    and 34 m of the way (before the approach brakes at e = v / pv) the climb
    flies at the climb limit and the descent at the descent limit, to 8 %
    (measured: 3.03-3.16 m/s in the 3 m/s climb, 1.00-1.04 m/s in the 1 m/s
    descent: the altitude integral, wound up while the climb accelerates,
    decays with the limited loop's slow pole at 0.2 rad/s).  The expected speeds are the
    design's stated limits (PX4's default ascent and descent limits for the
    current controller; 1 m/s both ways for the one before the scheduling),
    not the code's."""
    from rotorloss.outer_design import controller_designs
    outer, nominal = controller_designs(controller)
    assert (nominal.v_up, nominal.v_down) == (up, down)
    case = FailureCase(2)
    sim = sc.outer_simulator(case, outer_design=outer, nominal_design=nominal)
    x0 = sc.failure_initial_state()
    z0 = x0[8]
    t_back = 6.0 + 40.0 / up
    r, _ = sc.run_healthy(case, duration=t_back + 6.0 + 40.0 / down, target=(0.0, 0.0, z0 + 40.0),
                          x0=x0, sim=sim, steps=[(t_back, (0.0, 0.0, z0))])
    t, z, vz = r["t"], r["z"], r["vz"]
    middle = (z > z0 + 10.0) & (z < z0 + 34.0)
    climbing, descending = middle & (t < t_back), middle & (t > t_back)
    assert climbing.sum() > 0.5 * 24.0 / up / 1e-3 and descending.sum() > 0.5 * 24.0 / down / 1e-3
    assert np.all(np.abs(vz[climbing] - up) < 0.08 * up), (vz[climbing].min(), vz[climbing].max())
    assert np.all(np.abs(vz[descending] + down) < 0.08 * down), (vz[descending].min(), vz[descending].max())
    assert np.all(r["mode"] == 0)
