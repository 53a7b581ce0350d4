"""What `rotorloss simulate` costs, as flight-seconds per wall-second, side by side in one run.

1. In one process, warm (Python, the compiled libraries and the design
   already loaded, as in a script that flies many times): the command's own
   cost for a 60 s failure flight with --no-plots, with trajectory.csv as
   written today, without it (outputs.write_csv replaced by nothing), and
   with the previous writer (np.savetxt, "%.10g") for comparison; then the
   same with the figures.  The variants run interleaved, so the load of this
   shared machine falls on all of them alike.
2. As a user runs it, one fresh process per command (interpreter start, the
   imports, the design): the same flight with and without figures, and the
   start of `--help`, a refused input and `info`.

Medians of several runs.  Usage: python bench/bench_cli.py [--repeats N]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FLIGHT = 60.0
SIMULATE = ["simulate", "--failed-rotor", "2", "--scenario", "failure", "--duration", f"{FLIGHT:g}"]


def savetxt_csv(result, path):
    """The writer before rotorloss.csvlog (for comparison)."""
    from rotorloss import outputs
    with outputs.atomic_path(path) as tmp, open(tmp, "w") as fh:
        np.savetxt(fh, result.table, delimiter=",", header=",".join(result.columns), comments="",
                   fmt="%.10g")


def no_csv(result, path):
    pass


def in_process(variants, repeats, workdir):
    """Median wall seconds of cli.main for each (name, writer, extra args), interleaved."""
    from rotorloss import cli, outputs
    real = outputs.write_csv
    times = {name: [] for name, _w, _a in variants}
    for _ in range(repeats):
        for name, writer, extra in variants:
            outputs.write_csv = writer or real
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    t0 = time.perf_counter()
                    code = cli.main(SIMULATE + extra + ["--out", str(workdir / "out"), "--force"])
                    times[name].append(time.perf_counter() - t0)
            finally:
                outputs.write_csv = real
            assert code == 0, f"{name}: exit {code}"
    return {name: statistics.median(ts) for name, ts in times.items()}


def fresh_process(args, repeats, workdir, expect=0):
    """Median wall seconds of `python -m rotorloss.cli ARGS` in a new interpreter."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "rotorloss.cli", *args], cwd=workdir,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        ts.append(time.perf_counter() - t0)
        assert p.returncode == expect, f"{args}: exit {p.returncode}: {p.stderr}"
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="runs per measurement (figures: fewer)")
    n = ap.parse_args().repeats
    n_plots = max(1, (n + 1) // 3)
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        out = ["--out", str(work / "cold"), "--force"]
        # warm up: compile or load the cached libraries, build the design, load matplotlib
        with contextlib.redirect_stdout(io.StringIO()):
            from rotorloss import cli
            assert cli.main(SIMULATE + ["--duration", "3", "--out", str(work / "w"), "--force"]) == 0
        warm = in_process([("csv", None, ["--no-plots"]), ("no csv", no_csv, ["--no-plots"]),
                           ("savetxt", savetxt_csv, ["--no-plots"])], n, work)
        warm_plots = in_process([("csv + figures", None, []), ("figures, no csv", no_csv, [])], n_plots, work)
        cold = fresh_process(SIMULATE + ["--no-plots"] + out, max(3, n // 2), work)
        cold_plots = fresh_process(SIMULATE + out, n_plots, work)
        starts = {"--help": fresh_process(["--help"], n, work),
                  "refused input (--failed-rotor 7)": fresh_process(["simulate", "--failed-rotor", "7"], n,
                                                                     work, expect=2),
                  "info --failed-rotor 2": fresh_process(["info", "--failed-rotor", "2"], n, work)}

    def rate(s):
        return f"{FLIGHT / s:7.0f}x"

    print(f"rotorloss simulate: one {FLIGHT:g} s failure flight (rotor 2, 1 kHz, 60,001 log rows); "
          f"flight-seconds per wall-second, medians of {n} (figures: {n_plots}); "
          f"load average {os.getloadavg()[0]:.2f}")
    print("\nin one process, warm (the command's own cost):")
    print(f"  {'':34}{'wall':>10}{'x real time':>14}")
    rows = [("trajectory.csv (csvlog), --no-plots", warm["csv"]),
            ("no trajectory.csv, --no-plots", warm["no csv"]),
            ("np.savetxt %.10g (before), --no-plots", warm["savetxt"]),
            ("trajectory.csv and the figures", warm_plots["csv + figures"]),
            ("the figures, no trajectory.csv", warm_plots["figures, no csv"])]
    for name, s in rows:
        print(f"  {name:<38}{s * 1e3:7.0f} ms{rate(s):>12}")
    print(f"  the CSV alone: {(warm['csv'] - warm['no csv']) * 1e3:.0f} ms "
          f"(savetxt: {(warm['savetxt'] - warm['no csv']) * 1e3:.0f} ms)")
    print("\none fresh process per command (what a user waits for):")
    for name, s in (("simulate --no-plots", cold), ("simulate (figures too)", cold_plots)):
        print(f"  {name:<38}{s:7.2f} s {rate(s):>12}")
    for name, s in starts.items():
        print(f"  {name:<38}{s:7.2f} s")


if __name__ == "__main__":
    main()
