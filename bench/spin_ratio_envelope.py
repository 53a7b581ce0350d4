"""Campaign success against the spin-thrust ratio m d / k_r of the true vehicle.

The spinning hover of the failure case needs r_bar = m g d / k_r (the yaw
torque k_r r balances the drag torque d u_f of the thrust m g).  The
controller knows the design vehicle's r_bar; the true vehicle's differs by
the factor

    rho = (m / m0) (d / d0) / (k_r / k_r0),

which the campaigns' sensitivity ranking points to (m, d, k_r on top).  This
script reads campaign folders (DIR/flights.csv), bins the flights by rho and
prints and plots the success fraction per bin with its Wilson 95 % interval.

``--coupling`` bins by the net gyroscopic coupling of the true hover
instead, relative to the design vehicle's,

    c = (I_zz - I_xx) r_hover - I_R 2 sqrt(m g / (2 b)),   r_hover = m g d / k_r,

the body's own p-q coupling minus the working pair's blade momentum (Eq. 5),
which turns against the spin (docs/robustness.md).

Usage::

    .venv/bin/python bench/spin_ratio_envelope.py DIR [DIR ...] [--coupling]
        [--figure docs/figures/spin_ratio_envelope.png]
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from rotorloss.campaign.analysis import wilson


def net_coupling(v):
    """(I_zz - I_xx) m g d / k_r - I_R 2 sqrt(m g / (2 b)) of a vehicle (dict, N m s)."""
    g = v.get("g", 9.81)
    return ((v["Izz"] - v["Ixx"]) * v["m"] * g * v["d"] / v["kr"]
            - v["IR"] * 2.0 * np.sqrt(v["m"] * g / (2.0 * v["b"])))


def load(folder, coupling=False):
    """(quantity per flight, success per flight): rho, or c / c_design with ``coupling``."""
    folder = Path(folder)
    design = json.loads((folder / "summary.json").read_text())["campaign"]["design"]
    rho, ok = [], []
    with open(folder / "flights.csv") as fh:
        for r in csv.DictReader(fh):
            if coupling:
                v = {k: float(r[k]) for k in ("m", "d", "kr", "Ixx", "Izz", "IR", "b")}
                rho.append(net_coupling(v) / net_coupling(design))
            else:
                rho.append((float(r["m"]) / design["m"]) * (float(r["d"]) / design["d"])
                           / (float(r["kr"]) / design["kr"]))
            ok.append(r["success"] == "1")
    return np.array(rho), np.array(ok)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--edges", default="0.55,0.75,0.8,0.85,0.9,0.95,1.0,1.05,1.1,1.15,1.2,1.25,1.3,1.75",
                    help="bin edges of rho (comma-separated)")
    ap.add_argument("--coupling", action="store_true",
                    help="bin by the net gyroscopic coupling c / c_design instead of rho")
    ap.add_argument("--figure", default="docs/figures/spin_ratio_envelope.png")
    a = ap.parse_args(argv)
    if a.coupling and a.edges == ap.get_default("edges"):
        a.edges = "-2,0,0.2,0.4,0.6,0.8,1.0,1.2,1.4,1.6,2.0,4.0"
    edges = np.array([float(x) for x in a.edges.split(",")])
    what = "c / c_design" if a.coupling else "rho = (m/m0)(d/d0)/(kr/kr0)"
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for folder in a.dirs:
        rho, ok = load(folder, a.coupling)
        name = Path(folder).name
        print(f"\n{name}: {ok.sum()}/{ok.size} successful; by {what}")
        xs, ys, lo, hi = [], [], [], []
        for b0, b1 in zip(edges[:-1], edges[1:]):
            sel = (rho >= b0) & (rho < b1)
            n = int(sel.sum())
            if n == 0:
                continue
            m = int(ok[sel].sum())
            w = wilson(m, n)
            print(f"  [{b0:5.2f}, {b1:5.2f}): {m:4d}/{n:4d} = {100 * m / n:5.1f} % "
                  f"[{100 * w[0]:5.1f}, {100 * w[1]:5.1f}]")
            xs.append(float(np.median(rho[sel])))
            ys.append(m / n)
            lo.append(max(0.0, m / n - w[0]))   # Wilson bounds can miss p by rounding
            hi.append(max(0.0, w[1] - m / n))
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o-", ms=3, capsize=2, label=name)
    ax.set_xlabel("net gyroscopic coupling of the true hover / the design's" if a.coupling else
                  "true hover spin / design hover spin,  rho = (m/m0)(d/d0)/(k_r/k_r0)")
    ax.set_ylabel("success fraction (Wilson 95 %)")
    ax.axvline(1.0, color="k", lw=0.6)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_ylim(-0.03, 1.03)
    fig.tight_layout()
    Path(a.figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.figure, dpi=110)
    print(f"\nfigure: {a.figure}")


if __name__ == "__main__":
    main()
