"""Campaign outputs, written atomically: ``flights.csv``, ``summary.json``, ``figures/``.

Everything is written into a temporary directory inside DIR first and moved
into place with ``os.replace``: a reader never sees a half-written file.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
from pathlib import Path

from . import analysis as an
from . import figures as fg
from .flight import REPORTED, SUCCESS_CRITERIA

HEAD = ("flight", "seed", "scenario", "rotor", "status", "success")


GYRO_COLUMNS = ("gyro_bias_p", "gyro_bias_q", "gyro_bias_r")


def _drawn(spec):
    """A flight's drawn values, with the gyro bias per axis its world drew
    from the bound ``gyro_bias`` (simulator.gyro_bias_axes: the same draw)."""
    drawn = dict(spec["drawn"])
    world = spec.get("world", {})
    bound = world.get("gyro_bias", 0.0)
    if isinstance(bound, (int, float)) and not isinstance(bound, bool) and "seed" in world:
        from ..simulator import gyro_bias_axes
        drawn.update(zip(GYRO_COLUMNS, (float(b) for b in gyro_bias_axes(bound, world["seed"]))))
    return drawn


def drawn_columns(plan, rows):
    """The plan's drawn columns, and the gyro bias per axis when a flight had one."""
    biased = rows and all(c in r["drawn"] for r in rows for c in GYRO_COLUMNS) and \
        any(r["drawn"][c] != 0.0 for r in rows for c in GYRO_COLUMNS)
    return [*plan.columns(), *(GYRO_COLUMNS if biased else ())]


def analysis_rows(flights):
    """Stored flights -> flat rows (flight, scenario, rotor, status, success, drawn, metrics, ...)."""
    rows = []
    for f in flights:
        spec = f["spec"]
        rows.append({"flight": f["flight"], "seed": spec["seed"], "scenario": spec["scenario"],
                     "rotor": spec["rotor"], "status": f["status"], "success": f["success"],
                     "drawn": _drawn(spec), "metrics": f["result"].get("metrics", {}),
                     "reported": {k: f["result"][k] for k in REPORTED if k in f["result"]},
                     "error": f["error"]})
    return rows


def metric_names(rows):
    names = {}
    for r in rows:
        for m in r["metrics"]:
            names.setdefault(m, None)
    return list(names)


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_csv(rows, drawn_columns, path):
    metrics = metric_names(rows)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*HEAD, *drawn_columns, *metrics, *REPORTED, "error"])
        for r in rows:
            w.writerow([_cell(r[k]) for k in HEAD]
                       + [_cell(r["drawn"].get(k)) for k in drawn_columns]
                       + [_cell(r["metrics"].get(m)) for m in metrics]
                       + [_cell(r["reported"].get(k)) for k in REPORTED] + [_cell(r["error"])])


def build_summary(plan, rows):
    flown = [r for r in rows if r["status"] != "error"]
    summary = {
        "campaign": {"flights": plan.n_flights, "stored": len(rows),
                     "errors": len(rows) - len(flown), **plan.to_json()},
        "criteria": {s: SUCCESS_CRITERIA[s] for s in plan.scenarios},
        "success": an.success_table(rows, plan.scenarios, plan.rotors),
        "metrics": {}, "ranking": {"method": ("mutual information I(quantity; success) in bits, "
                                              "quantity in 10 equal-count bins, Miller-Madow corrected; "
                                              "rotors pooled per scenario (see campaign/analysis.py)")},
        "worst_flights": {},
    }
    columns = drawn_columns(plan, rows)
    for s in plan.scenarios:
        mine = [r for r in flown if r["scenario"] == s]
        summary["metrics"][s] = an.percentiles(mine, metric_names(mine))
        summary["ranking"][s] = an.rank_quantities(mine, columns)
        summary["worst_flights"][s] = an.worst_flights([r for r in rows if r["scenario"] == s], s)
    if plan.grid:
        summary["grid"] = {s: an.grid_feasibility([r for r in rows if r["scenario"] == s], plan.grid)
                           for s in plan.scenarios}
        if "f_max" in plan.grid_keys:
            d = plan.design
            summary["grid_rule"] = {
                "rule": "2 f_max >= m g: the working pair of a failure holds the weight "
                        "(m and g of the design vehicle)",
                "f_max_hover_N": d["m"] * d["g"] / 2}
    return summary


FIGURE_METRICS = {
    "healthy": ("max_tilt", "largest_distance_from_target_m", "min_altitude_m", "duration_flown_s"),
    "failure": ("final_position_error_m", "max_tilt_after_failure_rad", "drop_below_failure_altitude_m",
                "largest_distance_from_target_m", "max_position_error_last_10s_m", "max_speed_last_10s_mps",
                "min_altitude_m", "duration_flown_s"),
    "outer": ("max_position_error_last_10s_m", "final_position_error_m", "max_tilt",
              "largest_distance_from_target_m", "max_speed_last_10s_mps", "min_altitude_m",
              "duration_flown_s"),
    "inner": ("max_abs_last_5s.phi", "max_abs_last_5s.theta", "max_abs_last_5s.r_minus_r_bar",
              "settling_time_s.phi_1e-3", "settling_time_s.r_1e-2", "max_tilt", "duration_flown_s"),
}


def write_figures(plan, rows, summary, directory: Path):
    written = []
    columns = drawn_columns(plan, rows)
    for s in plan.scenarios:
        mine = [r for r in rows if r["scenario"] == s and r["status"] != "error"]
        if not mine:
            continue
        if fg.success_vs_quantities(mine, columns, s, directory / f"success_vs_quantities_{s}"):
            written.append(f"success_vs_quantities_{s}")
        if fg.top_two(mine, summary["ranking"][s], s, directory / f"top_two_{s}"):
            written.append(f"top_two_{s}")
        if fg.histograms(mine, FIGURE_METRICS[s], s, directory / f"metrics_{s}"):
            written.append(f"metrics_{s}")
        if plan.grid and summary["grid"][s]:
            fg.feasibility_map(summary["grid"][s], plan.grid, s, directory / f"feasibility_{s}",
                               rotors=list(plan.rotors), pair_hover=summary.get("grid_rule", {}).get("f_max_hover_N"))
            written.append(f"feasibility_{s}")
    return written


STAGING_PREFIX = ".outputs-"


def write_outputs(out, plan, flights, figures=True):
    """Write the campaign's outputs into ``out`` (atomically); returns the summary.

    The caller holds the campaign (its store's lock): a staging directory
    left in ``out`` by a process killed while it wrote is removed first."""
    out = Path(out)
    for stale in out.glob(STAGING_PREFIX + "*"):
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)
    rows = analysis_rows(flights)
    summary = build_summary(plan, rows)
    tmp = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
    try:
        write_csv(rows, drawn_columns(plan, rows), tmp / "flights.csv")
        if figures:
            (tmp / "figures").mkdir()
            summary["figures"] = write_figures(plan, rows, summary, tmp / "figures")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        os.replace(tmp / "flights.csv", out / "flights.csv")
        os.replace(tmp / "summary.json", out / "summary.json")
        if figures:
            old = None
            if (out / "figures").exists():
                old = tmp / "figures-old"
                os.replace(out / "figures", old)
            os.replace(tmp / "figures", out / "figures")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary
