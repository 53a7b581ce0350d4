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
