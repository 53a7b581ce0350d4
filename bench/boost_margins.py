"""Phase margin of the healthy attitude loop's boost against motor lag.

The healthy law's feedback linearization leaves each tilt axis a double
integrator; the boost closes it with w = -kp e - kd e'.  The motors add a
first-order lag 1 / (tau s + 1) and the controller a delay T (one sample of
sensor latency and half a sample of zero-order hold at 1 kHz: 1.5 ms), so

    L(s) = (kp + kd s) / (s^2 (tau s + 1)) * exp(-s T).

Printed: crossover and phase margin for each (kp, kd) and motor lag, on four
working rotors (after a rotor stops, the lost axis has half this gain, and
more margin).  The candidates are those docs/robustness.md ("The healthy law
before the hand-over") compares.

Usage: python bench/boost_margins.py [--delay 0.0015]
"""
from __future__ import annotations

import argparse

import numpy as np

CANDIDATES = [  # (label, kp, kd)
    ("the healthy loop, 15 rad/s critically damped", 225.0, 30.0),
    ("the boost before: 30 rad/s critically damped", 900.0, 60.0),
    ("40 rad/s critically damped", 1600.0, 80.0),
    ("50 rad/s critically damped", 2500.0, 100.0),
    ("kp 400, kd 100", 400.0, 100.0),
    ("kp 900, kd 120", 900.0, 120.0),
    ("the boost now: kp 30^2, damping 2.5 (kd 150)", 900.0, 150.0),
]
LAGS = (0.0, 0.015, 0.03)


def margin(kp, kd, tau, delay, w=np.logspace(-1, 4, 400001)):
    """(crossover rad/s, phase margin deg) of L at its first unit-gain crossing."""
    s = 1j * w
    L = (kp + kd * s) / (s ** 2 * (tau * s + 1.0)) * np.exp(-s * delay)
    i = int(np.argmax(np.abs(L) < 1.0))          # |L| falls through 1 once (a type-2 loop)
    phase = np.angle(L[i], deg=True)             # in (-180, 180]: -180 + margin
    return w[i], 180.0 + phase if phase <= 0 else phase - 180.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delay", type=float, default=0.0015, help="s (default 1.5 ms)")
    args = ap.parse_args(argv)
    head = "".join(f"{f'tau {1e3 * t:g} ms':>22}" for t in LAGS)
    print(f"{'(kp, kd)':<48}{head}")
    for label, kp, kd in CANDIDATES:
        cells = []
        for tau in LAGS:
            wc, pm = margin(kp, kd, tau, args.delay)
            cells.append(f"{wc:>8.0f} rad/s {pm:>6.1f} deg")
        print(f"{label:<48}" + "".join(f"{c:>22}" for c in cells))


if __name__ == "__main__":
    main()
