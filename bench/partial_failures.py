"""Partial rotor failures: a rotor that keeps 30-90 % of its thrust.

The failure scenario (hover at (0, 0, 2) m, rotor J loses part of its
thrust at 2 s: ``run_failure(case, detect_delay=None, fail_fraction=f)``, the
rotor then delivers the fraction f of what it would) with the onboard
detector deciding.  For every rotor and f in 0.30..0.90 it records whether a
rotor is declared, which one, when, and whether the flight recovers (no loss
of control, within 0.1 m of the target at the end of the 60 s flight: the
campaign's criterion of the failure scenario).

The property checked: a partial failure is never declared a complete loss of
the WRONG rotor.  Declaring the right rotor is acceptable (the fault-tolerant
controller then stops commanding it: a partial loss is flown as a complete
one); not declaring it leaves the healthy law to fly on the weakened rotor.

Worlds:

* ``ideal``: the paper's vehicle, no lag, noise, bias or latency;
* ``noisy``: the paper's vehicle in the tolerance10 sensor world at its worst
  motor lag (tau_motor 30 ms, rate noise 2e-3 rad/s, attitude noise 2e-3 rad,
  position 0.01 m, velocity 0.02 m/s, gyro bias within +-8.7e-3 rad/s, one
  sample of latency), ``--seeds`` noise seeds per point;
* ``tol10``: ``--draws`` draws of the whole tolerance10 preset's true vehicle
  and world per point (the failure still at 2 s from a hover).

Usage::

    .venv/bin/python bench/partial_failures.py [--seeds 10] [--draws 10]
        [--out /work/campaigns/partial-failures] [--figure docs/figures/partial_failures.png]
"""
from __future__ import annotations

import argparse
import csv
import time
from collections import Counter
from pathlib import Path

import numpy as np

from rotorloss import scenarios as sc
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign.plan import Plan
from rotorloss.failure_case import FailureCase
from rotorloss.vehicle import Vehicle

ROTORS = (1, 2, 3, 4)
FAIL_AT = 2.0
NOISY = {"tau_motor": 0.03, "noise_attitude": 2.0e-3, "noise_rate": 2.0e-3, "noise_position": 0.01,
         "noise_velocity": 0.02, "gyro_bias": 8.7e-3, "latency_samples": 1}


