"""Monte Carlo campaigns: determinism across worker counts and a Dask cluster,
resume after kill -9, error flights, refused dispersion files, replay."""
from __future__ import annotations

import dataclasses
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign.analysis import wilson
from rotorloss.campaign.plan import CampaignError, Plan
from rotorloss.campaign.pool import run_local
from rotorloss.campaign.runner import replay, run_campaign

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

# a small campaign with every table dispersed (2 s outer flights: fast, and
# the world's lag, noise and bias all take part)
SMALL = {
    "vehicle": {"m": {"rel_uniform": 0.1}, "Ixx": {"rel_uniform": 0.1}, "Izz": {"with": "Ixx"},
                "kr": {"rel_normal": 0.05}, "rate_limit": {"uniform": [40.0, 60.0]}},
    "world": {"tau_motor": {"uniform": [0.0, 0.03]}, "noise_rate": 2e-3, "noise_attitude": 2e-3,
              "gyro_bias": 5e-3, "latency_samples": {"uniform": [0, 2]}},
    "scenario": {"dphi": {"uniform": [-0.05, 0.05]}},
}


def small_plan(**kw):
    args = dict(scenarios=["outer"], rotors=[1, 2], n=6, seed=11, duration=2.0,
                dispersions=dsp.parse(SMALL))
    args.update(kw)
    return Plan(**args)


def csv_text(d):
    return (Path(d) / "flights.csv").read_text()


# -- dispersion files -------------------------------------------------------------

BAD = [
    ({"vehicle": {"mass": 0.5}}, "unknown key 'mass'"),
    ({"sensors": {}}, "unknown table [sensors]"),
    ({"vehicle": {"m": {"gauss": 0.1}}}, "unknown form"),
    ({"vehicle": {"m": {"rel_uniform": 0.1, "uniform": [0.4, 0.6]}}}, "unknown form"),
    ({"vehicle": {"m": "heavy"}}, "must be a number"),
    ({"vehicle": {"m": True}}, "must be a number"),
    ({"vehicle": {"m": {"uniform": [0.6, 0.4]}}}, "lo <= hi"),
    ({"vehicle": {"m": {"uniform": [0.4]}}}, "two finite numbers"),
    ({"vehicle": {"m": {"uniform": [-0.1, 0.4]}}}, "must be positive"),
    ({"vehicle": {"m": {"rel_uniform": 1.5}}}, "need < 1"),
    ({"vehicle": {"m": {"rel_normal": -0.1}}}, "non-negative number"),
    ({"vehicle": {"Izz": {"with": "Ixx"}}}, "needs Ixx dispersed"),
    ({"vehicle": {"Izz": {"with": "mass"}}}, "another [vehicle] quantity"),
    ({"world": {"tau_motor": {"rel_uniform": 0.1}}}, "only [vehicle]"),
    ({"world": {"tau_motor": -0.01}}, "must be non-negative"),
    ({"world": {"latency_samples": 1.5}}, "whole number"),
    ({"scenario": {"t_fail": {"uniform": [-1, 2]}}}, "must be non-negative"),
    ({"vehicle": {"g": 9.7}}, "unknown key 'g'"),
]


@pytest.mark.parametrize("data, message", BAD)
def test_bad_dispersions_refused(data, message):
    with pytest.raises(dsp.DispersionError) as e:
        dsp.parse(data, "bad.toml")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_bad_file_via_cli_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[world]\nnoise_rate = { normal = 0.1 }\n")
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--dispersions", str(bad), "--out",
                        str(tmp_path / "c")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "unknown form" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "c").exists()


def test_standalone_campaign_takes_no_abbreviation(tmp_path):
    """``python -m rotorloss.campaign --wor 3`` once flew a whole default campaign on 3 workers."""
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--wor", "3", "--scenario", "outer", "--failed-rotor", "1",
                        "--n", "1", "--duration", "0.01", "--quiet", "--no-figures", "--out", str(tmp_path / "c")],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and p.stderr.strip() == "rotorloss: error: unrecognized arguments: --wor 3"
    assert not (tmp_path / "c").exists()


def test_presets_load_and_grid_parses():
    for name in ("tolerance10", "tolerance20", "ideal"):
        dsp.load(name)
    t20 = dsp.load("tolerance20")
    assert t20["m"].args == (0.2,) and t20["tau_motor"].args == (0.0, 0.03)
    assert dsp.parse_grid("f_max=3:6:13") == ("f_max", list(np.linspace(3, 6, 13)))
    for bad in ("f_max=3:6", "f_max=6:3:4", "nothing=1:2:3", "latency_samples=0:1:3", "f_max"):
        with pytest.raises(dsp.DispersionError):
            dsp.parse_grid(bad)


def test_draws_depend_on_seed_and_index_only():
    a, b = small_plan(), small_plan(rotors=[2], n=12)
    # flight 6 of `a` is rotor 2, draw 0; flight 0 of `b` is rotor 2, draw 0
    assert a.spec(6)["drawn"] == b.spec(0)["drawn"]
    assert a.spec(1)["drawn"] != a.spec(2)["drawn"]
    # Izz keeps the design Izz/Ixx ratio; rel_uniform stays within its bounds
    for k in range(a.n_flights):
        d = a.spec(k)["drawn"]
        assert math.isclose(d["Izz"] / d["Ixx"], 1.16e-2 / 5.9e-3, rel_tol=1e-12)
        assert 0.45 <= d["m"] <= 0.55 and d["latency_samples"] in (0, 1, 2)
    # adding a dispersion leaves the others' draws alone
    more = dsp.parse({**SMALL, "world": {**SMALL["world"], "noise_position": {"uniform": [0, 0.01]}}})
    c = small_plan(dispersions=more)
    assert {k: v for k, v in c.spec(3)["drawn"].items() if k != "noise_position"} == a.spec(3)["drawn"]


