"""What would a design that knows the true hover spin recover?  (docs/robustness.md)

Re-flies the unsuccessful flights of a campaign (same true vehicle, world,
noise seed and scenario, from its store) with the controller designed on a
corrected design vehicle, one fixed inner-loop design each:

* ``fixed``       the design vehicle as the campaign had it, no gyroscopic term
                  (the controller before the scheduling: reproduces the failure);
* ``rho``         the design vehicle with k_r / rho_true (it hovers at the true
                  spin rho r_bar, rho = (m d / k_r)_true / (m d / k_r)_model);
* ``rho+gyro``    the same with the propellers' gyroscopic moment in A_r;
* ``gyro``        the design vehicle with the gyroscopic moment only;
* ``nearest3``    ``rho+gyro`` at the nearest of 0.85, 1, 1.15 (the schedule's grid);
* ``nearest5``    ... of 0.8, 0.9, 1, 1.1, 1.2;
* ``true+gyro``   the true vehicle itself, with the gyroscopic moment (the bound).

The rest of the controller is that before the scheduling
(``OuterLoopDesign.fixed()``: spin band +-30 %, the 1 m/s descent).  An
oracle: no onboard controller knows rho_true.  It tells how much a design
that follows the hover spin can recover at best, and which grid is enough.

Usage: python bench/schedule_oracle.py CAMPAIGN_DIR [--limit N] [--variants a,b,...] [--successful]
                                      [--rotor J] [--coupling-min C] [--coupling-max C]
(``--successful``: re-fly the successful flights instead, to count what breaks;
``--coupling-*``: only flights whose true net gyroscopic coupling c / c_design
lies within, bench/spin_ratio_envelope.py's net_coupling).
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import csv
import json
from multiprocessing import Pool
from pathlib import Path

VARIANTS = ("fixed", "rho", "rho+gyro", "gyro", "nearest3", "nearest5", "true+gyro")
GRIDS = {"nearest3": (0.85, 1.0, 1.15), "nearest5": (0.8, 0.9, 1.0, 1.1, 1.2)}


def _designs(spec, name):
    """(design vehicle mapping, gyroscopic) of variant ``name``."""
    dv, tv = spec["design_vehicle"], spec["true_vehicle"]
    rho = (tv["m"] * tv["d"] / tv["kr"]) / (dv["m"] * dv["d"] / dv["kr"])
    if name == "fixed":
        return dv, False
    if name == "rho":
        return dict(dv, kr=dv["kr"] / rho), False
    if name == "rho+gyro":
        return dict(dv, kr=dv["kr"] / rho), True
    if name == "gyro":
        return dv, True
    if name in GRIDS:
        s = min(GRIDS[name], key=lambda g: abs(g - rho))
        return dict(dv, kr=dv["kr"] / s), True
    if name == "true+gyro":
        return tv, True
    raise ValueError(name)


def fly_variants(job):
    spec, names = job
    from rotorloss import outer_design
    from rotorloss.campaign import flight as fl
    base = outer_design.controller_designs
    out = {"flight": spec["flight"]}
    for name in names:
        dv, gyro = _designs(spec, name)
        s = copy.deepcopy(spec)
        s["design_vehicle"], s["controller"] = dv, "fixed"
        # one fixed inner-loop design on that vehicle, with or without the term,
        # the rest as the controller before the scheduling (OuterLoopDesign.fixed)
        outer_design.controller_designs = lambda _n, g=gyro: (
            dataclasses.replace(outer_design.OuterLoopDesign.fixed(), gyroscopic=g),
            outer_design.NominalDesign.fixed())
        fl._CACHE.clear()
        try:
            out[name] = int(bool(fl.fly(s)["success"]))
        finally:
            outer_design.controller_designs = base
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("campaign")
    p.add_argument("--limit", type=int, default=None)
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--successful", action="store_true")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--rotor", choices=("1", "2", "3", "4"))
    p.add_argument("--coupling-min", type=float, default=None, help="only c / c_design >= C")
    p.add_argument("--coupling-max", type=float, default=None, help="only c / c_design < C")
    a = p.parse_args(argv)
    from rotorloss.campaign.plan import Plan
    from rotorloss.campaign.store import Store
    names = [v for v in a.variants.split(",") if v]
    for v in names:
        if v not in VARIANTS:
            p.error(f"unknown variant {v!r} (known: {', '.join(VARIANTS)})")
    want = "1" if a.successful else "0"
    rows = [r for r in csv.DictReader(open(Path(a.campaign) / "flights.csv")) if r["success"] == want]
    if a.rotor:
        rows = [r for r in rows if r["rotor"] == a.rotor]
    if a.coupling_min is not None or a.coupling_max is not None:
        from spin_ratio_envelope import net_coupling
        design = json.loads((Path(a.campaign) / "summary.json").read_text())["campaign"]["design"]
        c0 = net_coupling(design)

        def ratio(r):
            return net_coupling({k: float(r[k]) for k in ("m", "d", "kr", "Ixx", "Izz", "IR", "b")}) / c0
        lo = -float("inf") if a.coupling_min is None else a.coupling_min
        hi = float("inf") if a.coupling_max is None else a.coupling_max
        rows = [r for r in rows if lo <= ratio(r) < hi]
    rows = rows[:a.limit] if a.limit else rows
    jobs = []
    with Store(a.campaign) as st:
        plan = Plan.from_json(st.plan_json())
        for r in rows:
            k = int(r["flight"])
            row = st.flight(k)
            spec = row["spec"] if row else plan.spec(k)
            jobs.append((dict(spec, flight=k), names))
    totals = dict.fromkeys(names, 0)
    with Pool(a.workers) as pool:
        for out in pool.imap_unordered(fly_variants, jobs):
            print(json.dumps(out), flush=True)
            for v in names:
                totals[v] += out[v]
    what = "still successful" if a.successful else "recovered"
    print(f"{len(jobs)} {'successful' if a.successful else 'unsuccessful'} flights of {a.campaign}; "
          + ", ".join(f"{v}: {totals[v]} {what}" for v in names))


if __name__ == "__main__":
    main()
