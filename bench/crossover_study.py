"""Inner-loop crossover study on the verification model (docs/inner_loop.md).

For each crossover (about 1 to 100 rad/s) and failed rotor: design, fly the
60 s inner scenario (Sec. IV.A) with saturation [0, 5] N and 50 N/s, and
record convergence, settling time, time on the thrust limits and gamma_min.
Writes docs/inner_loop_crossover.csv and .png; prints the table.
Usage: python bench/crossover_study.py [--quick]
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parent.parent
DOCS = REPO / "docs"
GRID = (1, 2, 3, 5, 7, 10, 15, 20, 30, 40, 50, 60, 70, 80, 90, 100)


def study(grid, rotors=(1, 2, 3, 4)):
    from rotorloss import FailureCase
    from rotorloss.scenarios import run_inner, summarize
    rows = []
    cases = {j: FailureCase(j) for j in rotors}
    for wc in tqdm(grid, desc="crossover study", unit="wc"):
        for j in rotors:
            result, sim = run_inner(cases[j], duration=60.0, crossover=float(wc))
            s = summarize(result)
            last = s["max_abs_last_5s"]
            converged = (s["status"] == "ok" and last["phi"] < 1e-3 and last["theta"] < 1e-3
                         and last["r_minus_r_bar"] < 1e-2)
            st = s["settling_time_s"]
            settle = (max(st["phi_1e-3"], st["theta_1e-3"])
                      if converged and st["phi_1e-3"] is not None and st["theta_1e-3"] is not None
                      else float("nan"))
            opposite = (j + 1) % 4 + 1
            healthy = [k for k in (1, 2, 3, 4) if k not in (j, opposite)]
            sat = s["saturation_s"]
            rows.append({
                "crossover": wc, "rotor": j, "status": s["status"], "converged": converged,
                "settling_s": settle,
                "healthy_pair_at_limit_s": sum(sat[f"f{k}"]["at_f_min_s"] + sat[f"f{k}"]["at_f_max_s"]
                                               for k in healthy),
                "any_at_f_max_s": sum(sat[f"f{k}"]["at_f_max_s"] for k in (1, 2, 3, 4)),
                "opposite_at_f_min_s": sat[f"f{opposite}"]["at_f_min_s"],
                "max_tilt_rad": s["max_tilt"],
                "gamma_min": sim.design.ncf.gamma_min,
                "flown_s": s["duration_flown_s"],
            })
    return rows


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for j in sorted({r["rotor"] for r in rows}):
        rr = [r for r in rows if r["rotor"] == j]
        wc = np.array([r["crossover"] for r in rr])
        conv = np.array([r["converged"] for r in rr])
        ax[0, 0].semilogx(wc, [r["settling_s"] for r in rr], "o-", label=f"rotor {j}")
        ax[0, 1].semilogx(wc, [r["flown_s"] for r in rr], "o-", label=f"rotor {j}")
        ax[1, 0].semilogx(wc, [r["healthy_pair_at_limit_s"] for r in rr], "o-", label=f"rotor {j}")
        ax[1, 1].semilogx(wc, [r["gamma_min"] for r in rr], "o-", label=f"rotor {j}")
        ax[0, 1].semilogx(wc[~conv], np.array([r["flown_s"] for r in rr])[~conv], "kx", ms=9)
    ax[0, 0].set_ylabel("settling time, |phi|,|theta| < 1e-3 (s)")
    ax[0, 1].set_ylabel("time flown before loss of control (s); x = failed")
    ax[1, 0].set_ylabel("healthy pair on a thrust limit (s)")
    ax[1, 1].set_ylabel("gamma_min")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
        a.axvline(100, color="r", ls=":", lw=0.8)
    for a in ax[1]:
        a.set_xlabel("inner-loop crossover (rad/s); red: the paper's 100 rad/s")
    ax[0, 0].legend()
    fig.suptitle("Inner-loop crossover study, verification model, f in [0, 5] N, 50 N/s, 1 kHz")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a coarse grid")
    args = ap.parse_args()
    grid = (3, 10, 30, 100) if args.quick else GRID
    rows = study(grid)
    out = Path(tempfile.mkdtemp(prefix="crossover-")) if args.quick else DOCS  # --quick leaves docs/ alone
    out.mkdir(exist_ok=True)
    with open(out / "inner_loop_crossover.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    plot(rows, out / "inner_loop_crossover.png")
    print(f"{'wc':>6} " + " ".join(f"{'rotor ' + str(j):>26}" for j in (1, 2, 3, 4)))
    for wc in grid:
        cells = []
        for j in (1, 2, 3, 4):
            r = next(r for r in rows if r["crossover"] == wc and r["rotor"] == j)
            label = 'ok' if r['converged'] else ('slow' if r['status'] == 'ok' else r['status'])
            cells.append(f"{label:>13} {r['settling_s']:5.2f} s "
                         f"g{r['gamma_min']:.2f}")
        print(f"{wc:>6} " + " ".join(f"{c:>26}" for c in cells))
    print(f"wrote {out / 'inner_loop_crossover.csv'} and .png")


if __name__ == "__main__":
    sys.exit(main())