def test_wilson_interval_against_published_values():
    # Newcombe (1998), Stat. Med. 17:857, Table I: 81/263 -> 0.2553-0.3662; 0/10 -> 0-0.2775
    lo, hi = wilson(81, 263)
    assert abs(lo - 0.2553) < 1e-4 and abs(hi - 0.3662) < 1e-4
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and abs(hi - 0.2775) < 1e-4


# -- determinism, scale-out ---------------------------------------------------------

def test_same_results_on_1_and_2_workers(tmp_path):
    s1 = run_campaign(small_plan(), tmp_path / "w1", workers=1, progress=False, figures=False)
    run_campaign(small_plan(), tmp_path / "w2", workers=2, progress=False, figures=True)
    assert csv_text(tmp_path / "w1") == csv_text(tmp_path / "w2")
    assert s1["campaign"]["stored"] == 12 and s1["campaign"]["errors"] == 0
    rows = csv_text(tmp_path / "w1").splitlines()
    assert len(rows) == 13 and rows[0].startswith("flight,seed,scenario,rotor,status,success,m,Ixx,Izz")
    assert (tmp_path / "w2" / "figures" / "success_vs_quantities_outer.svg").exists()
    # the world draws: flights of different draws differ in their outcome
    col = rows[0].split(",").index("final_position_error_m")
    assert len({r.split(",")[col] for r in rows[1:]}) > 1


def test_dask_local_cluster_gives_the_same_results(tmp_path):
    from dask.distributed import LocalCluster
    run_campaign(small_plan(), tmp_path / "local", workers=2, progress=False, figures=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        run_campaign(small_plan(), tmp_path / "dask", scheduler=cl.scheduler_address, progress=False,
                     figures=False)
    assert csv_text(tmp_path / "local") == csv_text(tmp_path / "dask")


# -- storage: resume after kill -9 ----------------------------------------------------

def _stored(db):
    if not db.exists():
        return {}
    try:
        with sqlite3.connect(db, timeout=10) as c:
            return dict(c.execute("SELECT flight, finished FROM flights"))
    except sqlite3.OperationalError:  # the file exists, its schema not yet (a busy machine)
        return {}


def test_resume_after_kill_9(tmp_path):
    out = tmp_path / "killed"
    args = [PY, "-m", "rotorloss.campaign", "--scenario", "failure", "--failed-rotor", "1,2", "--n", "60",
            "--dispersions", "tolerance10", "--duration", "6", "--seed", "3", "--workers", "1",
            "--quiet", "--no-figures", "--out", str(out)]
    err = tmp_path / "killed.err"   # the campaign's stderr, and its worker's after the kill
    with open(err, "w") as fh:
        proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=fh)
    db = out / "campaign.sqlite"
    deadline = time.monotonic() + 120
    while len(_stored(db)) < 10 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(1.5)   # the orphaned worker finds its pipe broken and ends, quietly
    assert "Traceback" not in err.read_text(), err.read_text()
    before = _stored(db)
    assert 10 <= len(before) < 120, "the campaign was not killed while running"
    assert not (out / "flights.csv").exists()
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    after = _stored(db)
    assert len(after) == 120
    assert all(after[k] == t for k, t in before.items())   # nothing flown twice
    # equal to an uninterrupted run
    plan = Plan(scenarios=["failure"], rotors=[1, 2], n=60, seed=3, duration=6.0,
                dispersions=dsp.load("tolerance10"))
    run_campaign(plan, tmp_path / "whole", workers=2, progress=False, figures=False)
    assert csv_text(out) == csv_text(tmp_path / "whole")
    # a second --resume with other options is refused; without --resume the directory is refused
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--n", "5", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "differ" in p.stderr and p.stderr.count("\n") == 1


# -- flights that raise, hang or crash their worker --------------------------------------

def faulty(spec):
    """A stand-in flight for the pool test (imported by the worker processes)."""
    mode = spec["mode"]
    if mode == "raise":
        raise ZeroDivisionError("bad draw")
    if mode == "hang":
        time.sleep(600)
    if mode == "slow":   # past a time limit of 1 s, not forever
        time.sleep(1.5)
    if mode == "crash":
        os.kill(os.getpid(), signal.SIGKILL)
    return {"status": "ok", "success": True, "metrics": {"x": float(spec["flight"])}}


def test_pool_records_raise_hang_and_crash_and_goes_on():
    modes = ["ok", "raise", "ok", "hang", "ok", "crash", "ok"]
    specs = [{"flight": i, "mode": m} for i, m in enumerate(modes)]
    got = {spec["flight"]: (row, err) for spec, row, err, _ in
           run_local(specs, workers=2, time_limit=3.0, fn="tests.test_campaign:faulty")}
    assert sorted(got) == list(range(len(modes)))
    for i, m in enumerate(modes):
        row, err = got[i]
        if m == "ok":
            assert row["metrics"]["x"] == i and err is None
        else:
            assert row is None
    assert "ZeroDivisionError: bad draw" in got[1][1]
    assert "timed out" in got[3][1]
    assert "worker process died (signal 9)" in got[5][1]


# -- replay -------------------------------------------------------------------------

