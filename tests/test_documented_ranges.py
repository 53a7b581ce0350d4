"""Every vehicle range the documentation promises is the one the loader applies.

The expected bounds are read from docs/guarantees.md (what users are told),
not from the code: a bound moved in vehicle.py, or in the docs alone, fails.
"""
import math
import re
from pathlib import Path

import pytest

from rotorloss.vehicle import PARAMETER_TABLE, Vehicle, VehicleError

DOC = Path(__file__).resolve().parent.parent / "docs" / "guarantees.md"


def documented_ranges():
    text = DOC.read_text()
    table = text[text.index("| key | range | unit |"):].split("\n\n")[0]
    out = {}
    for row in table.splitlines()[2:]:
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        for key, rng in ((cells[0], cells[1]), (cells[3], cells[4])):
            if key:
                lo, hi = (float(v) for v in re.split(r"\s*–\s*", rng))
                out[key] = (lo, hi)
    return out


RANGES = documented_ranges()


def test_every_parameter_has_a_documented_range():
    assert set(RANGES) == set(PARAMETER_TABLE)


def range_error(key, value):
    try:
        Vehicle.paper(**{key: value})
    except VehicleError as e:
        return "outside its physical range" in str(e), str(e)
    return False, ""


@pytest.mark.parametrize("key", sorted(RANGES))
def test_the_documented_bounds_are_the_applied_bounds(key):
    lo, hi = RANGES[key]
    below = -1e-3 if lo == 0 else lo * (1 - 1e-6)
    above = hi * (1 + 1e-6)
    for outside in (below, above):
        refused, message = range_error(key, outside)
        assert refused, (key, outside)
        assert f"[{lo:g}, {hi:g}]" in message            # the message names the documented range
    for edge in (lo, hi):                                 # the bounds themselves are in range
        refused, message = range_error(key, edge)
        assert not refused, message
    assert math.isfinite(lo) and lo < hi
