"""Campaign figures (PNG + SVG): success against each quantity, the two
quantities that matter most against each other, metric histograms, and the
feasibility map of a grid campaign."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .analysis import equal_count_bins, varying, wilson


def _label(key):
    """A quantity with its unit, from the vehicle's and the dispersions' tables."""
    from ..vehicle import PARAMETER_TABLE
    from .dispersions import SCENARIO_KEYS, WORLD_KEYS
    unit = (PARAMETER_TABLE[key].unit if key in PARAMETER_TABLE else
            WORLD_KEYS[key][1] if key in WORLD_KEYS else
            SCENARIO_KEYS[key][1] if key in SCENARIO_KEYS else
            "rad/s" if key.startswith("gyro_bias_") else "")
    return f"{key} ({unit})" if unit else key


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path):
    fig.savefig(path.with_suffix(".png"), dpi=120)
    fig.savefig(path.with_suffix(".svg"))
    _plt().close(fig)


def _panels(n, size=3.0):
    plt = _plt()
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, ax = plt.subplots(rows, cols, figsize=(size * cols + 0.5, size * 0.85 * rows + 0.6), squeeze=False)
    for a in ax.ravel()[n:]:
        a.set_visible(False)
    return fig, ax.ravel()


def success_vs_quantities(rows, keys, scenario, path, n_bins=8):
    """Binned success rate (equal-count bins) with Wilson 95 % bars, one panel per quantity."""
    keys = [k for k in keys if varying(rows, k)]
    if not keys:
        return False
    fig, ax = _panels(len(keys))
    s = np.array([bool(r["success"]) for r in rows])
    for a, k in zip(ax, keys):
        x = np.array([r["drawn"][k] for r in rows], dtype=float)
        b, _ = equal_count_bins(x, n_bins)
        centres, rate, lo, hi = [], [], [], []
        for i in range(b.max() + 1):
            inside = b == i
            n, m = int(inside.sum()), int(s[inside].sum())
            if n == 0:
                continue
            w = wilson(m, n)
            centres.append(float(np.median(x[inside])))
            rate.append(m / n)
            # the interval holds the rate; rounding can put an end 1e-17 past it
            lo.append(max(0.0, m / n - w[0]))
            hi.append(max(0.0, w[1] - m / n))
        a.errorbar(centres, rate, yerr=[lo, hi], fmt="o-", ms=3, capsize=2)
        a.set_ylim(-0.05, 1.05)
        a.set_xlabel(_label(k))
        a.set_ylabel("success rate")
        a.grid(alpha=0.3)
    fig.suptitle(f"{scenario}: success against each dispersed quantity (Wilson 95 %)")
    fig.tight_layout()
    _save(fig, path)
    return True


def top_two(rows, ranking, scenario, path):
    """The two highest-ranked quantities against each other, coloured by outcome."""
    if len(ranking) < 2:
        return False
    plt = _plt()
    kx, ky = ranking[0]["quantity"], ranking[1]["quantity"]
    fig, ax = plt.subplots(figsize=(6, 5))
    for label, sel, colour in (("success", lambda r: r["success"], "tab:green"),
                               ("failure", lambda r: not r["success"], "tab:red")):
        pts = [(r["drawn"][kx], r["drawn"][ky]) for r in rows if sel(r)]
        if pts:
            p = np.array(pts, dtype=float)
            ax.scatter(p[:, 0], p[:, 1], s=8, c=colour, label=f"{label} ({len(pts)})", alpha=0.7)
    ax.set_xlabel(_label(kx))
    ax.set_ylabel(_label(ky))
    ax.legend()
    ax.set_title(f"{scenario}: the two quantities with the most\ninformation on the outcome", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return True


def histograms(rows, metrics, scenario, path):
    metrics = [m for m in metrics if any(r["metrics"].get(m) is not None for r in rows)]
    if not metrics:
        return False
    fig, ax = _panels(len(metrics))
    for a, m in zip(ax, metrics):
        v = np.array([r["metrics"][m] for r in rows if r["metrics"].get(m) is not None], dtype=float)
        a.hist(v, bins=30, color="tab:blue", alpha=0.8)
        a.set_xlabel(m, fontsize=8)
        a.set_ylabel("flights")
    fig.suptitle(f"{scenario}: metric distributions ({len(rows)} flights)")
    fig.tight_layout()
    _save(fig, path)
    return True


def feasibility_map(cells, grid, scenario, path, rotors=(1, 2, 3, 4), pair_hover=None):
    """Success rate over the grid: a heat map for two grid quantities (rates
    pooled over any further ones), a line with Wilson bars for one.  With
    f_max on the grid and ``pair_hover`` (m g / 2 of the design vehicle),
    the sizing rule is drawn where it lies: the two working rotors of a
    failure must at least hold the vehicle, 2 f_max >= m g."""
    plt = _plt()
    keys = [k for k, _ in grid]
    fig, ax = plt.subplots(figsize=(6.5, 5))
    if len(keys) == 1:
        k = keys[0]
        x = [c["point"][k] for c in cells]
        r = [c["rate"] for c in cells]
        ax.errorbar(x, r, yerr=[[max(0.0, c["rate"] - c["wilson95"][0]) for c in cells],
                                [max(0.0, c["wilson95"][1] - c["rate"]) for c in cells]], fmt="o-", capsize=2)
        ax.set_xlabel(_label(k))
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.05, 1.05)
    else:
        (kx, vx), (ky, vy) = grid[0], grid[1]
        succ, tot = np.zeros((len(vy), len(vx))), np.zeros((len(vy), len(vx)))
        for c in cells:
            i, j = vy.index(c["point"][ky]), vx.index(c["point"][kx])
            succ[i, j] += c["successes"]
            tot[i, j] += c["n"]
        rate = np.where(tot > 0, succ / np.maximum(tot, 1), np.nan)
        dx = (vx[1] - vx[0]) / 2 if len(vx) > 1 else 0.5
        dy = (vy[1] - vy[0]) / 2 if len(vy) > 1 else 0.5
        im = ax.imshow(rate, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn",
                       extent=(vx[0] - dx, vx[-1] + dx, vy[0] - dy, vy[-1] + dy))
        fig.colorbar(im, ax=ax, label="success rate")
        ax.set_xlabel(_label(kx))
        ax.set_ylabel(_label(ky))
    if pair_hover is not None and "f_max" in keys[:2]:
        draw = ax.axvline if keys[0] == "f_max" else ax.axhline
        draw(pair_hover, color="k", ls="--", lw=1.2,
             label=f"2 f_max = m g: f_max = {pair_hover:.3g} N (the working pair holds the weight)")
        ax.legend(loc="best", fontsize=8)
    which = f"rotor {rotors[0]}" if len(rotors) == 1 else f"rotors {', '.join(map(str, rotors))} pooled"
    ax.set_title(f"{scenario}: feasibility map ({which})", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    return True
