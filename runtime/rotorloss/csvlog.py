"""trajectory.csv: the flight log as text, each column at a fixed resolution.

``np.savetxt`` formats every value through Python (``"%.10g" % row``) and took
most of ``rotorloss simulate``'s time (0.46-0.8 s for a 60 s flight, longer
than the flight).  Here every column is written in fixed-point notation with
a number of decimals chosen for what the column holds (:data:`DECIMALS`),
and the digits are produced by numpy for whole blocks of rows at once: the
value is scaled and rounded to an integer, split into base-10000 chunks,
each chunk looked up as four ASCII digits, the decimal point and the sign
placed, the padding dropped.

What a reader gets back: every value parses (``float``, ``np.loadtxt``,
``csv``) to the logged double within half a unit of its last written
decimal, ``|csv - log| <= 0.5 * 10**-decimals`` (plus one rounding of the
scaling, ~1e-16 relative).  A column whose magnitude is too large for
exact integer scaling (``|x| * 10**decimals >= 2**53``, e.g. a position
beyond 9e9 m, never seen in a flight) is written with 17 significant digits
instead, which round-trips exactly.  A non-finite value is a bug upstream
(the simulator never logs one): RuntimeError, nothing written.
"""
from __future__ import annotations

import numpy as np

# Decimals written per column (the resolution is 10**-decimals in the
# column's unit); docs/outputs.md says why each is enough.
DECIMALS = {
    "t": 9,                                                   # s
    "phi": 9, "theta": 9, "psi": 9,                           # rad
    "p": 9, "q": 9, "r": 9,                                   # rad/s
    "x": 6, "y": 6, "z": 6,                                   # m
    "vx": 6, "vy": 6, "vz": 6,                                # m/s
    "f1": 6, "f2": 6, "f3": 6, "f4": 6,                       # N, actual thrusts
    "phi_ref": 9, "theta_ref": 9, "r_ref": 9,                 # rad, rad, rad/s
    "f1_cmd": 6, "f2_cmd": 6, "f3_cmd": 6, "f4_cmd": 6,       # N, commanded thrusts
    "v1": 6, "v2": 6, "v3": 6,                                # virtual inputs of the linearized loop
    "mode": 0,                                                # 0 healthy, 1 fault tolerant
    "x_ref": 6, "y_ref": 6, "z_ref": 6,                       # m
}
DEFAULT_DECIMALS = 9          # a column not listed above (a future log column)
BLOCK_ROWS = 4096           # rows formatted at once (bounds the working memory, a few MB)
_EXACT_LIMIT = 2.0 ** 53      # scaled magnitudes below it are exact integers in a double

_POW10 = 10 ** np.arange(0, 19, dtype=np.int64)
_END = {"sep": b",", "row": b"\n"}


def _cells(strings):
    """Byte strings of at most 4 bytes, 0-padded on the right, as uint32 cells
    (four characters per cell, in text order)."""
    return np.frombuffer(b"".join(s.ljust(4, b"\0") for s in strings), dtype=np.uint32).copy()


def _lead(i):
    """The digits of ``i`` without leading zeros, ``b""`` for 0."""
    return b"%d" % i if i else b""


# Lookup tables of 4-character cells; 0 bytes are padding, dropped at the end,
# so a sign may stand anywhere before a number's first digit.
_DIGITS = _cells([b"%04d" % i for i in range(10_000)])                          # "0042"
_LEAD = _cells([_lead(i).rjust(4, b"\0") for i in range(10_000)])               # "\0\042", 0: none
# the first integer cell: sign, then up to 3 digits (k > 1); 1000 * neg + digits
_FIRST = _cells([s + _lead(i).rjust(3, b"\0") for s in (b"\0", b"-") for i in range(1000)])
# the last integer cell: up to 3 digits and the point (or, 0 decimals, the separator)
_LAST = {(end, full): _cells([(b"%03d" % i if full else b"%d" % i).rjust(3, b"\0") + e
                              for i in range(1000)])
         for end, e in (("point", b"."), *_END.items()) for full in (False, True)}
# the only integer cell (k = 1): sign, up to 2 digits, the point or separator; 100 * neg + digits
_ONLY = {end: _cells([s + (b"%d" % i).rjust(2, b"\0") + e for s in (b"\0", b"-") for i in range(100)])
         for end, e in (("point", b"."), *_END.items())}
# the last decimals (r = 1..3 of them) and the separator
_TAIL = {(r, end): _cells([b"%0*d" % (r, i) + e for i in range(10 ** r)])
         for r in (1, 2, 3) for end, e in _END.items()}
_TAIL.update({(0, end): _cells([e]) for end, e in _END.items()})


def decimals_of(columns):
    """The decimals written for each of ``columns`` (a list of ints)."""
    return [DECIMALS.get(c, DEFAULT_DECIMALS) for c in columns]