def test_replay_equals_campaign_row_and_the_log_agrees(tmp_path):
    from rotorloss.campaign.flight import outcome
    from rotorloss.campaign.store import Store
    disp = dsp.parse({"scenario": {"t_fail": {"uniform": [1.0, 2.0]}, "detect_delay": {"uniform": [0.05, 0.15]},
                                   "speed": {"uniform": [0.5, 1.5]}}})
    plan = Plan(scenarios=["failure"], rotors=[2, 3], n=2, seed=5, duration=60.0, dispersions=disp)
    run_campaign(plan, tmp_path / "r", workers=2, progress=False, figures=False)
    with Store(tmp_path / "r") as st:
        rows = {f["flight"]: f for f in st.flights()}
    for k in (0, 3):
        spec, result = replay(tmp_path / "r", k)
        row = rows[k]
        got = outcome(spec, result)
        assert got["status"] == row["status"] and got["success"] == row["success"]
        assert got["metrics"] == row["result"]["metrics"]
        # independently, from the full log: final error and success criterion (failure: < 0.1 m)
        last = result.log[-1]
        err = np.linalg.norm([last[result.columns.index(c)] - t for c, t in zip("xyz", (0.0, 0.0, 2.0))])
        assert math.isclose(err, row["result"]["metrics"]["final_position_error_m"], rel_tol=1e-9, abs_tol=1e-12)
        assert row["success"] == (result.status == "ok" and err < 0.1)
        # the vehicle moves at the drawn speed at the failure (coasting healthy phase)
        t = result["t"]
        i = int(np.argmin(np.abs(t - spec["scenario_values"]["t_fail"])))
        speed = math.hypot(result["vx"][i], result["vy"][i])
        assert abs(speed - spec["drawn"]["speed"]) < 0.02 * spec["drawn"]["speed"]


def test_figures_survive_rates_of_exactly_zero_and_one(tmp_path):
    """Bins where every flight failed or every flight succeeded: the Wilson
    bars' lengths must not turn negative through rounding (a campaign once
    lost its figures that way)."""
    from rotorloss.campaign.figures import success_vs_quantities
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 0.03, 56)   # 8 bins of 7: wilson(0, 7) and wilson(7, 7) round past the rate
    rows = [{"drawn": {"tau_motor": float(v), "m": 0.5 + 0.01 * i % 3}, "success": bool(v < 0.02)}
            for i, v in enumerate(x)]
    success_vs_quantities(rows, ["tau_motor", "m"], "failure", tmp_path / "success")
    assert (tmp_path / "success.png").stat().st_size > 5_000


def test_wilson_interval_always_holds_the_rate():
    from rotorloss.campaign.analysis import wilson
    for n in range(1, 300):
        for m in range(n + 1):
            lo, hi = wilson(m, n)
            assert 0.0 <= lo <= m / n <= hi <= 1.0, (m, n, lo, hi)


def test_a_campaign_resumes_and_replays_only_in_its_own_world(tmp_path, capfd):
    """The plan stores the world's integration (the motor model, the longest
    default step); a campaign whose plan records none was flown before the
    motors were exact in time, in steps of 0.5 ms: it is not resumed (one
    line, exit 2), and its replay says the row may differ."""
    import json
    from rotorloss.campaign.store import Store
    plan = small_plan(n=1, rotors=[1])
    out = tmp_path / "c"
    run_campaign(plan, out, workers=1, progress=False, figures=False)
    with Store(out) as st:
        stored = st.plan_json()
    assert stored["world"] == {"motors": "exact", "max_step_s": 1e-3, "thrust_model": "design"}
    # the builds before 817e9e0 stored no thrust_model: their world seeded the
    # controller's thrust model with the true vehicle's hover; before dfdd0f6, no world
    for older, said in (({"motors": "exact", "max_step_s": 1e-3},
                         "another world (motors exact, RK4 steps of at most 1 ms, the controller's "
                         "thrust model started at the true vehicle's hover)"),
                        (None, "another world (motors staircase, RK4 steps of at most 0.5 ms")):
        if older is None:
            del stored["world"]
        else:
            stored["world"] = older
        with sqlite3.connect(out / "campaign.sqlite") as c:
            c.execute("UPDATE meta SET value = ? WHERE key = 'plan'", (json.dumps(stored),))
        p = subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures", "--out",
                            str(out)], cwd=ROOT, capture_output=True, text=True)
        assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
        assert said in p.stderr, p.stderr
        capfd.readouterr()
        replay(out, 0)
        assert "flown in another world" in capfd.readouterr().err


def test_a_campaign_resumes_and_replays_only_with_its_own_controller(tmp_path, capfd):
    """The plan stores what the named controller was (outer loop, healthy law,
    detector); a campaign flown by another build's controller of the same
    name is not resumed (one line, exit 2), and its replay says so."""
    import json
    from dataclasses import asdict
    from rotorloss.campaign.store import Store
    from rotorloss.outer_design import OuterLoopDesign
    plan = small_plan(n=1, rotors=[1])
    out = tmp_path / "c"
    run_campaign(plan, out, workers=1, progress=False, figures=False)
    with Store(out) as st:
        stored = st.plan_json()
    # what is stored is this build's controller, field by field (independently: asdict)
    assert stored["controller_designs"]["outer"] == json.loads(json.dumps(asdict(OuterLoopDesign())))
    stored["controller_designs"]["outer"]["w_xy"] = 0.25      # as an older build flew it
    with sqlite3.connect(out / "campaign.sqlite") as c:
        c.execute("UPDATE meta SET value = ? WHERE key = 'plan'", (json.dumps(stored),))
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert "another 'robust' controller" in p.stderr and "outer.w_xy" in p.stderr
    capfd.readouterr()
    replay(out, 0)
    assert "is not the one the campaign was flown with" in capfd.readouterr().err
    # unchanged: no note
    run_campaign(plan, tmp_path / "d", workers=1, progress=False, figures=False)
    replay(tmp_path / "d", 0)
    assert "note:" not in capfd.readouterr().err    # neither the controller's nor the world's


# -- what a campaign refuses before anything is written ------------------------------

def test_a_new_campaign_goes_only_into_a_new_or_empty_directory(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "flights.csv").write_text("precious\n")
    for out, message in ((mine, "is not empty"), ("", "must not be empty"), ("  ", "must not be empty")):
        with pytest.raises(CampaignError, match=message):
            run_campaign(small_plan(n=1), out, workers=1, progress=False, figures=False)
    assert [p.name for p in mine.iterdir()] == ["flights.csv"]
    assert (mine / "flights.csv").read_text() == "precious\n"
    empty = tmp_path / "empty"
    empty.mkdir()
    s = run_campaign(small_plan(n=1), empty, workers=1, progress=False, figures=False)
    assert s["campaign"]["stored"] == 2


