"""Recovery against the detection delay: how long may the hand-over wait?

For every failed rotor and detection delays T from 0 to 0.5 s, the failure
scenario is flown with the oracle report (``run_failure(case,
detect_delay=T)``: the world tells the controller T seconds after the rotor
stopped; the onboard detector is off in that mode).  Two worlds:

* ``ideal``: the paper's vehicle, an ideal world, failure at 2 s from a hover
  at (0, 0, 2) m (the nominal flight of ``rotorloss simulate --scenario failure``);
* ``tol10`` (``--draws N``): N draws of the tolerance10 preset (true vehicle
  within +-10 %, MEMS sensor world, failure at 1-5 s while coasting at
  0-3 m/s), the same N draws at every delay (common random numbers), only the
  delay replaced.

For comparison the onboard detector flies the same flights (``detect_delay=None``)
and its measured detection time is marked on the figure.

Success is the campaign's criterion of the failure scenario: no loss of
control and within 0.1 m of the target at the end of the 60 s flight.

Usage::

    .venv/bin/python bench/detection_delay_sweep.py [--draws 40] [--step 0.01] [--draw-step 0.02]
        [--controller robust|legacy]
        [--out /work/campaigns/delay-sweep] [--figure docs/figures/detection_delay_sweep.png]
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from rotorloss import scenarios as sc
from rotorloss.campaign import dispersions as dsp
from rotorloss.campaign import flight as fl
from rotorloss.campaign.plan import Plan
from rotorloss.failure_case import FailureCase
from rotorloss.outer_design import NominalDesign, OuterLoopDesign

ROTORS = (1, 2, 3, 4)
FAIL_AT = 2.0


def ideal_flight(case, sim, delay):
    """One ideal-world failure flight -> row (delay None: the onboard detector)."""
    r, _ = sc.run_failure(case, sim=sim, fail_at=FAIL_AT, detect_delay=delay, log=False)
    s = r.summary
    return {"status": r.status, "success": r.status == "ok" and s["final_error"] < 0.1,
            "final_error": s["final_error"], "altitude_lost": max(0.0, s["z_at_fail"] - s["min_z"]),
            "max_tilt_after_fail": s["max_tilt_after_fail"], "declared_rotor": s["declared_rotor"],
            "detection_time": (s["declared_at"] - FAIL_AT) if s["declared_at"] >= 0 else None}


def drawn_flight(spec, delay):
    """One tolerance10 flight with its delay replaced (None: the onboard detector)."""
    spec = json.loads(json.dumps(spec))
    scen = spec["scenario_values"]
    if delay is None:
        scen["detector"] = 1
    else:
        scen.pop("detector", None)
        scen["detect_delay"] = float(delay)
    row = fl.outcome(spec, fl.simulate(spec, log=False))
    m = row["metrics"]
    return {"status": row["status"], "success": row["success"],
            "final_error": m["final_position_error_m"],
            "altitude_lost": m["drop_below_failure_altitude_m"],
            "max_tilt_after_fail": m["max_tilt_after_failure_rad"],
            "declared_rotor": row.get("declared_rotor") or 0,
            "detection_time": row.get("detection_time_s")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=0.01, help="delay step (s)")
    ap.add_argument("--draw-step", type=float, default=0.02, help="delay step of the tolerance10 draws (s)")
    ap.add_argument("--max-delay", type=float, default=0.5)
    ap.add_argument("--draws", type=int, default=40, help="tolerance10 draws per delay (0: none)")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--controller", choices=("robust", "legacy"), default="robust",
                    help="legacy: the design before the robustness campaigns")
    ap.add_argument("--out", default="/work/campaigns/delay-sweep")
    ap.add_argument("--figure", default="docs/figures/detection_delay_sweep.png")
    ap.add_argument("--replot", action="store_true", help="tables and figure from OUT/delay_sweep.csv")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.replot:
        return replot(out / "delay_sweep.csv", a.figure)
    out.mkdir(parents=True, exist_ok=True)
    delays = np.round(np.arange(0.0, a.max_delay + 1e-9, a.step), 4)
    draw_delays = np.round(np.arange(0.0, a.max_delay + 1e-9, a.draw_step), 4)
    rows = []
    t0 = time.time()
    # -- ideal world, paper vehicle -------------------------------------------------
    det_ideal = {}
    for j in ROTORS:
        case = FailureCase(j)
        kw = ({"outer_design": OuterLoopDesign.legacy(), "nominal_design": NominalDesign.legacy()}
              if a.controller == "legacy" else {})
        sim = sc.outer_simulator(case, **kw)
        d = ideal_flight(case, sim, None)
        det_ideal[j] = d
        rows.append({"world": "ideal", "rotor": j, "draw": 0, "delay": "detector", **d})
        for T in delays:
            rows.append({"world": "ideal", "rotor": j, "draw": 0, "delay": float(T),
                         **ideal_flight(case, sim, float(T))})
    print(f"ideal sweep: {time.time() - t0:.0f} s")
    # -- tolerance10 draws ------------------------------------------------------------
    det_tol = {}
    if a.draws:
        plan = Plan(scenarios=["failure"], rotors=list(ROTORS), n=a.draws, seed=a.seed,
                    duration=60.0, dispersions=dsp.load("tolerance10"), controller=a.controller)
        for k in range(plan.n_flights):
            spec = plan.spec(k)
            d = drawn_flight(spec, None)
            det_tol.setdefault(spec["rotor"], []).append(d)
            rows.append({"world": "tol10", "rotor": spec["rotor"], "draw": spec["draw"],
                         "delay": "detector", **d})
            for T in draw_delays:
                rows.append({"world": "tol10", "rotor": spec["rotor"], "draw": spec["draw"],
                             "delay": float(T), **drawn_flight(spec, float(T))})
        print(f"tol10 sweep ({a.draws} draws per rotor): {time.time() - t0:.0f} s")
    cols = ["world", "rotor", "draw", "delay", "status", "success", "final_error", "altitude_lost",
            "max_tilt_after_fail", "declared_rotor", "detection_time"]
    with open(out / "delay_sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    print(f"controller: {a.controller}")
    report(rows, delays, draw_delays, det_ideal, det_tol, a.figure)


def replot(path, figure):
    """Tables and figure of a stored sweep (no flights)."""
    rows = []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            r["rotor"] = int(r["rotor"])
            r["success"] = r["success"] == "True"
            r["delay"] = r["delay"] if r["delay"] == "detector" else float(r["delay"])
            r["declared_rotor"] = int(r["declared_rotor"] or 0)
            for k in ("final_error", "altitude_lost", "max_tilt_after_fail"):
                r[k] = float(r[k])
            r["detection_time"] = float(r["detection_time"]) if r["detection_time"] else None
            rows.append(r)
    grids = {w: np.array(sorted({r["delay"] for r in rows if r["world"] == w and r["delay"] != "detector"}))
             for w in ("ideal", "tol10")}
    det_ideal = {r["rotor"]: r for r in rows if r["world"] == "ideal" and r["delay"] == "detector"}
    det_tol = {}
    for r in rows:
        if r["world"] == "tol10" and r["delay"] == "detector":
            det_tol.setdefault(r["rotor"], []).append(r)
    report(rows, grids["ideal"], grids["tol10"], det_ideal, det_tol, figure)


def _table(rows, world, delays):
    """{rotor: (success fraction, median final error, median altitude lost) per delay}."""
    res = {}
    for j in ROTORS:
        s, e, h = [], [], []
        for T in delays:
            sel = [r for r in rows if r["world"] == world and r["rotor"] == j and r["delay"] == float(T)]
            s.append(np.mean([r["success"] for r in sel]))
            e.append(np.median([r["final_error"] for r in sel]))
            # altitude lost by the flights that recovered (a lost flight ends early)
            ok = [r["altitude_lost"] for r in sel if r["success"]]
            h.append(np.median(ok) if ok else np.nan)
        res[j] = (np.array(s), np.array(e), np.array(h))
    return res


def _last_safe(success, delays, level):
    """The largest delay up to which every delay has success >= level (None: not even 0)."""
    ok = success >= level - 1e-12
    if not ok[0]:
        return None
    bad = np.nonzero(~ok)[0]
    return float(delays[-1] if bad.size == 0 else delays[bad[0] - 1])


def report(rows, delays, draw_delays, det_ideal, det_tol, figure):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    worlds = ["ideal"] + (["tol10"] if det_tol else [])
    grid = {"ideal": delays, "tol10": draw_delays}
    tables = {w: _table(rows, w, grid[w]) for w in worlds}
    det_time = {"ideal": {j: det_ideal[j]["detection_time"] for j in ROTORS}}
    print("\nIdeal world, paper vehicle: success (1/0) per delay")
    print("delay_s  " + "  ".join(f"rotor{j}" for j in ROTORS))
    for i, T in enumerate(delays):
        print(f"{T:6.3f}   " + "  ".join(f"{int(tables['ideal'][j][0][i]):6d}" for j in ROTORS))
    print("\nLargest delay with every shorter delay recovering (ideal):",
          {j: _last_safe(tables["ideal"][j][0], delays, 1.0) for j in ROTORS})
    print("Onboard detector (ideal):", {j: (det_ideal[j]["declared_rotor"], det_ideal[j]["detection_time"],
                                            det_ideal[j]["success"]) for j in ROTORS})
    if det_tol:
        det_time["tol10"] = {}
        print("\ntolerance10 draws: success fraction per delay")
        print("delay_s  " + "  ".join(f"rotor{j}" for j in ROTORS))
        for i, T in enumerate(draw_delays):
            print(f"{T:6.3f}   " + "  ".join(f"{tables['tol10'][j][0][i]:6.3f}" for j in ROTORS))
        for j in ROTORS:
            d = det_tol[j]
            t = [x["detection_time"] for x in d if x["detection_time"] is not None]
            det_time["tol10"][j] = float(np.mean(t)) if t else None
            print(f"detector rotor {j}: success {np.mean([x['success'] for x in d]):.3f}, "
                  f"declared right {np.mean([x['declared_rotor'] == j for x in d]):.3f}, "
                  f"mean detection {det_time['tol10'][j]}")
        print("Largest delay with every shorter delay at 100 % (tol10):",
              {j: _last_safe(tables["tol10"][j][0], draw_delays, 1.0) for j in ROTORS})
    fig, ax = plt.subplots(len(worlds), 3, figsize=(14, 4.2 * len(worlds)), squeeze=False)
    colors = {1: "C0", 2: "C1", 3: "C2", 4: "C3"}
    lines = {1: "-", 2: "-", 3: "--", 4: "--"}   # 1/3 and 2/4 coincide in the ideal world
    for r, w in enumerate(worlds):
        for j in ROTORS:
            s, e, h = tables[w][j]
            ax[r, 0].plot(grid[w], s, lines[j], marker="o", ms=2.5, color=colors[j], label=f"rotor {j}")
            ax[r, 1].semilogy(grid[w], np.maximum(e, 1e-4), lines[j], marker="o", ms=2.5, color=colors[j])
            ax[r, 2].plot(grid[w], h, lines[j], marker="o", ms=2.5, color=colors[j])
            td = det_time[w].get(j)
            if td is not None:
                for c in range(3):
                    ax[r, c].axvline(td, color=colors[j], ls=":", lw=1.2)
        name = ("ideal world, paper vehicle" if w == "ideal"
                else f"tolerance10 draws ({len(det_tol[1])} per rotor and delay)")
        ax[r, 0].set_ylabel("success" + (" (1/0)" if w == "ideal" else " fraction"))
        ax[r, 1].set_ylabel("final position error (m)" + ("" if w == "ideal" else ", median"))
        ax[r, 2].set_ylabel("altitude lost, recovered flights (m)" + ("" if w == "ideal" else ", median"))
        ax[r, 1].axhline(0.1, color="k", lw=0.8, ls="--")
        for c in range(3):
            ax[r, c].set_title(name, fontsize=9)
            ax[r, c].set_xlabel("detection delay (s), oracle report")
            ax[r, c].grid(alpha=0.3)
        ax[r, 0].set_ylim(-0.05, 1.05)
        for c in range(3):
            ax[r, c].set_xlim(-0.01, float(grid[w][-1]) + 0.01)
    ax[0, 0].legend(title="dotted: onboard detector's\nmean detection time", fontsize=8, title_fontsize=8)
    fig.tight_layout()
    Path(figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    print(f"\nfigure: {figure}")


if __name__ == "__main__":
    main()
