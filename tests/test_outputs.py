"""What `rotorloss simulate` writes: trajectory.csv read back against the
in-memory log, the figures' zoom panels and the overview's table."""
import io
import math

import numpy as np
import pytest

from rotorloss import csvlog

COLUMNS = list(csvlog.DECIMALS)        # the log's 31 columns, in order


def _parse(text):
    lines = text.decode().split("\n")
    assert lines[-1] == "", "the file ends with a newline"
    return lines[0].split(","), np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2)


def _bound(columns, x):
    """Half a unit of the last written decimal, plus the double's own rounding
    of the scaling and of the parse (2 ulp)."""
    d = np.array(csvlog.decimals_of(columns), dtype=float)
    return 0.5 * 10.0 ** -d + 4.5e-16 * np.abs(x)


# -- the writer, against hand-written text and independent parsing ----------------

def test_hand_checked_values():
    cols = ["t", "phi", "psi", "x", "f1", "mode", "z_ref"]        # 9, 9, 9, 6, 6, 0, 6 decimals
    table = np.array([[0.0, -0.1, 110.7264642561, -1.0, 2.4525, 1.0, 2.0],
                      [0.001, 2.349e-5, -12345.678901234, 0.0000004, 1e-7, 0.0, -0.0000006],
                      [60.0, -3e-10, 1.0, 9999.9999996, 4.9999996, 1.0, 10000.0]])
    text = csvlog.format_table(table, cols).decode()
    assert text == ("t,phi,psi,x,f1,mode,z_ref\n"
                    "0.000000000,-0.100000000,110.726464256,-1.000000,2.452500,1,2.000000\n"
                    "0.001000000,0.000023490,-12345.678901234,0.000000,0.000000,0,-0.000001\n"
                    "60.000000000,0.000000000,1.000000000,10000.000000,5.000000,1,10000.000000\n")


@pytest.mark.parametrize("seed", range(6))
def test_random_tables_parse_back_within_the_stated_precision(seed):
    rng = np.random.default_rng(seed)
    n = 5000
    scale = 10.0 ** rng.integers(-10, 11, size=len(COLUMNS))        # per column, 1e-10 .. 1e10
    table = rng.standard_normal((n, len(COLUMNS))) * scale
    table[::7] = 0.0
    table[1::11] *= -1e-3
    table[:, COLUMNS.index("mode")] = rng.integers(0, 2, n)
    text = csvlog.format_table(table, COLUMNS)
    header, back = _parse(text)
    assert header == COLUMNS and back.shape == table.shape
    assert np.all(np.abs(back - table) <= _bound(COLUMNS, table))
    assert np.array_equal(back[:, COLUMNS.index("mode")], table[:, COLUMNS.index("mode")])
    # the same numbers as Python's own fixed-point formatting, to the last decimal
    # (where the column is in fixed point: its magnitude times 10**decimals below 2**53)
    d = np.array(csvlog.decimals_of(COLUMNS))
    ref = np.array([[float("%.*f" % (int(dj), v)) for dj, v in zip(d, row)] for row in table[:200]])
    fixed = np.abs(table).max(axis=0) * 10.0 ** d < 2.0 ** 53
    assert 10 < fixed.sum() < len(COLUMNS)            # both kinds of column are exercised
    assert np.all((np.abs(back[:200] - ref) <= 10.0 ** -d + 4.5e-16 * np.abs(ref))[:, fixed])


def test_blocks_join_seamlessly():
    rng = np.random.default_rng(3)
    table = rng.standard_normal((1000, 4))
    cols = ["t", "x", "mode", "phi"]
    whole = csvlog.format_table(table, cols)
    pieces = b"".join(csvlog.iter_csv(table, cols, block_rows=7))
    assert pieces == whole


def test_a_column_too_large_to_scale_is_written_exactly():
    table = np.array([[1.0, 3e12, -1.0], [2.0, -7.25e15, 0.5], [3.0, 1.0, 0.25]])
    cols = ["t", "x", "phi"]           # x at 6 decimals: 7.25e15 * 1e6 is beyond 2**53
    header, back = _parse(csvlog.format_table(table, cols))
    assert back[:, 1].tolist() == table[:, 1].tolist()       # 17 digits: exact
    assert np.all(np.abs(back - table) <= _bound(cols, table))


def test_non_finite_is_refused():
    with pytest.raises(RuntimeError, match="non-finite.*phi"):
        csvlog.format_table(np.array([[0.0, math.nan]]), ["t", "phi"])


