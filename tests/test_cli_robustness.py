"""The command line against hostile-but-fair input.

Contract (docs/guarantees.md): exit 0 or 3 with complete outputs; exit 2 with
exactly one stderr line and nothing written; 130/143 on SIGINT/SIGTERM with
one line and nothing left behind; never a traceback.  Most cases run
in-process (`main(argv)`); subprocesses only where exit codes, signals, pipes
or environment variables need a process of their own.
"""
import inspect
import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from rotorloss import cli, outputs
from rotorloss.cli import main
from rotorloss.limits import (LOG_COLUMNS_BOUND, MAX_LOG_BYTES, MAX_RK4_STEPS, TILT_LIMIT, LimitError,
                              flight_budget)

SIM = ["simulate", "--failed-rotor", "2"]
QUICK = ["--duration", "0.05", "--no-plots"]
_counter = itertools.count()


def run(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def leftovers(parent):
    """Temporary names the staging leaves if it fails to clean up."""
    return sorted(p.name for p in parent.iterdir() if ".partial-" in p.name or ".old-" in p.name
                  or p.name.endswith(".tmp"))


def assert_refused(code, err, out_dir, message=None):
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("rotorloss: error: "), err
    assert "Traceback" not in err
    if message is not None:
        assert message in lines[0], lines[0]
    assert not out_dir.exists()
    assert leftovers(out_dir.parent) == []


def assert_complete(code, out_dir, plots=False):
    assert code in (0, 3)
    assert sorted(p.name for p in out_dir.iterdir())[:2] == ["summary.json", "trajectory.csv"] or plots
    summary = json.loads((out_dir / "summary.json").read_text())
    rows = np.loadtxt(out_dir / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert rows.shape[0] >= 1 and np.all(np.isfinite(rows))
    assert summary["status"] == ("ok" if code == 0 else summary["status"])
    assert leftovers(out_dir.parent) == []
    return summary


# -- every documented refusal ----------------------------------------------------

FORTY_ZEROS = "1" + "0" * 400
REFUSED = [
    # tilt beyond the loss-of-control limit, refused before flying
    (SIM + ["--initial", "phi=1.5"], "tilt limit 1.2 rad"),
    (SIM + ["--initial", "theta=-1.2"], "tilt limit 1.2 rad"),
    (SIM + ["--scenario", "failure", "--initial", '{"phi": 1.3}'], "tilt limit"),
    # booleans, strings and non-finite values are not numbers
    (SIM + ["--initial", '{"phi": true}'], "phi must be a number"),
    (SIM + ["--initial", "[true, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"], "phi must be a number"),
    (SIM + ["--initial", '{"phi": "0.1"}'], "must be numbers"),
    (SIM + ["--initial", '{"phi": NaN}'], "phi must be a finite number"),
    (SIM + ["--initial", '{"phi": 1e400}'], "phi must be a finite number"),
    (SIM + ["--initial", '{"x": ' + FORTY_ZEROS + "}"], "x is out of range"),
    (SIM + ["--initial", "phi=nan"], "phi must be a finite number"),
    (SIM + ["--initial", "phi=-inf"], "phi must be a finite number"),
    (SIM + ["--initial", "p=true"], "must be numbers"),
    (SIM + ["--initial", '{"phi": [1]}'], "phi must be a number"),
    (SIM + ["--initial", "x=1,x=2"], "x is given twice"),
    (SIM + ["--initial", "z=-1"], "below ground"),
    (SIM + ["--initial", "vx=1e3"], "vx = 1000 m/s is outside its range"),
    (SIM + ["--initial", "r=500"], "outside its range"),
    (SIM + ["--initial", ""], "--initial must not be empty"),
    (SIM + ["--initial", ","], "key=value pairs"),
    (SIM + ["--initial", "[" * 3000 + "]" * 3000], "not valid JSON"),
    (SIM + ["--initial", '"phi"'], "key=value pairs"),
    (SIM + ["--initial", "{}"], "names no state"),
    (SIM + ["--initial", "x" * 20000], "characters long"),
    # targets
    (SIM + ["--scenario", "outer", "--target", ""], "--target must not be empty"),
    (SIM + ["--scenario", "outer", "--target", "nan,0,1"], "finite"),
    (SIM + ["--scenario", "outer", "--target", "1e5,0,1"], "outside its range"),
    (SIM + ["--scenario", "outer", "--target", "0,0,-1"], "below ground"),
    (SIM + ["--scenario", "outer", "--target", "0,0,0"], "on the ground"),
    (SIM + ["--scenario", "outer", "--initial", "z=0"], "starts on the ground"),
    (SIM + ["--scenario", "failure", "--initial", "z=0"], "starts on the ground"),
    (SIM + ["--scenario", "outer", "--target", "1,2,3,4"], "three numbers"),
    (SIM + ["--scenario", "outer", "--target", "true,0,1"], "X,Y,Z"),
    (SIM + ["--target", "-1,0,1"], "--target needs --scenario outer"),
    # durations: huge, non-finite, not a number, too short, too long for the caps
    (SIM + ["--duration", "1e6"], "--duration must be within (0, 86400] s"),
    (SIM + ["--duration", "1e308"], "--duration must be within"),
    (SIM + ["--duration", FORTY_ZEROS], "--duration must be a finite number"),
    (SIM + ["--duration", "nan"], "finite"),
    (SIM + ["--duration", "inf"], "finite"),
    (SIM + ["--duration", "-inf"], "finite"),
    (SIM + ["--duration", "true"], "--duration must be a number"),
    (SIM + ["--duration", ""], "--duration must be a number"),
    (SIM + ["--duration", "1e-4"], "shorter than one controller period"),
    (SIM + ["--duration", "10000"], "over the 2 GiB cap"),
    (SIM + ["--duration", "3000", "--step", "1e-6"], "RK4 steps, over the 2e+09 cap"),
    # steps and rates
    (SIM + ["--step", "2.3283064359965952e-13"], "--step must be within [1e-07, 0.01] s"),
    (SIM + ["--step", "3e-4"], "not a whole number"),
    (SIM + ["--step", "0.005"], "longer than the controller period"),
    (SIM + ["--rate", "1e6"], "--rate must be within"),
    (SIM + ["--rate", "0.5"], "--rate must be within"),
    (SIM + ["--rate", "-1000"], "--rate must be positive"),
    (SIM + ["--crossover", "1e5"], "--crossover must be within"),
    # options that do not apply
    (SIM + ["--scenario", "outer", "--crossover", "20"], "--crossover belongs to --loop full"),
    (SIM + ["--scenario", "failure", "--crossover", "20"], "--crossover belongs to --loop full"),
    (SIM + ["--scenario", "inner", "--crossover", "20"], "--crossover belongs to --loop full"),
    (SIM + ["--scenario", "outer", "--loop", "full"], "--loop full belongs to --scenario inner"),
    (SIM + ["--scenario", "failure", "--fail-at", "1", "--detect-delay", "0.1", "--replay", "x"], "--replay DIR and --flight K go together"),
    (SIM + ["--scenario", "outer", "--detect-delay", "0.1"], "belong to --scenario failure"),
    (SIM + ["--scenario", "failure", "--fail-at", "1e9"], "--fail-at must be within"),
    (SIM + ["--scenario", "failure", "--detect-delay", "100"], "--detect-delay must be within"),
    (["design", "--failed-rotor", "2", "--loop", "parked", "--crossover", "20"], "--crossover belongs to --loop full"),
    # empty strings never mean "default"
    (SIM + ["--vehicle", ""], "--vehicle must not be empty"),
    (SIM + ["--true-vehicle", " "], "--true-vehicle must not be empty"),
    (["design", "--failed-rotor", "2", "--vehicle", ""], "--vehicle must not be empty"),
    (["info", "--failed-rotor", "2", "--vehicle", ""], "--vehicle must not be empty"),
    # negative values parse as values and meet their real check
    (SIM + ["--f-min", "-1e-3"], "f_min = -0.001 N is outside its physical range"),
    (SIM + ["--f-max", "nan"], "finite"),
    (SIM + ["--rate-limit", "1e9"], "rate_limit = 1e+09 N/s is outside"),
    (SIM + ["--precision", "half"], "invalid choice"),
    (SIM + ["--tar", "1,2,3"], "unrecognized arguments"),   # no abbreviations
    (SIM + ["--vehicle", "missing.toml"], "not found"),
    (SIM + ["--true-vehicle", "missing.toml"], "not found"),
    (["info", "--failed-rotor", "5"], "failed rotor must be 1, 2, 3 or 4"),
    (["info", "--failed-rotor", "1" * 5000], "failed rotor must be 1, 2, 3 or 4"),
    (["info", "--failed-rotor", " "], "failed rotor must be 1, 2, 3 or 4"),
    (["info"], "required"),
    # a flight is whole controller periods: a duration between two is refused, not rounded
    (SIM + ["--duration", "0.0505"], "--duration 0.0505 s is 50.5 controller periods of 0.001 s; it must be a "
                                     "whole number of them, e.g. 0.05 or 0.051 s"),
    (SIM + ["--duration", "0.0051", "--rate", "600"], "e.g. 0.005 or 0.006666666666666667 s"),
    (SIM + ["--scenario", "failure", "--duration", "2.0004", "--fail-at", "2.0003"], "2.0004 s is 2000.4"),
    (["campaign", "--duration", "10.0005"], "must be a whole number of them, e.g. 10 or 10.001 s"),
    # the campaign's numbers and names as simulate's: ASCII, never an empty "default"
    (["campaign", "--n", "\uff11"], "--n must be a whole number"),
    (["campaign", "--seed", "1_0"], "--seed must be a whole number"),
    (["campaign", "--n", "2.0"], "--n must be a whole number"),
    (["campaign", "--duration", "1_0"], "--duration must be a number"),
    (["campaign", "--vehicle", ""], "--vehicle must not be empty"),
    (["campaign", "--dispersions", " "], "--dispersions must not be empty"),
    (["campaign", "--failed-rotor", "\uff11"], "--failed-rotor must be 1, 2, 3, 4 or all"),
    (["campaign", "--grid", "tau_motor=0:0.01:2_0"], "expected LO:HI:N"),
    (["campaign", "--grid", "tau_motor=0:1_0e-3:2"], "expected LO:HI:N"),
    (["campaign", "--seed", "-1"], "--seed must be >= 0, got -1"),
    # a grid over what a scenario does not fly, and the detector where no rotor fails mid-flight
    (["campaign", "--scenario", "failure,outer", "--grid", "t_fail=1:2:2"],
     "--grid t_fail: the outer scenario flies no t_fail"),
    (["campaign", "--scenario", "outer", "--grid", "speed=0:3:2"], "--grid speed: the outer scenario flies no speed"),
    (["campaign", "--scenario", "outer", "--detector"], "--detector applies to the failure scenario only"),
    (["campaign", "--scenario", "healthy,inner", "--detector"], "--detector applies to the failure scenario only"),
    (SIM + ["--replay", "somewhere", "--flight", "1_0"], "--flight must be a whole number"),
    # an unknown option is named, even when a required one is missing too
    (["info", "--failed"], "unrecognized arguments: --failed"),
    (["info", "--failed-rotor", "2", "surplus"], "unrecognized arguments: surplus"),
    (["--bogus", "info"], "unrecognized arguments: --bogus"),        # before the subcommand too
    # an option given twice is refused in every command, not won by the last one
    (["info", "--failed-rotor", "1", "--failed-rotor", "2"], "--failed-rotor is given twice"),
    (["design", "--failed-rotor", "1", "--rate", "500", "--rate", "1000"], "--rate is given twice"),
    (["export", "--precision", "double", "--precision", "float"], "--precision is given twice"),
    (["campaign", "--failed-rotor", "1", "--failed-rotor", "2"], "--failed-rotor is given twice"),
    (["--bogus", "campaign"], "unrecognized arguments: --bogus"),
    (["campaign", "--wor", "3"], "unrecognized arguments: --wor 3"),   # no abbreviations anywhere
    (["export", "--rate", "-5"], "--rate must be within [1, 100000] Hz"),      # the other commands, wired in too
    (["export", "--rate", "1_000"], "--rate must be a number, got '1_000'"),    # export's numbers as everyone's
    (["export", "--vehicle", ""], "--vehicle must not be empty"),
    (["campaign", "--n", "0"], "--n must be >= 1"),
    ([], "required"),
]


@pytest.mark.parametrize("argv,message", REFUSED, ids=[" ".join(a[3:] or a)[:60] for a, _ in REFUSED])
def test_refused_in_one_line_nothing_written(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    extra = [] if argv[:1] in (["info"], []) else ["--out", str(out)]
    code, _, err = run(argv + extra, capsys)
    assert_refused(code, err, out, message)


def test_out_empty_string_is_refused(tmp_path, capsys):
    code, _, err = run(SIM + QUICK + ["--out", ""], capsys)
    assert_refused(code, err, tmp_path / "never", "--out must not be empty")


@pytest.mark.parametrize("body,message", [
    ('extends = "paper"\nm = ' + FORTY_ZEROS + "\n", "m = 1000"),
    ('extends = "paper"\nm = 1e300\n', "physical range"),
    ('extends = "paper"\nkr = 1e-300\n', "physical range"),
    ('extends = "paper"\nIR = true\n', "IR must be a number"),
    ('extends = "paper"\nb = nan\n', "b must be a finite number"),
])
@pytest.mark.parametrize("command", ["info", "design", "simulate"])
def test_bad_vehicle_files(tmp_path, capsys, body, message, command):
    f = tmp_path / "v.toml"
    f.write_text(body)
    out = tmp_path / "never"
    extra = [] if command == "info" else ["--out", str(out)]
    for option in ("--vehicle", "--true-vehicle") if command == "simulate" else ("--vehicle",):
        code, _, err = run([command, "--failed-rotor", "2", option, str(f)] + extra, capsys)
        assert_refused(code, err, out, message)


def test_tilt_limit_is_the_simulators():
    from rotorloss.simulator import Simulator
    assert inspect.signature(Simulator).parameters["tilt_limit"].default == TILT_LIMIT


def test_log_column_bound_holds():
    from rotorloss.simulator import LOG_COLUMNS
    assert len(LOG_COLUMNS) <= LOG_COLUMNS_BOUND


def test_flight_budget_by_hand():
    b = flight_budget(60.0, 1000.0, 5e-4)          # a 60 s flight at 0.5 ms steps
    assert (b.samples, b.steps_per_sample, b.rk4_steps) == (60_000, 2, 120_000)
    assert b.log_bytes == 60_001 * 40 * 8
    b.check()
    big = flight_budget(7000.0, 1000.0, 5e-4)      # 7e6 samples * 320 B = 2.09 GiB
    with pytest.raises(LimitError, match="2 GiB cap"):
        big.check()
    big.check(allow_large=True, physical_memory=64 << 30)
    with pytest.raises(LimitError, match="half of this machine's memory"):
        big.check(allow_large=True, physical_memory=2 << 30)
    assert flight_budget(3000.0, 1000.0, 1e-6).rk4_steps == 3_000_000_000 > MAX_RK4_STEPS
    assert 6_700_000 * 40 * 8 < MAX_LOG_BYTES < 6_800_000 * 40 * 8


def test_allow_large_lifts_the_cap_not_the_simulators_hard_limits(tmp_path, capsys):
    from rotorloss import simulator
    from rotorloss.limits import MAX_STEPS_PER_SAMPLE
    assert MAX_STEPS_PER_SAMPLE <= simulator.MAX_STEPS_PER_SAMPLE
    assert MAX_RK4_STEPS <= simulator.MAX_RK4_STEPS and MAX_LOG_BYTES <= simulator.MAX_LOG_BYTES
    out = tmp_path / "never"
    # 10000 s at 1 kHz: 1e7 samples, 2.3 GiB of log even at the actual 31 columns
    code, _, err = run(SIM + ["--duration", "10000", "--allow-large", "--out", str(out)], capsys)
    assert_refused(code, err, out, "GiB")


# -- argument syntax ---------------------------------------------------------------

def test_negative_coordinates_parse(tmp_path, capsys):
    out = tmp_path / "o"
    code, stdout, err = run(SIM + ["--scenario", "outer", "--target", "-1,0,1", "--initial",
                                   "x=-1,vx=-0.5"] + QUICK + ["--out", str(out)], capsys)
    s = assert_complete(code, out)
    assert s["target"] == [-1.0, 0.0, 1.0]
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert rows[0, 7] == -1.0 and rows[0, 10] == -0.5


def test_negative_number_list_for_initial(tmp_path, capsys):
    out = tmp_path / "o"
    state = "[-0.1, 0.05, 0, 0, 0, 2, -1, -2, 3, 0, 0, 0]"
    code, _, err = run(SIM + ["--scenario", "outer", "--initial", state, "--target=-2,-1,0.5"] + QUICK
                       + ["--out", str(out)], capsys)
    s = assert_complete(code, out)
    assert s["target"] == [-2.0, -1.0, 0.5]
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows[0, 1:3], [-0.1, 0.05])


def test_join_negative_values_only_joins_values():
    from rotorloss.cliargs import join_negative_values
    opts = {"--target", "--out"}
    assert join_negative_values(["--target", "-1,0,1"], opts) == ["--target=-1,0,1"]
    assert join_negative_values(["--out", "--force"], opts) == ["--out", "--force"]
    assert join_negative_values(["--target", "-.5,0,1"], opts) == ["--target=-.5,0,1"]
    assert join_negative_values(["--", "--target", "-1"], opts) == ["--", "--target", "-1"]


# -- outputs: all or nothing ----------------------------------------------------------

def test_existing_non_empty_out_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    code, _, err = run(SIM + QUICK + ["--out", str(out)], capsys)
    assert code == 2 and "not empty (pass --force" in err and len(err.splitlines()) == 1
    assert sorted(os.listdir(out)) == ["mine.txt"]


def test_force_replaces_out_whole(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "old.txt").write_text("old")
    code, _, err = run(SIM + QUICK + ["--out", str(out), "--force"], capsys)
    assert_complete(code, out)
    assert sorted(os.listdir(out)) == ["summary.json", "trajectory.csv"]


def test_empty_out_dir_is_used_and_parents_are_made(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert_complete(run(SIM + QUICK + ["--out", str(tmp_path / "empty")], capsys)[0], tmp_path / "empty")
    deep = tmp_path / "a" / "b" / "c"
    assert_complete(run(SIM + QUICK + ["--out", str(deep)], capsys)[0], deep)


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = run(SIM + QUICK + ["--out", str(f)], capsys)
    assert code == 2 and "is not a directory" in err and f.read_text() == "x"


def test_out_below_a_file_is_refused_before_flying(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = run(SIM + QUICK + ["--out", str(f / "sub" / "o")], capsys)
    assert code == 2 and "cannot create anything in" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("exc,code", [(RuntimeError("disk on fire"), 1), (OSError(28, "No space left"), 2),
                                      (KeyboardInterrupt(), 130), (cli.Terminated(), 143)])
@pytest.mark.parametrize("existing", [False, True])
def test_failure_while_writing_leaves_out_untouched(tmp_path, capsys, monkeypatch, exc, code, existing):
    out = tmp_path / "deep" / "o"
    if existing:
        out.mkdir(parents=True)
        (out / "old.txt").write_text("old")

    def boom(*a, **k):
        raise exc
    monkeypatch.setattr(outputs, "plot_thrusts", boom)
    got, _, err = run(SIM + ["--duration", "0.05", "--out", str(out), "--force"], capsys)
    assert got == code
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    if existing:
        assert sorted(os.listdir(out)) == ["old.txt"] and (out / "old.txt").read_text() == "old"
        assert leftovers(out.parent) == []
    else:
        assert not (tmp_path / "deep").exists()   # the parent it made is gone too


def test_atomic_file_write_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "f.json"
    target.write_text("old")
    with pytest.raises(TypeError):
        outputs.write_json({"x": object()}, target)
    with pytest.raises(RuntimeError, match="non-finite"):   # a bug upstream, not bad input
        outputs.write_json({"x": [1.0, float("nan")]}, target)
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["f.json"]


def test_design_report_without_a_crossing_writes_null_not_nan(tmp_path, capsys):
    """At a 1 rad/s target the achieved crossovers and margins are what they
    are; whatever does not exist (no 0 dB crossing) is null in design.json."""
    out = tmp_path / "d"
    for c in ("1", "1000"):
        code, stdout, err = run(["design", "--failed-rotor", "2", "--crossover", c, "--rate", "100000",
                                 "--out", str(out), "--force"], capsys)
        assert code == 0, err
        rep = json.loads((out / "design.json").read_text())     # strict JSON: no NaN token
        assert rep["crossover_target"] == float(c)
    assert outputs.finite_or_none({"a": [1.0, float("nan")], "b": float("inf"), "c": "x"}) == \
        {"a": [1.0, None], "b": None, "c": "x"}


def test_plot_envelope_keeps_every_extreme():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1000, 1_000_003)
    y = np.sin(t) + 0.01 * rng.standard_normal(t.size)
    y[123_457] = 7.0        # a one-sample spike
    y[876_543] = -9.0
    tt, yy = outputs._envelope(t, y, n_max=20_000)
    assert len(yy) <= 20_000 + 3 and np.all(np.diff(tt) > 0)
    assert yy.max() == 7.0 and yy.min() == -9.0
    assert tt[0] == t[0] and tt[-1] == t[-1]
    # within each bin the envelope holds the bin's min and max: compare to a direct reduction
    k = -(-2 * t.size // 20_000)
    nb = t.size // k
    blocks = y[:nb * k].reshape(nb, k)
    assert np.isin(blocks.max(axis=1), yy).all() and np.isin(blocks.min(axis=1), yy).all()


# -- wiring of the world options ----------------------------------------------------------

def _traj(path):
    return np.loadtxt(path / "trajectory.csv", delimiter=",", skiprows=1)


def test_true_vehicle_flies_the_plant_and_is_named(tmp_path, capsys):
    heavy = tmp_path / "heavier.toml"
    heavy.write_text('name = "heavier"\nextends = "paper"\nm = 0.6\n')
    a, b = tmp_path / "a", tmp_path / "b"
    args = SIM + ["--duration", "0.5", "--no-plots"]
    assert_complete(run(args + ["--out", str(a)], capsys)[0], a)
    code, stdout, _ = run(args + ["--true-vehicle", str(heavy), "--out", str(b)], capsys)
    s = assert_complete(code, b)
    assert s["design_vehicle"]["name"] == "paper" and s["true_vehicle"]["name"] == "heavier"
    assert "plant flies 'heavier'" in stdout
    za, zb = _traj(a)[:, 9], _traj(b)[:, 9]
    # the same thrust holds 0.5 kg up and lets 0.6 kg sink: the heavier plant ends lower
    assert zb[-1] < za[-1] - 1e-3


def test_precision_float_flies_the_float_controller(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    args = SIM + ["--duration", "0.5", "--no-plots"]
    assert_complete(run(args + ["--out", str(a)], capsys)[0], a)
    s = assert_complete(run(args + ["--precision", "float", "--out", str(b)], capsys)[0], b)
    assert s["precision"] == "float"
    ta, tb = _traj(a), _traj(b)
    assert ta.shape == tb.shape and not np.array_equal(ta, tb)
    np.testing.assert_allclose(ta[:, 1:3], tb[:, 1:3], atol=1e-3)   # same flight to float precision


# -- processes: environment, pipes, signals ---------------------------------------------------

def rotorloss_process(*args, env=None, **kw):
    """The CLI as a child process, with SIGINT at its default even when this
    suite runs as a background job without job control (which starts it with
    SIGINT ignored, and the CLI rightly keeps an ignored SIGINT ignored: the
    signal tests would then fly to the end).  A handler set here becomes the
    default in the child at exec; an ignored disposition would be inherited."""
    ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    if ignored:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "rotorloss.cli", *args], env={**os.environ, **(env or {})},
                                stderr=subprocess.PIPE, text=True, **kw)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("env,message", [
    ({"ROTORLOSS_CC": "/bin/false"}, "compil"),
    ({"ROTORLOSS_GENERATED_DIR": "/nonexistent/generated"}, "no generated control laws"),
])
def test_generated_code_problems_are_one_line(tmp_path, env, message):
    env = {**env, "ROTORLOSS_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "never"
    p = rotorloss_process(*SIM, *QUICK, "--out", str(out), env=env, stdout=subprocess.PIPE, cwd=tmp_path)
    _, err = p.communicate(timeout=120)
    assert_refused(p.returncode, err, out, message)


def test_closed_stdout_is_quiet_not_bad_input(tmp_path):
    p = rotorloss_process("info", "--failed-rotor", "2", stdout=subprocess.PIPE, cwd=tmp_path)
    p.stdout.close()                       # the reader is gone before the first line
    err = p.stderr.read()
    p.wait(timeout=120)
    assert p.returncode == 141 and err == ""


def test_head_of_info_through_a_shell_pipe(tmp_path):
    cmd = f"'{sys.executable}' -m rotorloss.cli info --failed-rotor 2 | head -1"
    p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, cwd=tmp_path)
    assert p.stdout == "vehicle 'paper'\n" and p.stderr == ""
    assert p.returncode in (0, 141)        # 0 when info finished before head closed the pipe


@pytest.mark.parametrize("sig,code,word", [(signal.SIGINT, 130, "interrupted"),
                                           (signal.SIGTERM, 143, "terminated")])
def test_signal_stops_a_long_flight_quickly_leaving_nothing(tmp_path, sig, code, word):
    from rotorloss.native import flight_library
    flight_library("double")   # compiled (cached) before: the signal must land in the flight itself
    out = tmp_path / "o"
    p = rotorloss_process(*SIM, "--duration", "600", "--step", "1e-5", "--no-plots", "--out", str(out),
                          stdout=subprocess.PIPE, cwd=tmp_path)
    time.sleep(4.0)                        # start-up and design take ~2 s; the flight ~70 s
    assert p.poll() is None, p.stderr.read()
    t0 = time.monotonic()
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    elapsed = time.monotonic() - t0
    assert p.returncode == code, err
    assert err.strip().splitlines() == [f"rotorloss: {word} ({sig.name})"]
    assert elapsed < 0.5, f"took {elapsed:.2f} s to stop"
    assert not out.exists() and os.listdir(tmp_path) == []


@pytest.mark.parametrize("sig,delay", [(signal.SIGTERM, 2.0), (signal.SIGINT, 4.0), (signal.SIGTERM, 6.0)])
def test_signal_at_any_stage_leaves_all_or_nothing(tmp_path, sig, delay):
    """Design, flight, summary, figures (the outer flight with plots takes ~4-8 s):
    wherever the signal lands, the command stops within 0.5 s and --out is
    complete or absent, with no temporary names beside it."""
    out = tmp_path / "o"
    p = rotorloss_process(*SIM, "--scenario", "outer", "--out", str(out), stdout=subprocess.PIPE, cwd=tmp_path)
    time.sleep(delay)
    t0 = time.monotonic()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    elapsed = time.monotonic() - t0
    assert "Traceback" not in err
    if p.returncode == 0:          # it had finished
        assert (out / "overview.png").is_file() and (out / "summary.json").is_file()
    else:
        assert p.returncode == 128 + sig and len(err.strip().splitlines()) == 1, err
        assert elapsed < 0.5, f"took {elapsed:.2f} s to stop"
        assert not out.exists()
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("argv", [["--"], ["simulate", "--"], ["campaign", "--"], ["info", "--", "--failed-rotor", "2"]])
def test_a_double_dash_is_refused_in_one_line(argv, capsys, tmp_path):
    """No command takes positional arguments: a ``--`` is refused as an
    unrecognized argument (docs/guarantees.md), not read as the end of the options."""
    code, out, err = run(argv, capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("rotorloss: error: ") and "--" in err


def _catches(pid, sig):
    """Whether process ``pid`` has a handler for ``sig`` (its SigCgt mask)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def _numpy_loaded(pid):
    try:
        with open(f"/proc/{pid}/maps") as f:
            return "_multiarray_umath" in f.read()
    except OSError:
        return True


# the three ways in: the console script's own lines, python -m rotorloss.cli, python -m rotorloss.campaign
ENTRIES = {"console script": ["-c", "import sys; from rotorloss._start import main; sys.exit(main())"],
           "-m rotorloss.cli": ["-m", "rotorloss.cli"],
           "-m rotorloss.campaign": ["-m", "rotorloss.campaign"]}


def test_the_console_script_enters_through_the_early_handlers():
    """The installed ``rotorloss`` is rotorloss._start:main (pyproject.toml), which the
    test below runs by its own lines."""
    from importlib.metadata import entry_points
    scripts = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert scripts.get("rotorloss") == "rotorloss._start:main"
    import tomllib
    with open(os.path.join(os.path.dirname(__file__), "..", "pyproject.toml"), "rb") as f:
        assert tomllib.load(f)["project"]["scripts"]["rotorloss"] == "rotorloss._start:main"


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc for the child's handlers")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("entry", list(ENTRIES))
def test_a_signal_during_the_imports_gets_the_same_line(tmp_path, entry, sig):
    """From the moment the program first catches SIGTERM, which is before
    numpy loads (the imports of the command line take 0.2-0.3 s), a SIGINT
    or SIGTERM gives the exit code and the one line it gives later, not
    Python's KeyboardInterrupt traceback or a silent death by the signal."""
    args = ENTRIES[entry] + (["--n", "4"] if "campaign" in entry else ["simulate", "--failed-rotor", "2"])
    ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    if ignored:   # (see rotorloss_process)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        p = subprocess.Popen([sys.executable, *args, "--out", str(tmp_path / "o")], cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        if ignored:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    deadline = time.monotonic() + 30
    while p.poll() is None and time.monotonic() < deadline:
        p.send_signal(signal.SIGSTOP)   # looked at while it stands still: its handlers, then its maps
        time.sleep(0.0005)
        if _catches(p.pid, signal.SIGTERM):
            break
        p.send_signal(signal.SIGCONT)
        time.sleep(0.0002)
    early = not _numpy_loaded(p.pid)
    p.send_signal(sig)
    p.send_signal(signal.SIGCONT)
    _, err = p.communicate(timeout=60)
    assert early, "the first handler came only after numpy had loaded"
    line = "interrupted (SIGINT)" if sig == signal.SIGINT else "terminated (SIGTERM)"
    assert (p.returncode, err) == (128 + sig, f"rotorloss: {line}\n")
    assert not (tmp_path / "o").exists() and leftovers(tmp_path) == []


# -- properties ----------------------------------------------------------------------------

_junk = st.sampled_from(["", " ", "nan", "-nan", "inf", "-inf", "1e400", "-1e400", "true", "false", "None",
                         "0x10", "1_000", "--", "-1,0,1", "1,2,3", "[]", "{}", "1e-320", "\n", "1" * 400])
_numbers = st.one_of(
    _junk,
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**400, max_value=10**400).map(str),
    st.text(max_size=15),
)


def _is_long_flight(text):
    try:
        return float(text) > 0.1
    except ValueError:
        return False


def _mostly(valid, junk=_numbers):
    """Valid three times in four: most examples get past the first check."""
    return st.integers(0, 3).flatmap(lambda i: junk if i == 0 else valid)


def _fmt(strategy):
    return strategy.map(repr)


_state_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                          st.integers(min_value=-10**400, max_value=10**400), st.text(max_size=5),
                          st.floats(min_value=-1.5, max_value=1.5), st.none())
_valid_initial = st.fixed_dictionaries({}, optional={
    "phi": st.floats(-1.1, 1.1), "theta": st.floats(-1.1, 1.1), "z": st.floats(0, 10),
    "x": st.floats(-10, 10), "r": st.floats(-5, 5)}).filter(bool)
_initial = _mostly(
    st.one_of(_valid_initial.map(json.dumps),
              _valid_initial.map(lambda d: ",".join(f"{k}={v!r}" for k, v in d.items()))),
    st.one_of(
        _numbers,
        st.dictionaries(st.sampled_from(["phi", "theta", "z", "x", "r", "vx", "bogus"]), _state_values,
                        max_size=3).map(json.dumps),
        st.lists(_state_values, min_size=11, max_size=13).map(json.dumps),
        st.dictionaries(st.sampled_from(["phi", "theta", "z", "x", "psi"]), _numbers, min_size=1, max_size=3)
          .map(lambda d: ",".join(f"{k}={v}" for k, v in d.items()))))
_target = _mostly(st.tuples(*[st.floats(-20, 20)] * 2, st.floats(0, 20)).map(lambda v: ",".join(map(repr, v))),
                  st.one_of(_numbers, st.lists(_numbers, min_size=2, max_size=4).map(",".join)))
_OPTION_VALUES = {
    "--step": _mostly(st.sampled_from(["5e-4", "1e-3", "2.5e-4", "1e-4", "3e-4"])),
    "--rate": _mostly(st.sampled_from(["1000", "500", "2000", "400"])),
    "--f-min": _mostly(_fmt(st.floats(0, 1))),
    "--f-max": _mostly(_fmt(st.floats(3, 10))),
    "--rate-limit": _mostly(_fmt(st.floats(10, 100))),
    "--crossover": _mostly(_fmt(st.floats(5, 60))),
    "--fail-at": _mostly(_fmt(st.floats(0, 0.02))),
    "--detect-delay": _mostly(_fmt(st.floats(0, 0.02))),
    "--initial": _initial,
    "--target": _target,
}


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rotor=_mostly(st.sampled_from(["1", "2", "3", "4"])),
       scenario=st.sampled_from(["inner", "outer", "failure"]),
       # whole periods of every --rate drawn (1, 2, 0.5, 2.5 ms: 10 ms steps), or anything
       duration=_mostly(st.integers(3, 10).map(lambda n: repr(n / 100)),
                        _numbers.filter(lambda s: not _is_long_flight(s))),
       extra=st.lists(st.sampled_from(sorted(_OPTION_VALUES)).flatmap(
           lambda k: st.tuples(st.just(k), _OPTION_VALUES[k])), max_size=3, unique_by=lambda kv: kv[0]))
def test_property_simulate_arguments(tmp_path, capsys, rotor, scenario, duration, extra):
    out = tmp_path / f"o{next(_counter)}"
    argv = ["simulate", "--failed-rotor", rotor, "--scenario", scenario, "--duration", duration,
            "--no-plots", "--out", str(out)] + [x for kv in extra for x in kv]
    code, _, err = run(argv, capsys)
    event(f"exit {code}" + (f": {err.split(':')[2][:25]}" if code == 2 and err.count(":") >= 2 else ""))
    assert "Traceback" not in err
    if code == 2:
        assert_refused(code, err, out)
    else:
        assert code in (0, 3), (code, err)
        assert_complete(code, out)


_toml_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**400, max_value=10**400).map(str),
    st.booleans().map(lambda b: str(b).lower()),
    st.text(max_size=8).map(json.dumps),
    st.floats(min_value=1e-6, max_value=10).map(repr),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(entries=st.dictionaries(st.sampled_from(["m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b",
                                                "f_max", "f_min", "rate_limit", "name", "mass"]),
                               _toml_values, max_size=4),
       junk=st.text(max_size=10), command=st.sampled_from(["info", "simulate"]))
