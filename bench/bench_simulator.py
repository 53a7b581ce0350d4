"""Wall time of the verification-model flight: compiled loop vs a Python loop.

Both fly the same closed loop (RK4 at 0.5 ms, controller at 1 kHz, actuator
model, generated law); the Python loop calls the same compiled functions
through the runtime, one call at a time.  Medians of repeats, seconds of wall
time per second of flight, side by side in one run.
Usage: python bench/bench_simulator.py
"""
from __future__ import annotations

import statistics
import time

import numpy as np


def python_loop_flight(case, ctl, seconds, dt=5e-4):
    """The same loop as csrc/sim.c, written in Python over runtime calls (no Hanus, no limits
    beyond clamping: a lower bound on what a Python loop costs)."""
    lib = case.library
    plant = lib.function("plant")
    p = case.params
    x = np.array([0.075, 0.025, 0.1, 0.03, 0.02, 2.7, 5, 5, 5, 0, 0, 0])
    xs = [np.zeros(max(M[0].shape[0], 1)) for M in (ctl.W2, ctl.Ks, ctl.W1h)]
    f = case.allocation(case.u_eq)
    steps = int(round(ctl.Ts / dt))
    for _k in range(int(round(seconds / ctl.Ts))):
        xh = np.array([x[0], x[1], x[3], x[4], x[5] - case.r_bar])
        y = xh[[0, 1, 4]]
        def step(block, st, inp):
            A, B, C, D = block
            n = A.shape[0]
            out = C @ st[:n] + D @ inp
            st[:n] = A @ st[:n] + B @ inp
            return out

        us = step(ctl.Ks, xs[1], step(ctl.W2, xs[0], y))
        Ah, Bh, C, D = ctl.W1h
        v = C @ xs[2][:Ah.shape[0]] + D @ us
        xs[2][:Ah.shape[0]] = Ah @ xs[2][:Ah.shape[0]] + Bh @ v
        u = case.robust_linearizing_law(xh, v)
        f = np.clip(case.allocation(u), 0, 5)
        for _s in range(steps):
            k1 = plant(x, f, p)
            k2 = plant(x + 0.5 * dt * k1, f, p)
            k3 = plant(x + 0.5 * dt * k2, f, p)
            k4 = plant(x + dt * k3, f, p)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def main():
    from rotorloss import FailureCase
    from rotorloss.scenarios import run_inner
    from rotorloss.simulator import Simulator
    print("verification-model flight, 0.5 ms RK4 steps, 1 kHz controller; wall seconds per "
          "flight second (median of 7), this machine")
    print(f"{'rotor':<6}{'compiled loop (60 s)':>24}{'Python loop (1 s)':>22}{'ratio':>10}")
    for j in (1, 2, 3, 4):
        case = FailureCase(j)
        sim = Simulator(case, inner="full", dt=5e-4)   # the Python loop's step
        c = []
        for _ in range(7):
            t0 = time.perf_counter()
            run_inner(case, duration=60.0, sim=sim)
            c.append((time.perf_counter() - t0) / 60.0)
        py = []
        for _ in range(3):
            t0 = time.perf_counter()
            python_loop_flight(case, sim.controller, 1.0)
            py.append(time.perf_counter() - t0)
        cm, pm = statistics.median(c), statistics.median(py)
        print(f"{j:<6}{cm * 1e3:>20.2f} ms{pm:>20.2f} s{pm / cm:>10.0f}")


if __name__ == "__main__":
    main()
