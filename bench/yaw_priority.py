"""What the healthy mixer's yaw-last priority costs a yawing vehicle.

The healthy law saturates its command by priority (NominalDesign.mixer =
"priority", PX4's mixer order): the collective and the two tilt torques
first, yaw last, so whenever the tilt torques saturate a rotor the yaw
torque gives way.  The alternative, "clip", clips each rotor on its own
(yaw kept as far as the rotor's own range allows, the tilt and collective
distorted).  This bench flies the healthy vehicle out of a yawing start,
a spin r0 about its vertical axis, together with a roll offset and a
sideways position offset that make the tilt torques saturate the rotors
at the start, with each mixer, and measures how long the yaw takes to come
back, what the attitude and position do meanwhile, and whether the
detector raises a false alarm (the onboard detector runs, as in the
healthy campaigns).

Two worlds: the paper's vehicle in an ideal world, and ``--draws N`` draws
of the tolerance10 preset (true vehicle within +-10 %, MEMS sensor world;
the same draws with both mixers).  Flights of 20 s, the target 0.0, 0.0, 2.0
(the healthy scenario's, no later position steps).

Usage::

    .venv/bin/python bench/yaw_priority.py [--draws 20] [--duration 20]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import statistics

import numpy as np

from rotorloss import scenarios as sc
from rotorloss.failure_case import FailureCase
from rotorloss.metrics import settled_after
from rotorloss.outer_design import NominalDesign

STARTS = [  # (r0 rad/s, phi0 rad, dx m)
    (1.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0),
    (1.0, 0.3, 3.0), (3.0, 0.3, 3.0), (6.0, 0.3, 3.0),
    (3.0, 0.6, 5.0), (6.0, 0.6, 5.0),
]


def fly(mixer, r0, phi0, dx, duration, true_vehicle=None, world=None):
    case = FailureCase(1)
    kw = {}
    if true_vehicle is not None:
        kw = {"true_vehicle": true_vehicle, "world": world}
    sim = sc.outer_simulator(case, nominal_design=dataclasses.replace(NominalDesign(), mixer=mixer), **kw)
    x0 = sc.failure_initial_state()
    x0[0], x0[5], x0[6] = phi0, r0, x0[6] + dx
    r, _ = sc.run_healthy(case, duration=duration, x0=x0, sim=sim, steps=())
    t = r.t
    v = r.design_vehicle or r.vehicle   # the controller's limits: its commands saturate there
    f = np.stack([r[f"f{j}_cmd"] for j in range(1, 5)], axis=1)
    sat = np.any((f >= v.f_max - 1e-9) | (f <= v.f_min + 1e-9), axis=1)
    dt = np.diff(t, append=t[-1])
    yaw_err = np.abs((r["psi"] - x0[2] + math.pi) % (2 * math.pi) - math.pi)
    err = np.sqrt((r["x"] - sc.FAILURE_TARGET[0]) ** 2 + (r["y"] - sc.FAILURE_TARGET[1]) ** 2
                  + (r["z"] - sc.FAILURE_TARGET[2]) ** 2)
    return {
        "status": r.status,
        "false_alarm": bool(r.summary.get("declared_rotor")),
        "declared_at_s": r.summary.get("declared_at"),
        "spin_stopped_s": settled_after(t, np.abs(r["r"]) < 0.05),
        "heading_back_s": settled_after(t, yaw_err < 0.05),
        "level_s": settled_after(t, np.maximum(np.abs(r["phi"]), np.abs(r["theta"])) < 0.02),
        "position_s": settled_after(t, err < 0.1),
        "saturated_s": float(np.sum(dt[sat])),
        "max_tilt": float(np.max(np.maximum(np.abs(r["phi"]), np.abs(r["theta"])))),
        "alt_lost_m": float(max(0.0, sc.FAILURE_TARGET[2] - np.min(r["z"]))),
    }


def fmt(x, unit="s"):
    return "never" if x is None else f"{x:.2f} {unit}" if unit else f"{x:.2f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=20, help="tolerance10 draws per start (0: none)")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args(argv)

    print(f"Ideal world, the paper's vehicle, healthy flight of {args.duration:g} s from a yawing start")
    head = ("r0", "phi0", "dx", "mixer", "status", "alarm", "spin<0.05", "heading<0.05", "level<0.02",
            "within 0.1 m", "a command saturated", "max tilt", "alt lost")
    print(" | ".join(head))
    for r0, phi0, dx in STARTS:
        for mixer in ("priority", "clip"):
            m = fly(mixer, r0, phi0, dx, args.duration)
            print(" | ".join([f"{r0:g}", f"{phi0:g}", f"{dx:g}", mixer, m["status"], str(m["false_alarm"]),
                              fmt(m["spin_stopped_s"]), fmt(m["heading_back_s"]), fmt(m["level_s"]),
                              fmt(m["position_s"]), fmt(m["saturated_s"]), f"{m['max_tilt']:.2f} rad",
                              f"{m['alt_lost_m']:.2f} m"]))
    if args.draws <= 0:
        return
    from rotorloss.campaign import dispersions as dsp
    from rotorloss.campaign import flight as fl
    from rotorloss.campaign.plan import Plan
    plan = Plan(scenarios=["healthy"], rotors=[1], n=args.draws, seed=args.seed, duration=args.duration,
                dispersions=dsp.load("tolerance10"))
    print(f"\ntolerance10: {args.draws} draws (seed {args.seed}; true vehicle and sensor world), "
          "the same draws with both mixers; medians over the draws without a false alarm, 'never' "
          "counted as the flight's end; a lost flight's saturated time ends with it")
    print(" | ".join(("r0", "phi0", "dx", "mixer", "ok, healthy throughout", "alarms", "spin<0.05", "heading<0.05",
                      "within 0.1 m", "a command saturated", "max tilt")))
    for r0, phi0, dx in STARTS:
        for mixer in ("priority", "clip"):
            rows = []
            for k in range(args.draws):
                spec = plan.spec(k)
                true = fl._vehicle(spec["true_vehicle"])
                rows.append(fly(mixer, r0, phi0, dx, args.duration, true_vehicle=true,
                                world=dict(spec["world"])))
            for k, m in enumerate(rows):
                if m["false_alarm"]:
                    print(f"  (draw {k}, {mixer}: false alarm at {m['declared_at_s']:.3f} s)")
            # a false alarm hands the flight to the fault-tolerant loops: no longer the healthy
            # mixer's flight, so it is counted apart and left out of the medians
            kept = [m for m in rows if not m["false_alarm"]] or rows
            med = lambda key: statistics.median(args.duration if m[key] is None else m[key] for m in kept)
            print(" | ".join([f"{r0:g}", f"{phi0:g}", f"{dx:g}", mixer,
                              f"{sum(m['status'] == 'ok' and not m['false_alarm'] for m in rows)}/{len(rows)}",
                              str(sum(m["false_alarm"] for m in rows)),
                              f"{med('spin_stopped_s'):.2f} s", f"{med('heading_back_s'):.2f} s",
                              f"{med('position_s'):.2f} s", f"{med('saturated_s'):.2f} s",
                              f"{statistics.median(m['max_tilt'] for m in rows):.2f} rad"]))


if __name__ == "__main__":
    main()