def test_property_vehicle_files(tmp_path, capsys, entries, junk, command):
    f = tmp_path / f"v{next(_counter)}.toml"
    f.write_text('extends = "paper"\n' + "".join(f"{k} = {v}\n" for k, v in entries.items())
                 + (f"# {junk}" if "\n" not in junk and "\r" not in junk else junk))
    out = tmp_path / f"o{next(_counter)}"
    argv = [command, "--failed-rotor", "3", "--vehicle", str(f)]
    argv += [] if command == "info" else ["--duration", "0.05", "--no-plots", "--out", str(out)]
    code, stdout, err = run(argv, capsys)
    event(f"exit {code}")
    assert "Traceback" not in err
    if code == 2:
        assert_refused(code, err, out)
    elif command == "info":
        assert code == 0 and stdout.startswith("vehicle ")
    else:
        assert_complete(code, out)


@pytest.mark.parametrize("kr,m", [(0.9, 0.5), (1.2e-4, 0.5), (3e-4, 1.0)])
def test_vehicle_beyond_the_schedule_is_refused_in_its_own_terms(tmp_path, capsys, kr, m):
    """A kr whose scheduled fault-tolerant designs (kr / rho) are no vehicle is
    refused naming the kr the user wrote and the range that fits, not a
    design vehicle's kr the user never wrote."""
    f = tmp_path / "v.toml"
    f.write_text(f'extends = "paper"\nkr = {kr!r}\nm = {m!r}\n')
    out = tmp_path / "never"
    code, _, err = run(SIM + QUICK + ["--vehicle", str(f), "--out", str(out)], capsys)
    assert_refused(code, err, out, f"kr = {kr:g} N m s leaves no fault-tolerant design")
    lo, hi = map(float, re.search(r"a kr within \[([^,]+), ([^\]]+)\] N m s fits them all", err).groups())
    # the range is the one the designs accept: its ends fit, just past them does not
    from rotorloss.design import scheduled_vehicles
    from rotorloss.outer_design import OuterLoopDesign
    from rotorloss.vehicle import Vehicle, VehicleError
    sched = OuterLoopDesign().schedule

    # docs/guarantees.md: the paper's vehicle takes 1.884e-4 <= kr <= 0.85 N m s; by hand, the
    # spin bound at the top ratio, m g d 1.6 / 100 rad/s, and the range's top times the bottom one
    assert lo == pytest.approx(m * 9.81 * 0.0024 * 1.6 / 100.0, rel=1e-3) and hi == pytest.approx(0.85)
    design = Vehicle.paper(m=m)

    def fits_on(k):
        try:
            scheduled_vehicles(design.replace(kr=k), sched)
            return True
        except VehicleError:
            return False
    # the ends as the message writes them fit (rounded inward); just past them does not
    assert fits_on(lo) and fits_on(hi), (lo, hi)
    assert not fits_on(lo * (1 - 1e-3)) and not fits_on(hi * (1 + 1e-3)), (lo, hi)