def format_table(table, columns):
    """The CSV text of ``table`` (rows x len(columns)), header first, as bytes."""
    return b"".join(iter_csv(table, columns))


def iter_csv(table, columns, block_rows=BLOCK_ROWS):
    """The CSV text of ``table`` in pieces (the header line, then blocks of rows)."""
    table = np.asarray(table, dtype=float)
    if table.ndim != 2 or table.shape[1] != len(columns):
        raise ValueError(f"a table of shape {table.shape} does not match {len(columns)} columns")
    finite = np.isfinite(table).all(axis=0)
    if not finite.all():
        bad = [columns[j] for j in np.nonzero(~finite)[0]]
        raise RuntimeError(f"trajectory.csv would hold a non-finite number (column {', '.join(bad)})")
    yield (",".join(columns) + "\n").encode()
    plan = _plan(table, decimals_of(columns))
    for lo in range(0, table.shape[0], block_rows):
        yield _format_rows(table[lo:lo + block_rows], plan)


def _plan(table, decimals):
    """Runs of consecutive columns formatted alike, (first, stop, decimals,
    integer cells); decimals None: a column written in repr."""
    peak = np.abs(table).max(axis=0) if table.shape[0] else np.zeros(table.shape[1])
    kinds = []
    for j, d in enumerate(decimals):
        if peak[j] * 10.0 ** d >= _EXACT_LIMIT:
            kinds.append((None, 0))
        else:   # k cells hold the sign, 4 k - 2 integer digits and the point
            digits = len(str(int(np.rint(peak[j] * 10.0 ** d)) // 10 ** d))
            kinds.append((d, -(-(digits + 2) // 4)))
    runs, lo = [], 0
    for j in range(1, len(kinds) + 1):
        if j == len(kinds) or kinds[j] != kinds[lo] or kinds[j][0] is None:
            runs.append((lo, j) + kinds[lo])
            lo = j
    return runs


def _format_rows(block, plan):
    """One block of rows as CSV text."""
    if block.shape[0] == 0:
        return b""
    ncol = block.shape[1]
    pieces = [(_repr_cells if d is None else _run_cells)(block[:, lo:hi], d, k, hi == ncol)
              for lo, hi, d, k in plan]
    rows = np.concatenate(pieces, axis=1) if len(pieces) > 1 else pieces[0]
    return rows.tobytes().translate(None, b"\0")


def _run_cells(x, d, k, ends_row):
    """Columns ``x`` (n, m) at ``d`` decimals in ``k`` integer cells, each
    value followed by its separator (a newline after the row's last if
    ``ends_row``): an (n, m * cells) uint32 matrix."""
    n, m = x.shape
    v = np.rint(x * 10.0 ** d).astype(np.int64)
    neg = (v < 0).astype(np.int64)
    whole, frac = np.divmod(np.abs(v), _POW10[d])
    q, r = divmod(d, 4)
    ncell = k + (q + 1 if d else 0)
    out = np.empty((n, m, ncell), dtype=np.uint32)

    def put(cell, make, end):
        """Fill cell ``cell`` of every value with ``make(end, columns)``; the
        row's last value takes its newline variant."""
        out[:, :, cell] = make(end, slice(None))
        if ends_row and end != "point":
            out[:, -1, cell] = make("row", -1)

    # the integer part: sign, digits without leading zeros (at least one), then
    # the point (or with no decimals, the separator)
    int_end = "point" if d else "sep"
    if k == 1:
        put(0, lambda end, j: _ONLY[end][whole[:, j] + 100 * neg[:, j]], int_end)
    else:
        out[:, :, 0] = _FIRST[whole // _POW10[4 * k - 5] + 1000 * neg]
        for i in range(1, k - 1):
            c = (whole // _POW10[4 * k - 5 - 4 * i]) % 10_000
            out[:, :, i] = np.where(whole >= _POW10[4 * k - 1 - 4 * i], _DIGITS[c], _LEAD[c])
        c, full = whole % 1000, whole >= 1000
        put(k - 1, lambda end, j: np.where(full[:, j], _LAST[end, True][c[:, j]],
                                           _LAST[end, False][c[:, j]]), int_end)
    if d:   # q cells of four decimals, then the last r decimals and the separator
        frac, tail = np.divmod(frac, _POW10[r])
        put(k + q, lambda end, j: _TAIL[r, end][tail[:, j]], "sep")
        for i in range(q - 1, -1, -1):
            frac, c = np.divmod(frac, 10_000) if i else (None, frac)
            out[:, :, k + i] = _DIGITS[c]
    return out.reshape(n, m * ncell)


def _repr_cells(x, d, k, ends_row):
    """A column too large to scale, in 17 significant digits (exact round
    trip) and its separator: an (n, 7) uint32 matrix."""
    end = b"\n" if ends_row else b","
    raw = np.array([b"%.17g" % v + end for v in x[:, 0].tolist()], dtype="S28")
    return raw.view(np.uint32).reshape(len(x), 7)