def fly(case, sim, frac):
    r, _ = sc.run_failure(case, sim=sim, fail_at=FAIL_AT, detect_delay=None, fail_fraction=frac,
                          log=False)
    s = r.summary
    declared = int(s["declared_rotor"])
    return {"status": r.status, "recovered": r.status == "ok" and s["final_error"] < 0.1,
            "final_error": s["final_error"], "declared_rotor": declared,
            "detection_time": (s["declared_at"] - FAIL_AT) if declared else None,
            "altitude_lost": max(0.0, s["z_at_fail"] - s["min_z"]),
            "max_tilt_after_fail": s["max_tilt_after_fail"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--seeds", type=int, default=10, help="noise seeds per point of the noisy world")
    ap.add_argument("--draws", type=int, default=10, help="tolerance10 draws per point (0: none)")
    ap.add_argument("--out", default="/work/campaigns/partial-failures")
    ap.add_argument("--figure", default="docs/figures/partial_failures.png")
    ap.add_argument("--replot", action="store_true", help="tables and figure from OUT/partial_failures.csv")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.replot:
        rows = []
        with open(out / "partial_failures.csv") as fh:
            for r in csv.DictReader(fh):
                rows.append({**r, "rotor": int(r["rotor"]), "fraction": float(r["fraction"]),
                             "declared_rotor": int(r["declared_rotor"]), "recovered": r["recovered"] == "True",
                             "detection_time": float(r["detection_time"]) if r["detection_time"] else None})
        fracs = np.array(sorted({r["fraction"] for r in rows}))
        return report(rows, fracs, a.figure)
    out.mkdir(parents=True, exist_ok=True)
    fracs = np.round(np.arange(0.30, 0.90 + 1e-9, a.step), 3)
    rows = []
    t0 = time.time()
    plan = (Plan(scenarios=["failure"], rotors=[1], n=a.draws, seed=13,
                 duration=60.0, dispersions=dsp.load("tolerance10")) if a.draws else None)
    for j in ROTORS:
        case = FailureCase(j)
        sims = [("ideal", 0, sc.outer_simulator(case))]
        sims += [("noisy", s, sc.outer_simulator(case, world={**NOISY, "seed": 1000 + s}))
                 for s in range(a.seeds)]
        for k in range(a.draws):
            spec = plan.spec(k)
            sims.append(("tol10", k, sc.outer_simulator(case, true_vehicle=Vehicle(**spec["true_vehicle"]),
                                                        world=dict(spec["world"]))))
        for world, k, sim in sims:
            for f in fracs:
                rows.append({"world": world, "rotor": j, "sample": k, "fraction": float(f),
                             **fly(case, sim, float(f))})
        print(f"rotor {j}: {time.time() - t0:.0f} s", flush=True)
    cols = list(rows[0])
    with open(out / "partial_failures.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    report(rows, fracs, a.figure)


def report(rows, fracs, figure):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    worlds = [w for w in ("ideal", "noisy", "tol10") if any(r["world"] == w for r in rows)]
    wrong = [r for r in rows if r["declared_rotor"] and r["declared_rotor"] != r["rotor"]]
    print(f"\nflights: {len(rows)}; declared a WRONG rotor: {len(wrong)}")
    for r in wrong[:20]:
        print("  WRONG:", r)
    for w in worlds:
        n = len([r for r in rows if r["world"] == w and r["rotor"] == 1 and r["fraction"] == fracs[0]])
        print(f"\n[{w}] ({n} flight(s) per rotor and fraction) declared right / declared wrong / "
              f"recovered, per fraction kept")
        print("kept   " + "  ".join(f"rotor{j}: right wrong recov  det_ms(median)" for j in ROTORS))
        for f in fracs:
            cells = []
            for j in ROTORS:
                sel = [r for r in rows if r["world"] == w and r["rotor"] == j and r["fraction"] == f]
                right = sum(r["declared_rotor"] == j for r in sel)
                bad = sum(bool(r["declared_rotor"]) and r["declared_rotor"] != j for r in sel)
                rec = sum(r["recovered"] for r in sel)
                t = [r["detection_time"] for r in sel if r["declared_rotor"] == j]
                med = f"{1e3 * np.median(t):6.1f}" if t else "     -"
                cells.append(f"       {right:3d}/{len(sel)} {bad:3d} {rec:3d}/{len(sel)}  {med}")
            print(f"{f:4.2f} " + " ".join(cells))
        not_rec = [r for r in rows if r["world"] == w and not r["recovered"]]
        print(f"[{w}] not recovered: {len(not_rec)}; by (declared?, status): "
              f"{dict(Counter((bool(r['declared_rotor']), r['status']) for r in not_rec))}")
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    styles = {"ideal": "-", "noisy": "--", "tol10": ":"}
    for w in worlds:
        for j in ROTORS:
            dec, rec, det = [], [], []
            for f in fracs:
                sel = [r for r in rows if r["world"] == w and r["rotor"] == j and r["fraction"] == f]
                dec.append(np.mean([r["declared_rotor"] == j for r in sel]))
                rec.append(np.mean([r["recovered"] for r in sel]))
                t = [r["detection_time"] for r in sel if r["declared_rotor"] == j]
                det.append(1e3 * np.median(t) if t else np.nan)
            kw = {"color": f"C{j - 1}", "ls": styles[w], "marker": "o", "ms": 3}
            ax[0].plot(fracs, dec, label=f"rotor {j}, {w}", **kw)
            ax[1].plot(fracs, rec, **kw)
            ax[2].semilogy(fracs, det, **kw)
    ax[0].set_ylabel("fraction of flights: the failed rotor declared")
    ax[1].set_ylabel("fraction of flights recovered")
    ax[2].set_ylabel("detection time (ms), median of the declared")
    for x in ax:
        x.set_xlabel("thrust the failed rotor keeps (fraction)")
        x.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    ax[0].set_title(f"wrong rotor declared: {len(wrong)} of {len(rows)} flights", fontsize=9)
    fig.tight_layout()
    Path(figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    print(f"\nfigure: {figure}")


if __name__ == "__main__":
    main()
