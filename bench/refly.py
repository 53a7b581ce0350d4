"""Re-fly a selection of a campaign's flights with the code on PYTHONPATH.

The same true vehicle, world, noise seed and scenario as in the campaign's
store, optionally with scenario values overridden (``--set climb=1.0``):
what a change to the controller, or a different flight condition at the
failure, does to exactly those flights (docs/robustness.md, "What is left").

Usage:
    python bench/refly.py CAMPAIGN_DIR [--rotor J] [--tau-min S] [--rho-min R] [--coupling-max C]
                          [--only-failed] [--limit N] [--set KEY=VALUE ...] [--oracle-kappa]
                          [--kappa-error SIGMA] [--kappa-levels L1,L2,...] [--oracle-fmax]
                          [--by-envelope] [--dump FILE] [--workers N]

(``--rho-min``: only flights whose true hover spin over the design's, rho =
(m d / k_r)_true / (m d / k_r)_design, is at least R; ``--coupling-max``:
only those whose net gyroscopic coupling of the true hover over the
design's, bench/spin_ratio_envelope.py's net_coupling, is below C.)

``--oracle-kappa`` is an oracle, not a controller: each flight's controller
is designed on the campaign's design vehicle with I_R set so that the
blades' coefficient kappa = -I_R / (I_xx sqrt b) its inner loop is designed
with is the true vehicle's (everything else as designed; the design's own
``OuterLoopDesign.gyro_scale`` of the home design, nearest rho = 1, is
divided out, so the same option means the same home design on every commit;
a per-design scale keeps the other designs' ratios to it): what a controller that had identified kappa
before the hand-over would fly (bench/coupling_identification.py asks
whether it can).  ``--oracle-fmax`` is an oracle too: each flight's
controller is designed on the design vehicle with the true vehicle's f_max,
so that its actuator model, its clamp and (with
``OuterLoopDesign.torque_priority``) its working pair's shift know the true
thrust ceiling (docs/robustness.md, "What a known thrust ceiling is worth").
``--dump FILE`` writes each re-flown flight's success (JSON, flight index ->
0/1).  ``--kappa-levels`` rounds the true kappa / kappa_design to
the nearest of a few levels (in log): what a schedule over that many kappa
designs, with the right one chosen, would fly; one level designs every
flight alike.  ``--kappa-error SIGMA`` (instead) gives the design the true
kappa times (1 + SIGMA z), z standard normal drawn from the flight's index,
clipped at 0.1: what an estimate of that rms accuracy would fly.  ``--by-envelope`` also prints the successes before and
now by the true draw's net coupling c / c_design and hover-spin ratio rho.

Prints the successes before (the campaign's) and now, and how many flights
changed outcome either way.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coupling_identification import kappa_of  # noqa: E402
from spin_ratio_envelope import net_coupling  # noqa: E402

_PARAMS = ("m", "d", "kr", "Ixx", "Izz", "IR", "b")


def _design(campaign):
    """The campaign's design vehicle (its summary.json)."""
    return json.loads((Path(campaign) / "summary.json").read_text())["campaign"]["design"]


def _coupling(r, design):
    """c / c_design of a flights.csv row's true vehicle."""
    return net_coupling({k: float(r[k]) for k in _PARAMS}) / net_coupling(design)


def _fly(spec):
    from rotorloss.campaign import flight as fl
    row = fl.fly(spec)
    return spec["flight"], int(bool(row["success"])), row["status"]


def envelope_bin(r, design):
    """(coupling class, rho class) of a flights.csv row: c / c_design < 0, 0-0.2,
    0.2-2, > 2; rho < 0.75, 0.75-1.3, > 1.3."""
    c = _coupling(r, design)
    rho = float(r["m"]) * float(r["d"]) / float(r["kr"]) / (design["m"] * design["d"] / design["kr"])
    cc = "c < 0" if c < 0 else "0 <= c < 0.2" if c < 0.2 else "0.2 <= c <= 2" if c <= 2 else "c > 2"
    rc = "rho < 0.75" if rho < 0.75 else "rho > 1.3" if rho > 1.3 else "0.75 <= rho <= 1.3"
    return cc, rc


def _override(spec, sets):
    values = dict(spec["scenario_values"])
    for kv in sets:
        key, _, value = kv.partition("=")
        values[key] = float(value)
    return dict(spec, scenario_values=values)


def _home_gyro_scale(outer):
    """The blades' scale of the design nearest rho = 1 (the home design; the
    others' scales keep their ratios to it), 1.0 on commits without one."""
    if not hasattr(outer, "gyro_scale"):
        return 1.0
    scales = outer.gyro_scales() if hasattr(outer, "gyro_scales") else (outer.gyro_scale,) * len(outer.schedule)
    return min(zip(outer.schedule, scales), key=lambda rs: abs(rs[0] - 1.0))[1]