def test_thrust_floor_above_zero_is_flown_with_one_warning(tmp_path, capsys):
    """0 < f_min: flown (a floor the vehicle can hover on), with one warning
    line that the fault-tolerant law parks the opposite rotor at 0 N; f_min = 0
    (the default) says nothing."""
    out = tmp_path / "floor"
    code, _, err = run(SIM + QUICK + ["--f-min", "0.01", "--out", str(out)], capsys)
    assert_complete(code, out)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotorloss: warning: f_min = 0.01 N > 0: "), err
    assert "l f_min = 0.00255 N m" in lines[0]          # l = 0.255 m (Table 1) times 0.01 N
    out0 = tmp_path / "no-floor"
    code, _, err = run(SIM + QUICK + ["--out", str(out0)], capsys)
    assert_complete(code, out0) and err == ""
    # a floor on the flown vehicle alone (the controller's model has none) is said too, naming it
    f = tmp_path / "floor.toml"
    f.write_text('extends = "paper"\nf_min = 0.02\n')
    out1 = tmp_path / "true-floor"
    code, _, err = run(SIM + QUICK + ["--true-vehicle", str(f), "--out", str(out1)], capsys)
    assert_complete(code, out1)
    assert err.strip().splitlines() == [err.strip()] and "f_min = 0.02 N (the true vehicle) > 0" in err, err
    # and a refusal stays one line: no warning ahead of it
    out2 = tmp_path / "never"
    code, _, err = run(SIM + ["--f-min", "0.01", "--duration", "0.0505", "--out", str(out2)], capsys)
    assert_refused(code, err, out2, "controller periods")


