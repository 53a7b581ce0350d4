"""Re-fly a selection of a campaign's flights with the code on PYTHONPATH.

The same true vehicle, world, noise seed and scenario as in the campaign's
store, optionally with scenario values overridden (``--set climb=1.0``):
what a change to the controller, or a different flight condition at the
failure, does to exactly those flights (docs/robustness.md, "What is left").

Usage:
    python bench/refly.py CAMPAIGN_DIR [--rotor J] [--tau-min S] [--rho-min R] [--only-failed]
                          [--limit N] [--set KEY=VALUE ...] [--workers N]

(``--rho-min``: only flights whose true hover spin over the design's, rho =
(m d / k_r)_true / (m d / k_r)_design, is at least R.)

Prints the successes before (the campaign's) and now, and how many flights
changed outcome either way.
"""
from __future__ import annotations

import argparse
import csv
from multiprocessing import Pool
from pathlib import Path


def _fly(spec):
    from rotorloss.campaign import flight as fl
    row = fl.fly(spec)
    return spec["flight"], int(bool(row["success"])), row["status"]


def _override(spec, sets):
    values = dict(spec["scenario_values"])
    for kv in sets:
        key, _, value = kv.partition("=")
        values[key] = float(value)
    return dict(spec, scenario_values=values)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("campaign")
    p.add_argument("--rotor", type=int, choices=(1, 2, 3, 4))
    p.add_argument("--tau-min", type=float, default=None, help="only flights with tau_motor >= S")
    p.add_argument("--rho-min", type=float, default=None, help="only flights with rho >= R")
    p.add_argument("--only-failed", action="store_true")
    p.add_argument("--limit", type=int)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value of every flight (e.g. climb=1.0, dz=3.5)")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    from rotorloss.campaign import dispersions as dsp
    for kv in a.set:
        key, eq, value = kv.partition("=")
        try:
            float(value)
        except ValueError:
            eq = ""
        if not key or not eq:
            p.error(f"--set takes KEY=NUMBER, got {kv!r}")
        if key not in dsp.SCENARIO_KEYS or key in ("speed", "tilt"):
            p.error(f"--set: {key!r} is not a scenario value this re-flight can change "
                    f"(speed and tilt change how the healthy phase is flown: draw them in a campaign)")
    from rotorloss.campaign.plan import Plan
    from rotorloss.campaign.store import Store
    rows = list(csv.DictReader(open(Path(a.campaign) / "flights.csv")))
    if a.rotor:
        rows = [r for r in rows if int(r["rotor"]) == a.rotor]
    if a.tau_min is not None:
        rows = [r for r in rows if float(r["tau_motor"] or 0.0) >= a.tau_min]
    if a.rho_min is not None:
        import json
        design = json.loads((Path(a.campaign) / "summary.json").read_text())["campaign"]["design"]
        rho0 = design["m"] * design["d"] / design["kr"]
        rows = [r for r in rows if float(r["m"]) * float(r["d"]) / float(r["kr"]) / rho0 >= a.rho_min]
    if a.only_failed:
        rows = [r for r in rows if r["success"] == "0"]
    rows = rows[:a.limit] if a.limit else rows
    before = {int(r["flight"]): int(r["success"]) for r in rows}
    jobs = []
    with Store(a.campaign) as st:
        plan = Plan.from_json(st.plan_json())
        for k in before:
            row = st.flight(k)
            spec = row["spec"] if row else plan.spec(k)
            jobs.append(_override(dict(spec, flight=k), a.set))
    now = {}
    with Pool(a.workers) as pool:
        for k, ok, _status in pool.imap_unordered(_fly, jobs):
            now[k] = ok
    fixed = sum(1 for k in now if now[k] and not before[k])
    broken = sum(1 for k in now if before[k] and not now[k])
    print(f"{len(now)} flights of {a.campaign}{' with ' + ', '.join(a.set) if a.set else ''}: "
          f"successes before {sum(before.values())}, now {sum(now.values())} "
          f"({fixed} fixed, {broken} broken)")


if __name__ == "__main__":
    main()