def oracle_kappa(spec, error=0.0, levels=None):
    """The spec with the design vehicle's I_R such that the inner loop is
    designed with the true vehicle's kappa (the controller's gyro_scale
    divided out), rounded to the nearest of ``levels`` (ratios to the
    design's kappa, in log), or times (1 + error z), z standard normal drawn
    from the flight's index, clipped at 0.1."""
    from rotorloss.outer_design import controller_designs
    d, v = dict(spec["design_vehicle"]), spec["true_vehicle"]
    ratio = kappa_of(v) / kappa_of(d)
    if levels:
        ratio = min(levels, key=lambda lv: abs(math.log(lv / ratio)))
    if error:
        ratio *= max(0.1, 1.0 + error * np.random.default_rng(spec["flight"]).standard_normal())
    outer, _nominal = controller_designs(spec.get("controller", "robust"))
    d["IR"] = d["IR"] * ratio / _home_gyro_scale(outer)
    return dict(spec, design_vehicle=d)


def oracle_fmax(spec):
    """The spec with the design vehicle's f_max the true vehicle's (an oracle)."""
    d = dict(spec["design_vehicle"], f_max=spec["true_vehicle"]["f_max"])
    return dict(spec, design_vehicle=d)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("campaign")
    p.add_argument("--rotor", type=int, choices=(1, 2, 3, 4))
    p.add_argument("--tau-min", type=float, default=None, help="only flights with tau_motor >= S")
    p.add_argument("--rho-min", type=float, default=None, help="only flights with rho >= R")
    p.add_argument("--coupling-max", type=float, default=None, help="only flights with c / c_design < C")
    p.add_argument("--oracle-kappa", action="store_true",
                   help="design each flight's controller with the true blades' coefficient (an oracle)")
    p.add_argument("--kappa-error", type=float, default=0.0, metavar="SIGMA",
                   help="with --oracle-kappa: a relative error of rms SIGMA on the design's kappa")
    p.add_argument("--kappa-levels", default=None, metavar="L1,L2,...",
                   help="with --oracle-kappa: the nearest of these kappa / kappa_design levels")
    p.add_argument("--oracle-fmax", action="store_true",
                   help="design each flight's controller with the true vehicle's f_max (an oracle)")
    p.add_argument("--dump", metavar="FILE", help="write each re-flown flight's success (JSON)")
    p.add_argument("--by-envelope", action="store_true",
                   help="also print successes by the true coupling and hover-spin classes")
    p.add_argument("--only-failed", action="store_true")
    p.add_argument("--limit", type=int)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value of every flight (e.g. climb=1.0, dz=3.5)")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    levels = None
    if a.kappa_levels is not None:
        try:
            levels = [float(x) for x in a.kappa_levels.split(",")]
        except ValueError:
            levels = []
        if not levels or not all(math.isfinite(x) and x > 0 for x in levels):
            p.error(f"--kappa-levels takes positive numbers L1,L2,..., got {a.kappa_levels!r}")
    if not (math.isfinite(a.kappa_error) and a.kappa_error >= 0):
        p.error(f"--kappa-error must be a finite number >= 0, got {a.kappa_error!r}")
    if (a.kappa_error or levels) and not a.oracle_kappa:
        p.error("--kappa-error and --kappa-levels need --oracle-kappa")
    if a.kappa_error and levels:
        p.error("--kappa-error and --kappa-levels are alternatives: give one")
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
        design = _design(a.campaign)
        rho0 = design["m"] * design["d"] / design["kr"]
        rows = [r for r in rows if float(r["m"]) * float(r["d"]) / float(r["kr"]) / rho0 >= a.rho_min]
    if a.coupling_max is not None:
        design = _design(a.campaign)
        rows = [r for r in rows if _coupling(r, design) < a.coupling_max]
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
            spec = _override(dict(spec, flight=k), a.set)
            if a.oracle_fmax:
                spec = oracle_fmax(spec)
            jobs.append(oracle_kappa(spec, a.kappa_error, levels) if a.oracle_kappa else spec)
    now = {}
    with Pool(a.workers) as pool:
        for k, ok, _status in pool.imap_unordered(_fly, jobs):
            now[k] = ok
    if a.dump:  # written whole or not at all
        from rotorloss.outputs import atomic_path
        with atomic_path(a.dump) as tmp:
            tmp.write_text(json.dumps({str(k): now[k] for k in sorted(now)}))
    fixed = sum(1 for k in now if now[k] and not before[k])
    broken = sum(1 for k in now if before[k] and not now[k])
    if a.by_envelope:
        design = _design(a.campaign)
        bins = {}
        for r in rows:
            b = bins.setdefault(envelope_bin(r, design), [0, 0, 0])
            k = int(r["flight"])
            b[0] += 1
            b[1] += before[k]
            b[2] += now[k]
        print(f"{'coupling c / c_design':<23}{'hover spin':<20}{'flights':>8}{'before':>9}{'now':>9}")
        for key in sorted(bins):
            n, b0, b1 = bins[key]
            print(f"{key[0]:<23}{key[1]:<20}{n:>8}{b0:>9}{b1:>9}")
    oracle = "the oracle's kappa"
    if a.kappa_error:
        oracle += f" with a {a.kappa_error:g} rms error"
    if levels:
        oracle += f" at the nearest of {','.join(f'{x:g}' for x in levels)}"
    changes = a.set + ([oracle] if a.oracle_kappa else []) + (["the true f_max"] if a.oracle_fmax else [])
    print(f"{len(now)} flights of {a.campaign}{' with ' + ', '.join(changes) if changes else ''}: "
          f"successes before {sum(before.values())}, now {sum(now.values())} "
          f"({fixed} fixed, {broken} broken)")


if __name__ == "__main__":
    main()