@pytest.mark.parametrize("argv,message", [
    (SIM + ["--rate", "5"], "controller rate 5 Hz is slower than 10x the crossover (10 rad/s needs >= 16 Hz)"),
    (SIM + ["--scenario", "inner", "--loop", "full", "--crossover", "40", "--rate", "60"], "(40 rad/s needs >= 63.7 Hz)"),
    (["design", "--failed-rotor", "1", "--rate", "30"], "(30 rad/s needs >= 47.8 Hz)"),
    (["design", "--failed-rotor", "1", "--loop", "parked", "--rate", "15.9"], "(10 rad/s needs >= 16 Hz)"),
    (["export", "--rate", "15"], "(10 rad/s needs >= 16 Hz)"),
    # the outer loop's own rule: the weight's estimate (weight_time 0.25 s) needs >= 2 Hz
    (SIM + ["--scenario", "inner", "--loop", "full", "--crossover", "1", "--rate", "1.6", "--duration", "5"],
     "too slow for the weight's estimate: its weight_time (0.25 s) must be at least half a sample"),
])
def test_rate_below_ten_crossovers_is_refused_before_any_design(tmp_path, capsys, monkeypatch, argv, message):
    """The rate rule (2 pi rate >= 10 crossover; 10 rad/s for the parked-rotor
    loop: 2 pi 15.9 = 99.9 < 100, 2 pi 16 = 100.5) is checked before the
    seconds of design work: no design function is reached.  The rate the
    message names is rounded up, so that it passes."""
    import rotorloss.design
    import rotorloss.inner_design

    def reached(*a, **k):
        raise AssertionError("design work before the rate check")
    for mod, name in ((rotorloss.design, "build_design"), (rotorloss.inner_design, "design_inner_loop"),
                      (rotorloss.inner_design, "design_parked_rotor_loop")):
        monkeypatch.setattr(mod, name, reached)
    out = tmp_path / "never"
    code, _, err = run(argv + ["--out", str(out)], capsys)
    assert_refused(code, err, out, message)


