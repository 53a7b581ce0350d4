"""Every hostile-but-fair case, run as a real process, scored against the contract.

Usage: python tests/cli_hostile_cases.py [--python PYTHON] [--pythonpath DIR]

Contract (docs/guarantees.md): a case that must be refused exits 2 with one
stderr line and writes nothing; a case that must fly exits 0 or 3 with
trajectory.csv and summary.json (finite rows); SIGINT/SIGTERM exit 130/143
within 0.5 s with one line and nothing written; a closed stdout is quiet; no
traceback anywhere.  Prints one line per misbehaving case and the totals.
``--pythonpath`` runs another checkout's runtime (e.g. an older commit
unpacked with ``git archive``) against the same cases.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tests.test_cli_robustness import QUICK, REFUSED, SIM  # noqa: E402

HEAVIER = 'name = "heavier"\nextends = "paper"\nm = 0.6\n'
FLY = [
    SIM + QUICK,
    SIM + QUICK + ["--scenario", "outer", "--target", "-1,0,1"],
    SIM + QUICK + ["--scenario", "outer", "--target=-1,-2,3"],
    SIM + QUICK + ["--scenario", "outer", "--initial", "[-0.1, 0.05, 0, 0, 0, 2, -1, -2, 3, 0, 0, 0]"],
    SIM + QUICK + ["--scenario", "outer", "--initial", "x=-1,vx=-0.5"],
    SIM + QUICK + ["--initial", '{"phi": 1.1}'],
    SIM + QUICK + ["--initial", '{"phi": -0.3, "r": -2}'],
    SIM + ["--scenario", "failure", "--duration", "0.1", "--fail-at", "0.01", "--detect-delay", "0.01",
           "--no-plots"],
    SIM + QUICK + ["--f-min", "0.1", "--f-max", "6", "--rate-limit", "80"],
    SIM + QUICK + ["--precision", "float"],
    SIM + QUICK + ["--true-vehicle", "{heavier}"],
    SIM + QUICK + ["--vehicle", "{heavier}", "--true-vehicle", "{heavier}"],
    SIM + QUICK + ["--crossover", "40"],
    SIM + QUICK + ["--step", "2.5e-4", "--rate", "2000"],
    ["simulate", "--failed-rotor", "1"] + QUICK,
    ["simulate", "--failed-rotor", "3"] + QUICK + ["--scenario", "outer"],
    ["simulate", "--failed-rotor", "4"] + QUICK + ["--scenario", "outer", "--precision", "float"],
]
DESIGN = [["design", "--failed-rotor", "2"], ["design", "--failed-rotor", "3", "--loop", "parked"],
          ["design", "--failed-rotor", "1", "--crossover", "20", "--rate", "500"]]
INFO = [["info", "--failed-rotor", str(j)] for j in (1, 2, 3, 4)]


def run(py, env, argv, cwd, timeout=60):
    """The finished process; one still running after ``timeout`` s is killed
    and scored as exit code "timeout" (every case here takes a few seconds)."""
    try:
        return subprocess.run([py, "-m", "rotorloss.cli", *argv], cwd=cwd, env=env, capture_output=True,
                              text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return subprocess.CompletedProcess(argv, f"timeout after {timeout} s", "", "")


def leftovers(d):
    return [p.name for p in Path(d).iterdir() if ".partial-" in p.name or ".old-" in p.name]


def score_refused(p, out):
    lines = p.stderr.strip().splitlines()
    problems = []
    if p.returncode != 2:
        problems.append(f"exit {p.returncode}")
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines")
    if "Traceback" in p.stderr:
        problems.append("traceback")
    if out.exists():
        problems.append("--out written")
    return problems


def score_flown(p, out):
    problems = []
    if p.returncode not in (0, 3):
        problems.append(f"exit {p.returncode}: {p.stderr.strip().splitlines()[-1:] }")
        return problems
    try:
        rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)
        json.loads((out / "summary.json").read_text())
        if not (rows.shape[0] >= 2 and np.all(np.isfinite(rows))):
            problems.append("bad rows")
    except (OSError, ValueError) as e:
        problems.append(f"outputs: {e}")
    return problems


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--pythonpath", help="runtime/ directory to import rotorloss from")
    a = ap.parse_args()
    env = dict(os.environ)
    if a.pythonpath:
        env["PYTHONPATH"] = a.pythonpath
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        heavier = tmp / "heavier.toml"
        heavier.write_text(HEAVIER)
        n = 0

        def case(name, problems):
            results.append((name, problems))
            if problems:
                print(f"MISBEHAVES {name[:110]}: {'; '.join(map(str, problems))[:200]}", flush=True)

        for argv, _message in REFUSED:
            n += 1
            out = tmp / f"o{n}"
            extra = [] if argv[:1] in (["info"], []) else ["--out", str(out)]
            case(" ".join(argv), score_refused(run(a.python, env, argv + extra, tmp), out))
        for argv in FLY + DESIGN:
            n += 1
            out = tmp / f"o{n}"
            argv = [x.replace("{heavier}", str(heavier)) for x in argv]
            p = run(a.python, env, argv + ["--out", str(out)], tmp)
            if argv[0] == "design":
                ok = p.returncode == 0 and (out / "design.json").is_file()
                case(" ".join(argv), [] if ok else [f"exit {p.returncode}"])
            else:
                case(" ".join(argv), score_flown(p, out))
        for argv in INFO:
            p = run(a.python, env, argv, tmp)
            case(" ".join(argv), [] if p.returncode == 0 and p.stderr == "" else [f"exit {p.returncode}"])
        # --out handling
        full = tmp / "full"
        full.mkdir()
        (full / "mine.txt").write_text("keep")
        p = run(a.python, env, SIM + QUICK + ["--out", str(full)], tmp)
        case("existing non-empty --out without --force",
             [] if p.returncode == 2 and os.listdir(full) == ["mine.txt"] else [f"exit {p.returncode}",
                                                                               str(os.listdir(full))])
        p = run(a.python, env, SIM + QUICK + ["--out", str(full), "--force"], tmp)
        case("--force replaces whole", [] if p.returncode == 0 and sorted(os.listdir(full)) ==
             ["summary.json", "trajectory.csv"] else [f"exit {p.returncode}", str(os.listdir(full))])
        afile = tmp / "afile"
        afile.write_text("x")
        p = run(a.python, env, SIM + QUICK + ["--out", str(afile)], tmp)
        case("--out is a file", [] if p.returncode == 2 and afile.read_text() == "x" else [f"exit {p.returncode}"])
        # environment: compiler and generated code
        for var, value in (("ROTORLOSS_CC", "/bin/false"), ("ROTORLOSS_GENERATED_DIR", "/nonexistent")):
            out = tmp / f"env-{var}"
            p = run(a.python, {**env, var: value, "ROTORLOSS_CACHE_DIR": str(tmp / f"cache-{var}")},
                    SIM + QUICK + ["--out", str(out)], tmp)
            case(f"{var}={value}", score_refused(p, out))
        # a closed stdout
        q = subprocess.Popen([a.python, "-m", "rotorloss.cli", "info", "--failed-rotor", "2"], cwd=tmp, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        q.stdout.close()
        err = q.stderr.read()
        q.wait()
        case("info with stdout closed (| head -1)",
             [] if q.returncode not in (2,) and err == "" else [f"exit {q.returncode}", err[-120:]])
        # signals during a long flight
        for sig in (signal.SIGINT, signal.SIGTERM):
            out = tmp / f"sig-{sig.name}"
            q = subprocess.Popen([a.python, "-m", "rotorloss.cli", *SIM, "--duration", "600", "--step", "1e-5",
                                  "--no-plots", "--out", str(out)], cwd=tmp, env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            time.sleep(4)
            t0 = time.monotonic()
            q.send_signal(sig)
            try:
                _, err = q.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                q.kill()
                _, err = q.communicate()
            dt = time.monotonic() - t0
            problems = []
            if q.returncode != 128 + sig:
                problems.append(f"exit {q.returncode}")
            if dt > 0.5:
                problems.append(f"{dt:.2f} s to stop")
            if len(err.strip().splitlines()) != 1 or "Traceback" in err:
                problems.append(f"stderr {err.strip()[-100:]!r}")
            if out.exists() or leftovers(tmp):
                problems.append("left something behind")
            case(f"{sig.name} during a flight", problems)
    bad = sum(1 for _, p in results if p)
    print(f"{len(results)} cases, {len(results) - bad} behave, {bad} misbehave")


if __name__ == "__main__":
    main()
