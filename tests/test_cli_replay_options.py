"""`simulate --replay DIR --flight K` refuses every option that would change
the flight (it flies the stored flight as it was), and `--initial` refuses a
state given twice in its JSON form as in its key=value form.

Contract (docs/guarantees.md): bad input is exit 2, exactly one line
`rotorloss: error: ...` on stderr, no traceback, `--out` untouched; an option
that does not apply is refused rather than ignored.
"""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from rotorloss.defaults import DEFAULT_RATE
from test_cli_robustness import QUICK, SIM, assert_refused, leftovers, rotorloss_process, run

REPLAY_PREFIX = "rotorloss: error: --replay flies the stored flight as it was: "


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A stored campaign of one 3 s failure flight (rotor 2, ideal world): about a second."""
    out = tmp_path_factory.mktemp("replay") / "campaign"
    p = subprocess.run([sys.executable, "-m", "rotorloss.cli", "campaign", "--failed-rotor", "2", "--n", "1",
                        "--duration", "3", "--dispersions", "ideal", "--no-figures", "--quiet",
                        "--workers", "1", "--out", str(out)],
                       capture_output=True, text=True, cwd=out.parent, timeout=300)
    assert p.returncode == 0, p.stderr
    with open(out / "flights.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1 and rows[0]["flight"] == "0"
    return out, rows[0]


@pytest.fixture(scope="module")
def world_file(tmp_path_factory):
    """A valid world file: refused with --replay for not applying, not for being bad."""
    path = tmp_path_factory.mktemp("world") / "noisy.toml"
    path.write_text("tau_motor = 0.02\nnoise_attitude = 0.001\nseed = 3\n")
    return path


def replay_args(campaign):
    return ["simulate", "--replay", str(campaign[0]), "--flight", "0"]


def refused_options(err):
    """The option names of the replay's refusal line, in its order."""
    line = err.strip()
    assert line.startswith(REPLAY_PREFIX), err
    names = line[len(REPLAY_PREFIX):]
    for tail in (" does not apply", " do not apply"):
        if names.endswith(tail):
            return names[:-len(tail)].split(", "), tail
    raise AssertionError(f"no 'do(es) not apply' in {line!r}")


# Every flight-defining option of `simulate`, with values that parse (several
# equal to the default: given, not defaulted, is what is refused; the vehicle
# files need not exist, they are never read).
WORLD = object()   # stands for the world file
FLIGHT_OPTIONS = [
    ["--failed-rotor", "1"],
    ["--failed-rotor", "2"],                 # the stored flight's own rotor: still refused
    ["--failed-rotor", "all"],
    ["--scenario", "failure"],
    ["--scenario", "inner"],                 # the default
    ["--loop", "parked"],                    # the default
    ["--loop", "full"],
    ["--world", WORLD],
    ["--target", "1,2,3"],
    ["--target", "-1,0,1"],                  # a negative value joined to its option
    ["--initial", "x=1"],
    ["--initial", '{"z": 3}'],
    ["--fail-at", "1"],
    ["--detect-delay", "0.1"],
    ["--duration", "5"],
    ["--duration", "60"],                    # the default
    ["--duration=3"],                        # the stored flight's own duration, in the = form
    ["--crossover", "30"],
    ["--rate", f"{DEFAULT_RATE:g}"],         # the default
    ["--rate", "500"],
    ["--step", "0.001"],
    ["--true-vehicle", "truth.toml"],
    ["--vehicle", "design.toml"],
    ["--precision", "double"],               # the default
    ["--precision", "float"],
    ["--allow-large"],                       # no caps to lift: the replay flies a stored flight
    ["--f-min", "-1e-3"],
    ["--f-max", "5"],
    ["--rate-limit", "100"],
]


def _fill(args, world_file):
    return [str(world_file) if a is WORLD else a for a in args]


@pytest.mark.parametrize("option", FLIGHT_OPTIONS, ids=[" ".join(a if isinstance(a, str) else "FILE" for a in o)
                                                        for o in FLIGHT_OPTIONS])
def test_replay_refuses_each_flight_option(campaign, world_file, tmp_path, capsys, option):
    out = tmp_path / "never"
    code, stdout, err = run(replay_args(campaign) + _fill(option, world_file) + ["--out", str(out)], capsys)
    assert_refused(code, err, out)
    names, tail = refused_options(err)
    assert names == [option[0].split("=")[0]] and tail == " does not apply", err
    assert stdout == ""                      # nothing flown, nothing reported