@pytest.mark.parametrize("kw, message", [
    (dict(n=10 ** 12), "over the limit of 1,000,000"),
    (dict(n=1, grid=[("f_max", [3.0 + i * 1e-3 for i in range(1001)]),
                     ("rate_limit", [10.0 + i for i in range(1001)])]), "over the limit of 1,000,000"),
    (dict(duration=86400.5), "at most 86400 s"),
])
def test_a_campaign_beyond_its_bounds_is_refused_before_any_work(kw, message):
    with pytest.raises(CampaignError, match=message):
        small_plan(**kw)


def test_a_grid_of_too_many_values_is_refused():
    with pytest.raises(dsp.DispersionError, match="at most 10000 values"):
        dsp.parse_grid("f_max=3:6:10001")
    assert len(dsp.parse_grid("f_max=3:6:10000")[1]) == 10000


def test_a_grid_point_is_the_product_of_the_grid_in_order():
    grid = [("f_max", [3.0, 4.0, 5.0]), ("rate_limit", [10.0, 20.0]), ("tau_motor", [0.0, 0.01])]
    plan = Plan(scenarios=["outer"], rotors=[1], n=2, seed=1, duration=2.0, dispersions={}, grid=grid)
    import itertools
    points = list(itertools.product(*(v for _, v in grid)))
    assert plan.n_draws == 2 * len(points)
    assert [plan.grid_point(i) for i in range(len(points))] == points


BEYOND = [  # drawn values no single flight could take: refused, naming the first such flight
    ({"vehicle": {"m": {"uniform": [50.0, 1000.0]}}}, "true vehicle: vehicle parameter m"),
    ({"vehicle": {"m": {"rel_normal": 2.0}}}, "true vehicle: vehicle parameter m"),
    ({"vehicle": {"Izz": {"rel_uniform": 0.5}}}, "exceeds Ixx \\+ Iyy"),
    ({"vehicle": {"f_max": 0.001}}, "f_max"),
    ({"world": {"tau_motor": 5.0}}, "world.tau_motor = 5 is outside"),
    ({"world": {"latency_samples": {"uniform": [0, 100000]}}}, "world.latency_samples"),
    ({"scenario": {"dx": 1e300}}, "initial x = 1e\\+300 m is outside"),
    ({"scenario": {"dx": 20000.0}}, "initial x = 20000 m"),
    ({"scenario": {"dpsi": 1e9}}, "initial psi"),
    ({"scenario": {"speed": 1e6}}, "initial"),
    ({"scenario": {"detector": 7}}, "detector must be 0 or 1"),
]


@pytest.mark.parametrize("data, message", BEYOND)
def test_draws_beyond_a_flights_ranges_are_refused_before_anything_is_written(tmp_path, data, message):
    plan = Plan(scenarios=["failure"], rotors=[2], n=3, seed=5, duration=8.0, dispersions=dsp.parse(data))
    out = tmp_path / "c"
    with pytest.raises(CampaignError, match=message) as e:
        run_campaign(plan, out, workers=1, progress=False, figures=False)
    assert str(e.value).startswith("flight ") and "\n" not in str(e.value)
    assert not out.exists()


def test_the_presets_draw_only_flyable_flights():
    from rotorloss.campaign.checks import check_specs
    for name in ("tolerance10", "tolerance20", "cruise5", "manoeuvre10", "climb10"):
        plan = Plan(scenarios=["failure", "outer"], rotors=[1, 2, 3, 4], n=50, seed=7, duration=60.0,
                    dispersions=dsp.load(name)) if name.startswith("tol") else \
            Plan(scenarios=["failure"], rotors=[1, 3], n=50, seed=7, duration=60.0, dispersions=dsp.load(name))
        check_specs([plan.spec(k) for k in range(plan.n_flights)])


def test_a_damaged_or_foreign_database_is_refused_and_left_unchanged(tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "campaign.sqlite").write_bytes(b"garbage\n")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    with sqlite3.connect(foreign / "campaign.sqlite") as c:
        c.execute("CREATE TABLE mine (x)")
    wal = tmp_path / "foreign-wal"                # in WAL mode, which a read-only look would litter
    wal.mkdir()
    c = sqlite3.connect(wal / "campaign.sqlite")
    c.execute("PRAGMA journal_mode=WAL")
    c.execute("CREATE TABLE mine (x)")
    c.commit()
    c.close()
    before = {d: (d / "campaign.sqlite").read_bytes() for d in (bad, foreign, wal)}
    for d, message in ((bad, "not a campaign database"), (foreign, "holds no campaign plan"),
                       (wal, "holds no campaign plan")):
        with pytest.raises(ValueError, match=message):
            run_campaign(None, d, resume=True, progress=False, figures=False)
        with pytest.raises(ValueError, match=message):
            replay(d, 0)
        assert (d / "campaign.sqlite").read_bytes() == before[d]
        assert [p.name for p in d.iterdir()] == ["campaign.sqlite"]


def test_a_campaign_being_flown_is_locked_against_a_second_process(tmp_path):
    from rotorloss.campaign.runner import open_campaign
    out = tmp_path / "c"
    store, _ = open_campaign(small_plan(n=1), out)
    try:
        with pytest.raises(ValueError, match="being flown by another process"):
            open_campaign(None, out, resume=True)
    finally:
        store.close()
    store, _ = open_campaign(None, out, resume=True)   # free again once the first is closed
    store.close()


def test_a_new_campaign_that_stores_no_flight_leaves_nothing_behind(tmp_path, monkeypatch):
    from rotorloss.campaign import runner

    def unreachable(*a, **k):
        raise OSError("Timed out trying to connect to tcp://127.0.0.1:1 after 30 s")
        yield
    monkeypatch.setattr(runner, "run_local", unreachable)
    out = tmp_path / "deep" / "er" / "c"
    with pytest.raises(OSError, match="Timed out"):
        run_campaign(small_plan(n=1), out, workers=1, progress=False, figures=False)
    assert not (tmp_path / "deep").exists()   # nor the parents it made
    kept = tmp_path / "kept"   # a directory the user made is kept (empty), not removed
    kept.mkdir()
    with pytest.raises(OSError):
        run_campaign(small_plan(n=1), kept, workers=1, progress=False, figures=False)
    assert kept.is_dir() and not any(kept.iterdir())