def test_every_log_column_has_documented_decimals():
    """The writer's table covers every column the C world logs, and each
    column's decimals are the ones docs/outputs.md states."""
    import re
    from pathlib import Path
    from rotorloss.simulator import LOG_COLUMNS
    assert list(LOG_COLUMNS) == COLUMNS
    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs/outputs.md").read_text()
    for name, d in csvlog.DECIMALS.items():
        assert re.search(rf"`{name}`[^\n]*\| {d} \|", doc), f"{name}: {d} decimals not in docs/outputs.md"


# -- the command's file against the flight it logged ---------------------------------

def test_simulate_csv_reads_back_as_the_in_memory_log(tmp_path, monkeypatch, capsys):
    from rotorloss import cli, outputs
    logged = {}
    real = outputs.write_csv

    def keep(result, path):
        logged["columns"], logged["table"] = list(result.columns), result.table.copy()
        real(result, path)

    monkeypatch.setattr(outputs, "write_csv", keep)
    out = tmp_path / "run"
    code = cli.main(["simulate", "--failed-rotor", "3", "--scenario", "failure", "--fail-at", "0.5",
                     "--duration", "3", "--no-plots", "--out", str(out)])
    assert code == 0
    header, back = _parse((out / "trajectory.csv").read_bytes())
    table = logged["table"]
    assert header == logged["columns"] and back.shape == table.shape == (3001, 31)
    assert np.all(np.abs(back - table) <= _bound(header, table))
    # the digits that are written are the logged ones: not a rounding of something else
    assert np.abs(back - table).max() > 0 and np.array_equal(back[:, header.index("mode")],
                                                             table[:, header.index("mode")])
    assert set(back[:, header.index("mode")]) == {0.0, 1.0}        # the hand-over is in the file


# -- the figures: zoom panels, distinguishable lines, the overview's table ---------------

@pytest.fixture(scope="module")
def flights():
    """A short failure flight (rotor 1 stops at 1 s, the detector hands over)
    and a short Sec. IV.A inner flight, with their summaries."""
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    from rotorloss.simulator import Simulator
    case = FailureCase(1)
    fail = sc.run_scenario("failure", case, sc.outer_simulator(case), duration=5.0,
                           x0=sc.failure_initial_state(), fail_at=1.0)
    inner = sc.run_scenario("inner", case, Simulator(case, inner="parked"), duration=4.0,
                            x0=sc.inner_initial_state(case))
    return {"failure": (fail, sc.summarize_scenario("failure", fail)),
            "inner": (inner, sc.summarize_scenario("inner", inner))}


def _zooms(fig):
    return [a for a in fig.axes if a.get_label() == "zoom"]


def _data_range(ax):
    ys = np.concatenate([ln.get_ydata() for ln in ax.get_lines() if len(ln.get_xdata()) > 2])
    return ys.min(), ys.max()


def test_failure_figures_zoom_on_the_failure_and_the_hand_over(flights, tmp_path):
    from rotorloss import outputs
    result, summary = flights["failure"]
    assert summary["failure_time_s"] == 1.0 and summary["declared_rotor"] == 1
    # docs/outputs.md: from 0.25 s before the failure to 3 s after the hand-over
    expected = (summary["failure_time_s"] - 0.25, summary["declared_at_s"] + 3.0)
    for plot, n_axes in ((outputs.plot_angular, 4), (outputs.plot_thrusts, 8),
                         (outputs.plot_cyclic_references, 4)):
        fig = plot(result, tmp_path / plot.__name__)
        assert len(fig.axes) == n_axes and len(_zooms(fig)) == n_axes // 2
        for zoom in _zooms(fig):
            np.testing.assert_allclose(zoom.get_xlim(), expected, atol=1e-9)
            assert "failure and hand-over" in zoom.get_title()
        full = [a for a in fig.axes if a.get_label() != "zoom"]
        assert all(a.get_xlim()[0] <= 0.0 and a.get_xlim()[1] >= 5.0 for a in full)
        assert (tmp_path / f"{plot.__name__}.png").stat().st_size > 10_000
    fig = outputs.plot_overview(result, summary, tmp_path / "overview")
    zooms = _zooms(fig)
    assert len(zooms) == 3          # attitude, spin, thrusts
    for zoom in zooms:
        np.testing.assert_allclose(zoom.get_xlim(), expected, atol=1e-9)


