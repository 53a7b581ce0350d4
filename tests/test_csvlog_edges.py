"""trajectory.csv's writer (rotorloss.csvlog) at its edges, against Python's own formatting.

For values exactly representable at a column's decimals, the fixed-point text
must be exactly what ``"%.*f" % (decimals, value)`` writes: no leading zeros in
any cell, the sign in front, the point in place, also for integer parts long
enough to need three or more cells.  A log whose length is one more than a
block, or a single row, keeps every row.
"""
import numpy as np
import pytest

from rotorloss import csvlog


def rows_of(text):
    lines = text.decode().split("\n")
    assert lines[-1] == ""
    return [line.split(",") for line in lines[1:-1]]


@pytest.mark.parametrize("column,values", [
    ("x", [8999999999.5, 12345.25, -7.75, 0.0, -0.5, 123456789.125, 1000.0, 10000.0, 99999.0,
           -100000.0, 1234567.0, -98765432.5, 10012345.0, -20001234.5, 1000012.0, 0.000125,
           -0.0625, 5.0]),          # 6 decimals
    ("t", [7999999.5, 1234.5, -3.25, 0.0, 0.001953125, 2.0 ** -20, 999999.0, 10000.0, -5000000.25,
           12.0, 123456.75]),                                                     # 9 decimals
])
def test_fixed_point_text_is_pythons(column, values):
    d = csvlog.decimals_of([column])[0]
    table = np.array(values, dtype=float)[:, None]
    text = csvlog.format_table(table, [column])
    got = [r[0] for r in rows_of(text)]
    assert got == ["%.*f" % (d, v) for v in values]


@pytest.mark.parametrize("n", [1, 2, csvlog.BLOCK_ROWS - 1, csvlog.BLOCK_ROWS, csvlog.BLOCK_ROWS + 1,
                               2 * csvlog.BLOCK_ROWS + 1])
def test_every_row_is_written(n):
    cols = ["t", "x", "mode", "phi"]
    table = np.c_[np.arange(n) * 1e-3, np.linspace(-5, 5, n), np.arange(n) % 2, np.zeros(n)]
    rows = rows_of(csvlog.format_table(table, cols))
    assert len(rows) == n
    assert [float(r[0]) for r in rows] == pytest.approx(list(table[:, 0]), abs=5e-10)
    assert [r[2] for r in rows] == ["%d" % m for m in table[:, 2]]