def test_resume_compares_only_the_options_given(tmp_path):
    out = tmp_path / "c"
    run_campaign(small_plan(n=1), out, workers=1, progress=False, figures=False)

    def resume(*opts):
        return subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures",
                               "--out", str(out), *opts], cwd=ROOT, capture_output=True, text=True)
    for opts in ((), ("--seed", "11"), ("--n", "1", "--scenario", "outer", "--failed-rotor", "1,2"),
                 ("--duration", "2")):
        p = resume(*opts)
        assert p.returncode == 0, (opts, p.stderr)
    p = resume("--seed", "12")
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    # named as the options a user types, with both values
    assert p.stderr.rstrip().endswith("differ from the stored campaign in --seed (stored 11, given 12)")
    p = resume("--seed", "11", "--duration", "3")
    assert p.returncode == 2 and p.stderr.rstrip().endswith("in --duration (stored 2.0, given 3.0)")
    v = out.parent / "kr.toml"
    v.write_text('extends = "paper"\nname = "paper"\nkr = 0.0061\n')
    p = resume("--vehicle", str(v))
    assert p.returncode == 2 and p.stderr.rstrip().endswith("in --vehicle (kr)"), p.stderr
    p = resume("--vehicle", str(v), "--detector")
    assert p.returncode == 2 and p.stderr.rstrip().endswith("in --detector, --vehicle (kr)"), p.stderr


