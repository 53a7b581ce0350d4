"""The world's integration: how far each motor model and RK4 step flies from the continuous one.

The motors follow df/dt = clamp((c - f) / tau, -R, R) under the command c held
over a controller sample.  Two ways to integrate the vehicle with them:

* ``exact`` (the default): the thrust in closed form, each RK4 stage reading the
  thrust of its own time (csrc/world.c);
* ``staircase`` (the model before): the thrust moved once per RK4 step and held
  by the plant over the step, first order in the step.

Each flight (a 60 s failure flight from the hover, every rotor, the late
report 0.1 s after a failure at 2 s, ideal sensors) is compared with the exact
motors at a step of 1/16 ms: the largest attitude (rad) and position (m)
difference over the flight and the difference of the final position error,
with the CPU time of one flight (median of 3) side by side.

Usage: python bench/integration_study.py [--taus 0,0.015,0.03] [--rotors 1,2,3,4]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SCHEMES = (("staircase", 5e-4, "staircase 0.5 ms (before)"), ("staircase", 1.25e-4, "staircase 0.125 ms"),
           ("exact", 1e-3, "exact 1 ms (default)"), ("exact", 5e-4, "exact 0.5 ms"))
REFERENCE = ("exact", 1e-3 / 16)


def fly(rotor, motors, dt, tau):
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case, dt=dt, motors=motors, world={"tau_motor": tau})
    x0 = sc.failure_initial_state()
    times = []
    for _ in range(3):
        t0 = time.process_time()
        r = sim.run(60.0, x0=x0, outer={"target": tuple(x0[6:9])},
                    failure={"t_fail": 2.0, "detect_delay": 0.1})
        times.append(time.process_time() - t0)
    return r, statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--taus", default="0,0.015,0.03", help="motor time constants (s), comma-separated")
    ap.add_argument("--rotors", default="1,2,3,4")
    args = ap.parse_args(argv)
    taus = [float(v) for v in args.taus.split(",")]
    rotors = [int(v) for v in args.rotors.split(",")]
    print("60 s failure flights (late report, ideal sensors) against the exact motors at 1/16 ms")
    print(f"{'tau':>6} {'rotor':>5}  {'scheme':<26}{'max |d att|':>13}{'max |d pos|':>13}"
          f"{'d final err':>13}{'CPU/flight':>12}")
    worst = {label: [0.0, 0.0] for _m, _d, label in SCHEMES}
    for tau in taus:
        for j in rotors:
            ref, _ = fly(j, *REFERENCE, tau)
            e_ref = ref.summary["final_error"]
            for motors, dt, label in SCHEMES:
                r, cpu = fly(j, motors, dt, tau)
                n = min(len(r.log), len(ref.log))
                d_att = float(np.max(np.abs(r.log[:n, 1:4] - ref.log[:n, 1:4])))
                d_pos = float(np.max(np.abs(r.log[:n, 7:10] - ref.log[:n, 7:10])))
                worst[label] = [max(worst[label][0], d_att), max(worst[label][1], d_pos)]
                print(f"{1e3 * tau:>4.0f}ms {j:>5}  {label:<26}{d_att:>13.2e}{d_pos:>13.2e}"
                      f"{r.summary['final_error'] - e_ref:>+13.1e}{1e3 * cpu:>10.1f}ms")
    print("worst over the flights:")
    for label, (a, p) in worst.items():
        print(f"  {label:<26} attitude {a:.2e} rad, position {p:.2e} m")


if __name__ == "__main__":
    main()
