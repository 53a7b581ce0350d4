"""Campaign statistics: success rates with Wilson intervals, metric percentiles,
the worst flights, the ranking of the dispersed quantities, grid feasibility.

Ranking method: the mutual information I(Q; S) between each drawn quantity Q
(binned into equal-count bins) and the outcome S (success or not), in bits,
with the Miller-Madow bias correction subtracted.  Why mutual information and
not a logistic-regression coefficient: a quantity can matter without a
monotone effect (a window of motor lags, a failure time at a bad phase of the
motion); mutual information sees any dependence of the outcome on the
quantity, needs no model of its shape, and, since the quantities are drawn
independently, each one's marginal information is its own effect.  Its units
(bits, at most H(S) <= 1) compare across quantities of different units.
"""
from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054   # standard normal 97.5 % quantile


def wilson(successes, n, z=Z95):
    """Wilson score interval of a binomial proportion [lo, hi] (n = 0: [0, 1])."""
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    # the interval always holds p; rounding alone would put an end 1e-19 past it
    return [min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))]


def equal_count_bins(x, n_bins):
    """Bin index of each x: up to ``n_bins`` bins of about equal counts (ties kept together)."""
    x = np.asarray(x, dtype=float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, n_bins + 1)))
    if edges.size < 2:
        return np.zeros(x.size, dtype=int), edges
    return np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2), edges


def mutual_information(x, s, n_bins=10):
    """I(binned x; s) in bits, Miller-Madow corrected (>= 0), and H(s)."""
    s = np.asarray(s, dtype=int)
    n = s.size
    bins, _ = equal_count_bins(x, n_bins)
    joint = np.zeros((bins.max() + 1, 2))
    np.add.at(joint, (bins, s), 1)
    p = joint / n
    px, ps = p.sum(1, keepdims=True), p.sum(0, keepdims=True)
    if np.count_nonzero(ps) < 2:
        return 0.0, 0.0   # one outcome only: nothing to tell apart (not the rounding of log2(1))
    nz = p > 0
    mi = float(np.sum(p[nz] * np.log2(p[nz] / (px @ ps)[nz])))
    # Miller-Madow: E[plug-in] - I ~ (Bx - 1)(Bs - 1) / (2 n ln 2)
    bias = (np.count_nonzero(px) - 1) * (np.count_nonzero(ps) - 1) / (2 * n * math.log(2))
    hs = -float(sum(q * math.log2(q) for q in ps.ravel() if q > 0))
    return max(0.0, mi - bias), hs


def varying(rows, key):
    vals = [r["drawn"][key] for r in rows if key in r["drawn"]]
    return len(vals) == len(rows) and len(set(vals)) > 1


def rank_quantities(rows, keys, n_bins=10):
    """Quantities by mutual information with the outcome, largest first."""
    s = np.array([r["success"] for r in rows], dtype=int)
    out = []
    for k in keys:
        if not rows or not varying(rows, k):
            continue
        if k == "detect_delay" and all(r["drawn"].get("detector") for r in rows):
            continue   # drawn, but the onboard detector decided: these flights never used it
        x = np.array([r["drawn"][k] for r in rows], dtype=float)
        mi, hs = mutual_information(x, s, n_bins)
        out.append({"quantity": k, "mutual_information_bits": mi,
                    "fraction_of_outcome_entropy": min(1.0, mi / hs) if hs > 0 else 0.0})
    out.sort(key=lambda e: (-e["mutual_information_bits"], e["quantity"]))
    return out


def success_table(rows, scenarios, rotors):
    """{scenario: {rotor: {n, successes, rate, wilson95, errors}}}; error flights are not in n."""
    table = {}
    for s in scenarios:
        table[s] = {}
        for j in rotors:
            mine = [r for r in rows if r["scenario"] == s and r["rotor"] == j]
            flown = [r for r in mine if r["status"] != "error"]
            k = sum(bool(r["success"]) for r in flown)
            table[s][str(j)] = {"n": len(flown), "successes": k,
                                "rate": k / len(flown) if flown else None,
                                "wilson95": wilson(k, len(flown)), "errors": len(mine) - len(flown)}
    return table


PERCENTILES = (1, 5, 25, 50, 75, 95, 99)


def percentiles(rows, metric_names):
    """{metric: {min, p1..p99, max, n}} over the flights that report the metric."""
    out = {}
    for m in metric_names:
        v = np.array([r["metrics"][m] for r in rows if r["metrics"].get(m) is not None], dtype=float)
        if v.size == 0:
            continue
        q = np.percentile(v, PERCENTILES)
        out[m] = {"n": int(v.size), "min": float(v.min()),
                  **{f"p{p}": float(x) for p, x in zip(PERCENTILES, q)}, "max": float(v.max())}
    return out


# the metric that ranks flights from best to worst, per scenario
BADNESS = {"failure": "final_position_error_m", "outer": "max_position_error_last_10s_m",
           "inner": "max_abs_last_5s.phi", "healthy": "max_tilt"}


def worst_flights(rows, scenario, count=10):
    """Errors first, then lost control or crashed, then the largest criterion error."""
    def key(r):
        m = r["metrics"].get(BADNESS[scenario])
        return (r["status"] == "error", r["status"] not in ("ok", "error"), -np.inf if m is None else m)
    worst = sorted(rows, key=key, reverse=True)[:count]
    return [{"flight": r["flight"], "rotor": r["rotor"], "status": r["status"], "success": r["success"],
             BADNESS[scenario]: r["metrics"].get(BADNESS[scenario]), "drawn": r["drawn"],
             **({"error": r["error"]} if r.get("error") else {})} for r in worst]


def grid_feasibility(rows, grid):
    """Per grid point: success rate over the flights there (all rotors pooled)."""
    keys = [k for k, _ in grid]
    cells = {}
    for r in rows:
        if r["status"] == "error" or any(k not in r["drawn"] for k in keys):
            continue   # (a flight that does not fly the grid's quantity is on no grid point)
        pt = tuple(r["drawn"][k] for k in keys)
        c = cells.setdefault(pt, [0, 0])
        c[0] += bool(r["success"])
        c[1] += 1
    return [{"point": dict(zip(keys, pt)), "n": n, "successes": k, "rate": k / n, "wilson95": wilson(k, n)}
            for pt, (k, n) in sorted(cells.items())]