def test_a_new_campaigns_directory_is_checked_before_its_flights(tmp_path):
    """A non-empty --out is refused first (before the plan's flights are drawn
    and checked, which at a million flights takes minutes)."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("x")
    plan = Plan(scenarios=["failure"], rotors=[2], n=3, seed=5, duration=8.0,
                dispersions=dsp.parse({"world": {"tau_motor": 5.0}}))   # flights that would be refused
    with pytest.raises(CampaignError, match="is not empty"):
        run_campaign(plan, mine, workers=1, progress=False, figures=False)


def test_resume_with_the_stored_dispersions_needs_no_detector_option(tmp_path):
    out = tmp_path / "c"
    plan = Plan(scenarios=["failure"], rotors=[1], n=1, seed=3, duration=8.0,
                dispersions={**dsp.load("ideal"),
                             "detector": dsp.Dispersion("scenario", "detector", "constant", (1,))})
    run_campaign(plan, out, workers=1, progress=False, figures=False)

    def resume(*opts):
        return subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures",
                               "--out", str(out), *opts], cwd=ROOT, capture_output=True, text=True)
    for opts in (("--dispersions", "ideal"), ("--dispersions", "ideal", "--detector"), ("--detector",)):
        p = resume(*opts)
        assert p.returncode == 0, (opts, p.stderr)
    p = resume("--dispersions", "tolerance10")
    assert p.returncode == 2 and "dispersions" in p.stderr and "detector" not in p.stderr, p.stderr
    # a failure campaign flown without the detector: --detector is the difference, named as typed
    plain = tmp_path / "plain"
    run_campaign(dataclasses.replace(plan, dispersions=dsp.load("ideal")), plain, workers=1, progress=False,
                 figures=False)
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures", "--out", str(plain),
                        "--detector"], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.rstrip().endswith("in --detector"), p.stderr


def test_a_campaign_database_damaged_inside_or_with_a_bad_plan_is_refused_unchanged(tmp_path):
    good = tmp_path / "good"
    run_campaign(small_plan(n=2), good, workers=1, progress=False, figures=False)
    import shutil
    damaged = tmp_path / "damaged"
    shutil.copytree(good, damaged)
    db = damaged / "campaign.sqlite"
    data = bytearray(db.read_bytes())
    at = data.find(b'"true_vehicle"')             # a stored row's text: SQLite's structure intact
    assert at > 0
    data[at:at + 40] = b"\xa5" * 40
    db.write_bytes(bytes(data))
    broken = tmp_path / "broken"                  # the flights table's root page: its structure
    shutil.copytree(good, broken)
    with sqlite3.connect(broken / "campaign.sqlite") as c:
        root = c.execute("SELECT rootpage FROM sqlite_master WHERE name = 'flights'").fetchone()[0]
        page = c.execute("PRAGMA page_size").fetchone()[0]
    data = bytearray((broken / "campaign.sqlite").read_bytes())
    data[(root - 1) * page:(root - 1) * page + 12] = b"\xff" * 12
    (broken / "campaign.sqlite").write_bytes(bytes(data))
    badplan = tmp_path / "badplan"
    shutil.copytree(good, badplan)
    with sqlite3.connect(badplan / "campaign.sqlite") as c:
        c.execute("UPDATE meta SET value = '{}' WHERE key = 'plan'")
    for d in (damaged, broken, badplan):
        before = (d / "campaign.sqlite").read_bytes()
        names = sorted(p.name for p in d.iterdir())   # (a WAL database: no -wal, -shm once closed)
        for call in (lambda: run_campaign(None, d, resume=True, progress=False, figures=False),
                     lambda: replay(d, 0)):
            with pytest.raises(ValueError, match="damaged|not a campaign database|no usable campaign plan"):
                call()
        assert (d / "campaign.sqlite").read_bytes() == before
        assert sorted(p.name for p in d.iterdir()) == names   # the look left no -wal or -shm beside it


def _files(d):
    """Every file's bytes; the -shm (SQLite's shared index, which any reader
    of a WAL database may rewrite, never data) by its presence only."""
    return {p.name: b"" if p.name.endswith("-shm") else p.read_bytes()
            for p in sorted(Path(d).iterdir()) if p.is_file()}


def test_a_refused_resume_or_a_replay_writes_nothing(tmp_path):
    """A --resume whose options differ is refused before anything is written,
    and a replay only reads: the database is neither converted to WAL nor
    checkpointed, and no -wal or -shm appears, in rollback-journal mode, in
    WAL mode, for a campaign killed mid-flight (flights in its -wal), and
    for its database and -wal copied without the -shm (read from a copy)."""
    import shutil
    good = tmp_path / "good"
    run_campaign(small_plan(n=2), good, workers=1, progress=False, figures=False)
    journal = tmp_path / "journal"                 # another program switched it to rollback mode
    shutil.copytree(good, journal)
    with sqlite3.connect(journal / "campaign.sqlite") as c:
        c.execute("PRAGMA journal_mode=DELETE")
    killed = tmp_path / "killed"                   # a writer still holding it: -wal with flights, -shm
    shutil.copytree(good, killed)
    c = _writer_deleting_flight_3(killed / "campaign.sqlite")
    frozen = tmp_path / "frozen"
    frozen.mkdir()
    for p in killed.iterdir():
        if p.is_file():
            shutil.copy2(p, frozen / p.name)
    c.close()
    assert {"campaign.sqlite-wal", "campaign.sqlite-shm"} <= set(_files(frozen))
    copied = tmp_path / "copied"                   # its database and -wal copied, not the -shm
    copied.mkdir()
    for name in ("campaign.sqlite", "campaign.sqlite-wal"):
        shutil.copy2(frozen / name, copied / name)
    for d in (good, journal, frozen, copied):
        before = _files(d)
        with pytest.raises(ValueError, match=r"the options differ from the stored campaign in --seed \(stored"):
            run_campaign(None, d, resume=True, progress=False, figures=False, overrides={"seed": 8})
        assert _files(d) == before, d.name
        replay(d, 0)
        assert _files(d) == before, d.name
    # the killed campaign's -wal was read, not skipped: flight 3 is missing and resumed
    from rotorloss.campaign.store import Store
    for d in (frozen, copied):
        before = _files(d)
        with Store(d, readonly=True) as st:
            assert sorted(st.done()) == [0, 1, 2]
        assert _files(d) == before, d.name
        run_campaign(None, d, resume=True, progress=False, figures=False)
        assert csv_text(d) == csv_text(good)


def _writer_deleting_flight_3(db):
    """A writer holding ``db`` open, flight 3 deleted in its -wal (not checkpointed)."""
    c = sqlite3.connect(db)
    c.execute("PRAGMA wal_autocheckpoint=0")
    c.execute("DELETE FROM flights WHERE flight = 3")
    c.commit()
    return c


def _copied_campaign(tmp_path):
    """A campaign of flights 0-3 whose -wal deletes flight 3, its database and
    -wal copied without the -shm."""
    import shutil
    good = tmp_path / "good"
    run_campaign(small_plan(n=2), good, workers=1, progress=False, figures=False)
    c = _writer_deleting_flight_3(good / "campaign.sqlite")
    copied = tmp_path / "copied"
    copied.mkdir()
    for name in ("campaign.sqlite", "campaign.sqlite-wal"):
        shutil.copy2(good / name, copied / name)
    c.close()
    return copied


@pytest.mark.parametrize("writer", ["opens and checkpoints", "opens and closes"])
def test_a_look_whose_copy_a_writer_tears_reads_the_database_again(tmp_path, monkeypatch, writer):
    """A writer that opens the database between the look's copies of it and
    of its -wal (and checkpoints, or closes, which removes the -wal) would
    tear the copy: the look sees the files change and reads them again, in
    place once the writer's -shm is there, and gets every stored flight."""
    import glob
    import shutil
    import tempfile
    from rotorloss.campaign.store import _Look
    d = _copied_campaign(tmp_path)
    real_copy, writers = shutil.copyfile, []

    def copyfile(src, dst, *a, **kw):
        out = real_copy(src, dst, *a, **kw)
        if not writers and str(src).endswith("campaign.sqlite"):
            w = sqlite3.connect(d / "campaign.sqlite")
            w.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            writers.append(w)
            if writer == "opens and closes":
                w.close()
        return out
    monkeypatch.setattr(shutil, "copyfile", copyfile)
    look = _Look(d / "campaign.sqlite")
    try:
        assert sorted(r[0] for r in look.db.execute("SELECT flight FROM flights")) == [0, 1, 2]
    finally:
        look.close()
        writers[0].close()
    assert writers and not glob.glob(f"{tempfile.gettempdir()}/rotorloss-look-*")


def test_a_resume_compares_numbers_as_values_not_as_flights(tmp_path):
    """A duration one ulp longer flies the same controller samples, but is
    another value than the stored one: refused, both named (docs/guarantees.md)."""
    import math
    d = tmp_path / "c"
    run_campaign(small_plan(n=1, rotors=[1]), d, workers=1, progress=False, figures=False)
    longer = math.nextafter(2.0, 3.0)
    with pytest.raises(ValueError, match=r"in --duration \(stored 2\.0, given 2\.0000000000000004\)"):
        run_campaign(None, d, resume=True, progress=False, figures=False, overrides={"duration": longer})
    run_campaign(None, d, resume=True, progress=False, figures=False, overrides={"duration": 2.0})


def test_the_look_at_a_linked_database_leaves_nothing_beside_its_target(tmp_path):
    other = tmp_path / "elsewhere"
    other.mkdir()
    c = sqlite3.connect(other / "theirs.sqlite")
    c.execute("PRAGMA journal_mode=WAL")
    c.execute("CREATE TABLE mine (x)")
    c.commit()
    c.close()
    d = tmp_path / "c"
    d.mkdir()
    (d / "campaign.sqlite").symlink_to(other / "theirs.sqlite")
    before = _files(other)
    with pytest.raises(ValueError, match="holds no campaign plan"):
        run_campaign(None, d, resume=True, progress=False, figures=False)
    assert _files(other) == before and sorted(p.name for p in d.iterdir()) == ["campaign.sqlite"]