def test_inner_zoom_scales_to_the_transient(flights, tmp_path):
    """Sec. IV.A: the zoom shows the first 3 s, its vertical scale set by the
    data inside them (not by the whole flight's)."""
    from rotorloss import outputs
    result, _summary = flights["inner"]
    fig = outputs.plot_angular(result, tmp_path / "angular")
    zoom_angles = _zooms(fig)[0]
    np.testing.assert_allclose(zoom_angles.get_xlim(), (0.0, 3.0), atol=1e-9)
    inside = result.t <= 3.0
    lo = min(result[k][inside].min() for k in ("phi", "theta", "phi_ref", "theta_ref"))
    hi = max(result[k][inside].max() for k in ("phi", "theta", "phi_ref", "theta_ref"))
    assert _data_range(zoom_angles) == pytest.approx((lo, hi))
    y0, y1 = zoom_angles.get_ylim()
    assert y0 <= lo and y1 >= hi and (y1 - y0) <= 1.25 * (hi - lo)


def test_coinciding_curves_are_drawn_apart(flights, tmp_path):
    """Curves that often lie on each other (the mirrored thrusts, the command
    under the actual thrust, roll and pitch) differ in style or width."""
    from rotorloss import outputs
    result, summary = flights["failure"]

    def style(ax, label):
        ln = next(ln for ln in ax.get_lines() if ln.get_label().startswith(label))
        return ln.get_linestyle(), ln.get_linewidth()

    fig = outputs.plot_overview(result, summary, tmp_path / "overview")
    thrust = next(a for a in fig.axes if a.get_ylabel() == "thrust (N)" and a.get_label() != "zoom")
    assert style(thrust, "f1") != style(thrust, "f3") and style(thrust, "f2") != style(thrust, "f4")
    fig = outputs.plot_thrusts(result, tmp_path / "thrusts")
    assert style(fig.axes[0], "commanded")[1] > 2 * style(fig.axes[0], "actual")[1]
    fig = outputs.plot_angular(result, tmp_path / "angular")
    assert style(fig.axes[0], r"$\phi$") != style(fig.axes[0], r"$\theta$")


def test_overview_numbers_are_a_table_with_units(flights, tmp_path):
    from rotorloss import outputs
    result, summary = flights["failure"]
    fig = outputs.plot_overview(result, summary, tmp_path / "overview")
    tables = [t for a in fig.axes for t in a.tables]
    assert len(tables) == 2
    cells = {}
    for t in tables:
        grid = {}
        for (row, col), cell in t.get_celld().items():
            grid.setdefault(row, {})[col] = cell.get_text().get_text()
        cells[grid[0][0]] = [[grid[r][c] for c in sorted(grid[r])] for r in sorted(grid) if r > 0]
    flight = {row[0]: (row[1], row[2]) for row in cells["quantity"]}
    value, unit = flight["final position error"]
    assert unit == "m" and float(value) == pytest.approx(summary["final_position_error_m"], abs=5e-5)
    value, unit = flight["max tilt after the failure"]
    assert unit == "rad" and float(value) == pytest.approx(summary["max_tilt_after_failure_rad"], abs=5e-4)
    value, unit = flight["hand-over (fault-tolerant mode) at"]
    delay_ms = 1e3 * (summary["declared_at_s"] - summary["failure_time_s"])
    assert unit == "s" and value.startswith(f"{summary['declared_at_s']:.3f}") and f"+{delay_ms:.0f} ms" in value
    assert all(u in ("", "m", "m/s", "s", "rad") for _v, u in flight.values())
    limits = {row[0]: row[1:] for row in cells["rotor"]}
    assert set(limits) == {"f1 (failed)", "f2", "f3", "f4"}
    assert float(limits["f1 (failed)"][0]) == pytest.approx(summary["saturation_s"]["f1"]["at_f_min_s"], abs=5e-3)
    # no raw key dump left on the page
    from matplotlib.text import Text
    texts = [t.get_text() for t in fig.findobj(Text)]        # titles, labels, free text
    assert not any("_m:" in s or "final_position_error" in s for s in texts)


def test_comparison_page_has_zoom_rows(flights, tmp_path):
    from rotorloss import outputs
    result, _summary = flights["failure"]
    fig = outputs.plot_comparison([result, result], tmp_path / "comparison")
    assert len(fig.axes) == 12 and len(_zooms(fig)) == 4