def test_replay_names_every_refused_option_in_the_order_given(campaign, world_file, tmp_path, capsys):
    out = tmp_path / "never"
    argv = (replay_args(campaign) + ["--failed-rotor", "1", "--no-plots", "--duration", "5", "--world",
                                     str(world_file), "--out", str(out), "--precision", "float"])
    code, _, err = run(argv, capsys)
    assert_refused(code, err, out)
    names, tail = refused_options(err)
    assert names == ["--failed-rotor", "--duration", "--world", "--precision"], err
    assert tail == " do not apply"


def test_replay_options_go_before_the_outputs_are_touched(campaign, tmp_path, capsys):
    """An existing --out (even with --force) is left as it was."""
    out = tmp_path / "kept"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    code, _, err = run(replay_args(campaign) + ["--duration", "5", "--force", "--out", str(out)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert refused_options(err)[0] == ["--duration"]
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]
    assert (out / "mine.txt").read_text() == "keep me"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("option", [["--failed-rotor", "1"], ["--duration", "5"], ["--world", WORLD]],
                         ids=["failed-rotor", "duration", "world"])
def test_replay_refusal_as_a_process(campaign, world_file, tmp_path, option):
    """The program itself: exit 2, one line, no traceback, nothing written."""
    out = tmp_path / "never"
    p = rotorloss_process(*replay_args(campaign), *_fill(option, world_file), "--out", str(out),
                          stdout=subprocess.PIPE, cwd=tmp_path)
    stdout, err = p.communicate(timeout=120)
    assert_refused(p.returncode, err, out)
    assert refused_options(err)[0] == [option[0]]
    assert stdout == ""


def test_plain_replay_flies_the_stored_flight(campaign, tmp_path):
    """`--replay DIR --flight K --out DIR` still works, and flies the stored 3 s
    (not simulate's default 60 s) to the campaign's outcome."""
    directory, row = campaign
    out = tmp_path / "replayed"
    p = subprocess.run([sys.executable, "-m", "rotorloss.cli", *replay_args(campaign), "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == (0 if row["status"] == "ok" else 3), p.stderr
    assert "Traceback" not in p.stderr and "error" not in p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == row["status"]
    assert summary["failed_rotor"] == int(row["rotor"]) == 2
    assert summary["duration_flown_s"] == pytest.approx(float(row["duration_flown_s"])) == 3.0
    assert summary["campaign"]["flight"] == 0
    assert (out / "overview.png").stat().st_size > 10_000      # the figures, by default
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
    assert rows[-1, 0] == pytest.approx(3.0) and np.all(np.isfinite(rows))


def test_replay_takes_every_output_option(campaign, tmp_path, capsys, monkeypatch):
    """--out, --force, --no-plots and --animate are about the outputs: taken."""
    from rotorloss import outputs
    animated = []
    monkeypatch.setattr(outputs, "animate", lambda result, path: (animated.append(path),
                                                                  path.write_bytes(b"GIF89a")))
    out = tmp_path / "replayed"
    out.mkdir()
    (out / "old.txt").write_text("replaced whole")
    code, stdout, err = run(replay_args(campaign) + ["--no-plots", "--animate", "--force", "--out", str(out)],
                            capsys)
    assert code in (0, 3) and err == "", err
    assert sorted(p.name for p in out.iterdir()) == ["flight.gif", "summary.json", "trajectory.csv"]
    assert len(animated) == 1
    assert f"flight 0: failure, rotor 2" in stdout


# -- --initial: each state at most once, in the JSON form too ---------------------------

@pytest.mark.parametrize("text,key", [
    ('{"x": 1, "x": 2}', "x"),
    ('{"x": 1, "x": 1}', "x"),                       # the same value twice: still given twice
    ('{"z": 3, "phi": 0.1, "z": 2}', "z"),
    ('{"vx": 0, " vx": 1}', "vx"),                   # as x=1, x=2 with spaces: the same state
    ("x=1,x=2", "x"),                                # the key=value form, for the same message
])
def test_initial_state_given_twice_is_refused(tmp_path, capsys, text, key):
    out = tmp_path / "never"
    code, stdout, err = run(SIM + QUICK + ["--initial", text, "--out", str(out)], capsys)
    assert_refused(code, err, out, f"--initial: {key} is given twice")
    assert stdout == ""


def test_initial_json_with_distinct_states_is_taken(tmp_path, capsys):
    out = tmp_path / "flown"
    code, _, err = run(SIM + QUICK + ["--scenario", "outer", "--initial", '{"x": 1, "y": -2, "z": 3}',
                                      "--out", str(out)], capsys)
    assert code in (0, 3), err
    with open(out / "trajectory.csv", newline="") as fh:
        first = next(csv.DictReader(fh))
    assert (float(first["x"]), float(first["y"]), float(first["z"])) == (1.0, -2.0, 3.0)