def test_a_design_vehicle_without_its_scheduled_designs_is_refused_before_any_flight(tmp_path):
    """kr = 0.9 N m s is a vehicle, but its design at 0.85 times the hover spin
    (kr / 0.85 > 1 N m s) is not: the campaign is refused in one line before
    it writes anything, not flown into rows of errors."""
    v = tmp_path / "kr.toml"
    v.write_text('extends = "paper"\nkr = 0.9\n')
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--vehicle", str(v), "--scenario", "outer",
                        "--failed-rotor", "1", "--n", "1", "--duration", "0.01", "--quiet", "--no-figures",
                        "--out", str(tmp_path / "c")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert "kr = 0.9 N m s leaves no fault-tolerant design at 0.85 times its hover spin" in p.stderr
    assert not (tmp_path / "c").exists()


def test_a_campaign_with_a_thrust_floor_warns_once_in_one_line(tmp_path):
    v = tmp_path / "floor.toml"
    v.write_text('extends = "paper"\nf_min = 0.01\n')
    p = subprocess.run([PY, "-m", "rotorloss.campaign", "--vehicle", str(v), "--scenario", "outer",
                        "--failed-rotor", "1", "--n", "2", "--duration", "0.01", "--workers", "2", "--quiet",
                        "--no-figures", "--out", str(tmp_path / "c")], capture_output=True, text=True,
                       cwd=ROOT, timeout=180)
    assert p.returncode == 0, p.stderr
    assert p.stderr.splitlines() == [p.stderr.strip()], p.stderr     # one line: no worker's own
    assert p.stderr.startswith("rotorloss: warning: f_min = 0.01 N > 0: ")