@pytest.mark.parametrize("crossover", [10.0, 30.0, 40.0, 1000.0])
def test_the_rate_the_rule_names_passes_it(crossover):
    """The refusal names a rate (rounded up to 0.1 Hz) that passes the rule;
    0.1 Hz less does not (2 pi rate >= 10 crossover)."""
    from rotorloss.defaults import check_rate
    with pytest.raises(ValueError) as e:
        check_rate(1.0, crossover)
    need = float(re.search(r"needs >= ([0-9.]+) Hz", str(e.value)).group(1))
    check_rate(need, crossover)
    assert 2 * math.pi * need >= 10 * crossover > 2 * math.pi * (need - 0.1)
    with pytest.raises(ValueError):
        check_rate(need - 0.1, crossover)


@pytest.mark.parametrize("error", [ValueError("Invalid bounding box"), RuntimeError("a library's own")])
def test_an_error_the_signal_caused_is_reported_as_the_signal(monkeypatch, capsys, error):
    """A signal's exception that lands inside a library can come out as the
    library's own error (matplotlib's "Invalid bounding box" from a draw
    interrupted by SIGINT, seen once in CI): the command reports the signal
    alone, in one line, with its exit code, not the error as well."""
    import argparse
    from rotorloss import cli

    def interrupted(args):
        cli._SignalState.code = cli.EXIT_SIGINT   # what the handler records as it raises
        raise error

    parser = argparse.ArgumentParser()
    parser.set_defaults(func=interrupted)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    assert cli.main([]) == cli.EXIT_SIGINT
    assert capsys.readouterr().err.strip().splitlines() == ["rotorloss: interrupted (SIGINT)"]
    cli._SignalState.code = None