def test_ctrl_c_to_the_process_group_is_one_line(tmp_path):
    """A terminal's Ctrl-C reaches every process of the group: the campaign's
    process answers with one line (exit 130), its workers say nothing (they
    ignore SIGINT), and the stored flights stay (--resume finishes them)."""
    out = tmp_path / "c"
    args = [PY, "-m", "rotorloss.campaign", "--scenario", "failure", "--failed-rotor", "1", "--n", "40",
            "--duration", "6", "--workers", "2", "--quiet", "--no-figures", "--out", str(out)]

    def own_group_with_default_sigint():
        os.setpgid(0, 0)
        signal.signal(signal.SIGINT, signal.SIG_DFL)   # (a background job may start with it ignored)
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=own_group_with_default_sigint)
    db = out / "campaign.sqlite"
    deadline = time.monotonic() + 120
    while len(_stored(db)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["rotorloss: interrupted (SIGINT)"], err
    assert 3 <= len(_stored(db)) < 40


def _unprivileged():
    """A command prefix that runs without root's power to write anywhere
    (setpriv drops the capabilities), or [] for a user who has none."""
    import shutil
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    prefix = [setpriv, "--bounding-set=-all", "--inh-caps=-all"] if setpriv else []
    if not prefix or subprocess.run([*prefix, "true"], capture_output=True).returncode != 0:
        pytest.skip("root without a working setpriv: cannot make a directory unwritable to this process")
    return prefix


def test_a_resume_that_cannot_write_is_refused_before_any_flight(tmp_path):
    """A campaign in a directory this process cannot write (here: mode 555):
    its --resume is refused in one line before a flight is flown, the files
    left as they were."""
    out = tmp_path / "c"
    run_campaign(small_plan(n=3), out, workers=1, progress=False, figures=False)
    c = sqlite3.connect(out / "campaign.sqlite")
    c.execute("DELETE FROM flights WHERE flight >= 2")   # flights left to fly
    c.commit()
    c.close()
    before = _files(out)
    out.chmod(0o555)
    try:
        p = subprocess.run([*_unprivileged(), PY, "-m", "rotorloss.campaign", "--resume", "--quiet", "--no-figures",
                            "--workers", "1", "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                           timeout=120)
    finally:
        out.chmod(0o755)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [p.stderr.strip()] and "cannot write in" in p.stderr, p.stderr
    assert _files(out) == before


def test_a_replay_never_writes_over_its_campaign(tmp_path, capsys):
    """``simulate --replay D --flight K --out D --force`` (or --out a directory
    that holds D) once replaced the campaign with the replay's two files."""
    from rotorloss.cli import main
    d = tmp_path / "holder" / "c"
    run_campaign(small_plan(n=1), d, workers=1, progress=False, figures=False)
    before = _files(d)
    for out in (d, d.parent):
        code = main(["simulate", "--replay", str(d), "--flight", "0", "--no-plots", "--out", str(out), "--force"])
        err = capsys.readouterr().err
        assert code == 2 and "is or holds the campaign it replays" in err, err
        assert _files(d) == before
    code = main(["simulate", "--replay", str(d), "--flight", "0", "--no-plots", "--out", str(tmp_path / "r")])
    assert code in (0, 3) and (tmp_path / "r" / "trajectory.csv").is_file()


def test_outputs_a_killed_writer_left_are_removed_by_the_next(tmp_path):
    """A process killed while it wrote the outputs leaves its staging
    directory in DIR; the next writer of the campaign (here a --resume,
    which holds the campaign's lock) removes it and leaves none of its own."""
    d = tmp_path / "c"
    run_campaign(small_plan(), d, progress=False, figures=False)
    stale = d / ".outputs-killed"
    stale.mkdir()
    (stale / "flights.csv").write_text("half a file")
    before = csv_text(d)
    run_campaign(None, d, resume=True, progress=False, figures=False)
    assert not any(p.name.startswith(".outputs-") for p in d.iterdir())
    assert csv_text(d) == before


@pytest.mark.parametrize("scenario", ["failure", "outer", "inner", "healthy"])
def test_every_histogram_names_a_metric_its_flights_have(scenario):
    """The metric histograms draw what a campaign flight of the scenario
    returns (a name it does not return was a panel silently missing)."""
    from rotorloss.campaign.flight import fly
    from rotorloss.campaign.outputs import FIGURE_METRICS
    p = Plan(scenarios=[scenario], rotors=[1], n=1, seed=7, duration=12.0, dispersions=dsp.load("tolerance10"))
    metrics = fly(p.spec(0))["metrics"]
    assert [m for m in FIGURE_METRICS[scenario] if m not in metrics] == []


def test_the_campaign_help_names_every_preset(capsys):
    from rotorloss import cli
    from rotorloss.campaign.dispersions import PRESET_DIR
    with pytest.raises(SystemExit):
        cli.main(["campaign", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for f in PRESET_DIR.glob("*.toml"):
        assert f.stem in text


def test_a_campaign_where_nothing_tells_the_outcomes_apart_says_so(capsys):
    from rotorloss.campaign.cli import _print
    zero = [{"quantity": q, "mutual_information_bits": 0.0} for q in ("IR", "Ixx", "Izz")]
    summary = {"campaign": {"stored": 4, "flights": 4, "errors": 0},
               "success": {"failure": {"1": {"rate": 1.0, "n": 4, "wilson95": [0.5, 1.0]}}},
               "ranking": {"failure": zero}}
    _print(summary, "DIR")
    out = capsys.readouterr().out
    assert "nothing measurable" in out and "IR (0.000 bit)" not in out
    summary["ranking"]["failure"] = [{"quantity": "m", "mutual_information_bits": 0.057}] + zero
    _print(summary, "DIR")
    out = capsys.readouterr().out
    assert "matters most: m (0.057 bit)\n" in out and "IR (" not in out


def test_mutual_information_against_its_closed_forms():
    """The ranking's measure, against values worked out by hand: an outcome
    that the quantity decides (1 bit, less the Miller-Madow bias of 10 bins
    and 2 outcomes over n flights, 9 / (2 n ln 2)), one the quantity cannot
    tell apart (every bin half and half: 0), and one outcome only (0 and 0,
    not the rounding of log2(1): it once ranked 3e-16 bit as "matters most",
    with 2.0 of the outcome's entropy)."""
    import math
    from rotorloss.campaign.analysis import mutual_information, rank_quantities
    n = 1000
    x = np.arange(n, dtype=float)
    decided = (x >= n / 2).astype(int)
    mi, hs = mutual_information(x, decided)
    assert hs == pytest.approx(1.0, abs=1e-12)
    assert mi == pytest.approx(1.0 - 9 / (2 * n * math.log(2)), abs=1e-12)
    alternating = (np.arange(n) % 2).astype(int)        # 50 of each outcome in every bin of 100
    assert mutual_information(x, alternating) == (0.0, pytest.approx(1.0, abs=1e-12))
    assert mutual_information(x, np.ones(n, dtype=int)) == (0.0, 0.0)
    rows = [{"success": bool(d), "drawn": {"a": float(i % 7), "b": float(i)}} for i, d in enumerate(decided)]
    ranked = rank_quantities(rows, ["a", "b"])
    assert [e["quantity"] for e in ranked] == ["b", "a"]
    assert all(0.0 <= e["fraction_of_outcome_entropy"] <= 1.0 for e in ranked)
    same = [{"success": True, "drawn": r["drawn"]} for r in rows]
    assert all(e["mutual_information_bits"] == 0.0 and e["fraction_of_outcome_entropy"] == 0.0
               for e in rank_quantities(same, ["a", "b"]))


def test_a_grid_campaign_maps_its_points_and_draws_the_sizing_rule(tmp_path):
    """Every grid point's cell counts its own flights (checked against
    flights.csv), and a grid over f_max carries the rule 2 f_max >= m g of
    the design vehicle (0.5 kg: 2.4525 N) into summary.json and its map."""
    import csv as _csv
    grid = [("f_max", [3.0, 5.0]), ("rate_limit", [30.0, 50.0])]
    plan = small_plan(rotors=[1], n=2, grid=grid)
    d = tmp_path / "g"
    summary = run_campaign(plan, d, progress=False, figures=True)
    rows = list(_csv.DictReader((d / "flights.csv").open()))
    cells = summary["grid"]["outer"]
    assert len(cells) == 4
    for c in cells:
        mine = [r for r in rows if float(r["f_max"]) == c["point"]["f_max"]
                and float(r["rate_limit"]) == c["point"]["rate_limit"]]
        assert c["n"] == len(mine) == 2
        assert c["successes"] == sum(int(r["success"]) for r in mine)
    assert summary["grid_rule"]["f_max_hover_N"] == pytest.approx(0.5 * 9.81 / 2, rel=1e-12)
    assert (d / "figures" / "feasibility_outer.png").stat().st_size > 0


def test_a_campaign_stored_before_the_idle_option_refusals_is_resumed_and_replayed(tmp_path):
    """The grid and --detector refusals judge new campaigns only: a stored
    plan with --detector and no failure scenario (as older builds stored
    them) is read, resumed and replayed."""
    from rotorloss.campaign.runner import open_campaign
    plan = small_plan(n=1, dispersions={**dsp.parse(SMALL),
                                        "detector": dsp.Dispersion("scenario", "detector", "constant", (1,))})
    with pytest.raises(CampaignError, match="--detector applies to the failure scenario only"):
        run_campaign(plan, tmp_path / "new", progress=False, figures=False)
    out = tmp_path / "old"
    store, _ = open_campaign(plan, out)   # (stored as before the refusal)
    store.close()
    run_campaign(None, out, resume=True, progress=False, figures=False)
    p = subprocess.run([PY, "-m", "rotorloss.cli", "simulate", "--replay", str(out), "--flight", "0",
                        "--no-plots", "--out", str(tmp_path / "replay")], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
