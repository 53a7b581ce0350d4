"""Dispersion files: what a Monte Carlo campaign draws, and how.

A dispersion file is TOML with up to three tables::

    [vehicle]                      # the TRUE vehicle (the controller keeps the design vehicle)
    m  = { rel_uniform = 0.10 }    # design value x (1 + U(-0.10, 0.10))
    kr = { rel_normal = 0.05 }     # design value x (1 + N(0, 0.05^2))
    f_max = 4.5                    # a constant (N)

    [world]                        # motors and sensors
    tau_motor = { uniform = [0.0, 0.03] }   # U(0, 0.03) s
    latency_samples = 1

    [scenario]
    t_fail = { uniform = [1, 5] }

Forms: a plain number (constant), ``{ uniform = [lo, hi] }``,
``{ rel_uniform = a }``, ``{ rel_normal = s }`` and ``{ with = "KEY" }``; the
relative forms only in [vehicle] (the other quantities have no design value
to be relative to).  ``Izz = { with = "Ixx" }`` scales Izz by the factor drawn
for Ixx: a flat frame has Izz close to Ixx + Iyy = 2 Ixx, and independent
draws would give bodies with Izz > 2 Ixx, which no rigid body has.
``latency_samples`` is a whole number of controller samples: its uniform
form draws integers lo..hi inclusive.  Unknown tables, unknown keys and bad
forms are refused with a one-line :class:`DispersionError`.

Every key is drawn from its own random stream,
``SeedSequence(seed, spawn_key=(draw, crc32(table.key)))``: a draw depends
only on (seed, draw index), and adding or removing one dispersion leaves the
draws of the others unchanged.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"

# [vehicle]: the true vehicle's parameters (vehicle.py PARAMETER_TABLE); g and
# f_min are not dispersed (gravity is known; f_min = 0 is the physical floor).
VEHICLE_KEYS = ("m", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b", "f_max", "rate_limit")
_VEHICLE_NON_NEGATIVE = ("kt", "IR")

# [world]: value when not dispersed (the ideal world), unit.
WORLD_KEYS = {
    "tau_motor": (0.0, "s", "first-order motor lag time constant"),
    "noise_attitude": (0.0, "rad", "attitude measurement noise, standard deviation per sample"),
    "noise_rate": (0.0, "rad/s", "body-rate (gyro) noise, standard deviation per sample"),
    "noise_position": (0.0, "m", "position measurement noise, standard deviation per sample"),
    "noise_velocity": (0.0, "m/s", "velocity measurement noise, standard deviation per sample"),
    "gyro_bias": (0.0, "rad/s", "bound of the constant gyro bias: the world draws each axis "
                                       "uniformly within +-gyro_bias from the flight's seed"),
    "latency_samples": (0, "samples", "measurement latency in controller samples"),
}

# [scenario]: value when not dispersed, unit, which scenarios use it.
_STATE_OFFSETS = {"dx": 6, "dy": 7, "dz": 8, "dphi": 0, "dtheta": 1, "dpsi": 2, "dp": 3, "dq": 4, "dr": 5}
SCENARIO_KEYS = {
    "t_fail": (2.0, "s", ("failure",), "rotor failure time"),
    "detect_delay": (0.1, "s", ("failure",), "time from the failure to the fault-tolerant loops"),
    "detector": (0, "", ("failure",), "1: the onboard detector decides the hand-over "
                                     "(detect_delay is then not used); 0: the report after detect_delay"),
    "speed": (0.0, "m/s", ("failure",),
              "horizontal speed at the failure, heading drawn uniformly in [0, 2 pi)"),
    "climb": (0.0, "m/s", ("failure",),
              "vertical speed at the failure (+ climbing, - descending): the healthy phase "
              "flies a commanded climb (its set point moves at this rate) up to the failure point"),
    "tilt": (0.0, "rad", ("failure",),
             "bank at the failure: for the last `manoeuvre` seconds before it the healthy phase "
             "accelerates horizontally (an acceleration feedforward of g tilt, the tilt of the "
             "healthy law's small-angle set points) toward a direction drawn uniformly in [0, 2 pi)"),
    "manoeuvre": (1.0, "s", ("failure",),
                  "how long before the failure the acceleration of `tilt` starts (a longer one starts at 0 s: cut to t_fail)"),
    **{k: (0.0, "rad" if k in ("dphi", "dtheta", "dpsi") else "rad/s" if k in ("dp", "dq", "dr") else "m",
           ("failure", "outer", "inner", "healthy") if k not in ("dx", "dy", "dz")
           else ("failure", "outer", "healthy"),
           f"offset of the initial {k[1:]}") for k in _STATE_OFFSETS},
}
STATE_OFFSET_INDEX = _STATE_OFFSETS
TABLES = {"vehicle": VEHICLE_KEYS, "world": tuple(WORLD_KEYS), "scenario": tuple(SCENARIO_KEYS)}
ALL_KEYS = {k: t for t, keys in TABLES.items() for k in keys}
INTEGER_KEYS = ("latency_samples", "detector")
FORMS = ("uniform", "rel_uniform", "rel_normal", "with")


class DispersionError(ValueError):
    """A dispersion file or grid that cannot be used (one-line message)."""


@dataclass(frozen=True)
class Dispersion:
    """One dispersed quantity: ``table.key`` drawn with ``form`` and ``args``."""

    table: str
    key: str
    form: str          # "constant", "uniform", "rel_uniform", "rel_normal", "with"
    args: tuple

    @property
    def constant(self):
        return self.form == "constant"

    def draw(self, seed, draw_index, design, factor=None):
        """The value of flight draw ``draw_index`` (``design``: the design value;
        ``factor``: drawn / design value of the ``with`` quantity)."""
        if self.form == "constant":
            return self.args[0]
        if self.form == "with":
            return float(design * factor)
        key = zlib.crc32(f"{self.table}.{self.key}".encode())
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(draw_index, key)))
        if self.form == "uniform":
            lo, hi = self.args
            if self.key in INTEGER_KEYS:
                return int(rng.integers(int(lo), int(hi) + 1))
            return float(rng.uniform(lo, hi))
        if self.form == "rel_uniform":
            return float(design * (1.0 + rng.uniform(-self.args[0], self.args[0])))
        return float(design * (1.0 + rng.normal(0.0, self.args[0])))

    def as_json(self):
        return {"table": self.table, "form": self.form, "args": list(self.args)}


def _number(v):
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_range(source, table, key, lo, hi):
    """Physical bounds of a constant or of a uniform range [lo, hi]."""
    where = f"{source}: [{table}] {key}"
    if key in INTEGER_KEYS and not (float(lo).is_integer() and float(hi).is_integer()):
        raise DispersionError(f"{where} is a whole number of samples, got {lo!r}..{hi!r}")
    if table == "vehicle":
        if key in _VEHICLE_NON_NEGATIVE:
            if lo < 0:
                raise DispersionError(f"{where} must be non-negative, got {lo!r}")
        elif lo <= 0:
            raise DispersionError(f"{where} must be positive, got {lo!r}")
    elif table == "world" or key in ("t_fail", "detect_delay", "speed", "tilt", "manoeuvre"):
        if lo < 0:
            raise DispersionError(f"{where} must be non-negative, got {lo!r}")


def parse_entry(source, table, key, value):
    """One ``key = value`` line of a dispersion table -> :class:`Dispersion`."""
    where = f"{source}: [{table}] {key}"
    if _number(value):
        _check_range(source, table, key, value, value)
        return Dispersion(table, key, "constant", (int(value) if key in INTEGER_KEYS else float(value),))
    if not isinstance(value, dict):
        raise DispersionError(f"{where} must be a number or one of {{ uniform = [lo, hi] }}, "
                              f"{{ rel_uniform = a }}, {{ rel_normal = s }}; got {value!r}")
    if len(value) != 1 or next(iter(value)) not in FORMS:
        raise DispersionError(f"{where}: unknown form {value!r} (known: uniform, rel_uniform, rel_normal, with)")
    form, arg = next(iter(value.items()))
    if form == "with":
        if table != "vehicle" or arg not in VEHICLE_KEYS or arg == key:
            raise DispersionError(f"{where}: with = {arg!r} needs another [vehicle] quantity")
        return Dispersion(table, key, "with", (arg,))
    if form == "uniform":
        if not (isinstance(arg, list) and len(arg) == 2 and all(_number(a) for a in arg)):
            raise DispersionError(f"{where}: uniform needs [lo, hi] (two finite numbers), got {arg!r}")
        lo, hi = (float(a) for a in arg)
        if lo > hi:
            raise DispersionError(f"{where}: uniform [lo, hi] needs lo <= hi, got [{lo:g}, {hi:g}]")
        if key in INTEGER_KEYS and not all(abs(x) <= 2 ** 53 and float(x).is_integer() for x in (lo, hi)):
            raise DispersionError(f"{where}: {key} is a whole number: uniform [lo, hi] needs whole bounds, "
                                  f"got [{lo:g}, {hi:g}]")
        _check_range(source, table, key, lo, hi)
        return Dispersion(table, key, "uniform", (lo, hi))
    if table != "vehicle":
        raise DispersionError(f"{where}: {form} is relative to a design value; only [vehicle] "
                              f"quantities have one (use uniform)")
    if not _number(arg) or arg < 0:
        raise DispersionError(f"{where}: {form} needs a non-negative number, got {arg!r}")
    if form == "rel_uniform" and arg >= 1:
        raise DispersionError(f"{where}: rel_uniform = {arg:g} can make the value non-positive (need < 1)")
    return Dispersion(table, key, form, (float(arg),))


def parse(data, source="dispersions"):
    """A parsed dispersion mapping -> {key: Dispersion} (keys are unique across tables)."""
    if not isinstance(data, dict):
        raise DispersionError(f"{source}: expected tables [vehicle], [world], [scenario]")
    out = {}
    for table, entries in data.items():
        if table not in TABLES:
            raise DispersionError(f"{source}: unknown table [{table}] (known: {', '.join(TABLES)})")
        if not isinstance(entries, dict):
            raise DispersionError(f"{source}: {table} must be a table [{table}]")
        for key, value in entries.items():
            if key not in TABLES[table]:
                raise DispersionError(f"{source}: unknown key {key!r} in [{table}] "
                                      f"(known: {', '.join(TABLES[table])})")
            out[key] = parse_entry(source, table, key, value)
    for key, d in out.items():
        if d.form == "with" and (d.args[0] not in out or out[d.args[0]].form in ("with", "constant")):
            raise DispersionError(f"{source}: [vehicle] {key} = {{ with = {d.args[0]!r} }} needs "
                                  f"{d.args[0]} dispersed (not constant, not itself 'with')")
    return out


def load(name_or_path):
    """A preset name (``tolerance10``, ``tolerance20``, ``climb10``, ``ideal``) or a
    TOML file.  A top-level ``extends = "<preset or file>"`` starts from that
    file's tables; the file's own keys are added to them or replace them."""
    return parse(_load_tables(name_or_path, ()), source=str(name_or_path))


def _load_tables(name_or_path, seen):
    text = str(name_or_path)
    path = Path(text)
    if not path.suffix and (PRESET_DIR / f"{text}.toml").is_file():
        path = PRESET_DIR / f"{text}.toml"
    elif not path.is_file():
        known = ", ".join(sorted(p.stem for p in PRESET_DIR.glob("*.toml")))
        raise DispersionError(f"dispersions {text!r}: no such file and no such preset (presets: {known})")
    from ..tomlfile import load_toml
    data = load_toml(path, "dispersions", DispersionError)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str) or not base:
        raise DispersionError(f"dispersions {path}: extends must name a preset or a file, got {base!r}")
    if path.resolve() in seen:
        raise DispersionError(f"dispersions {path}: extends itself (through {base!r})")
    if not Path(base).is_absolute() and Path(base).suffix:
        base = str(path.parent / base)
    merged = _load_tables(base, (*seen, path.resolve()))
    for table, entries in data.items():
        if isinstance(entries, dict) and isinstance(merged.get(table), dict):
            merged[table] = {**merged[table], **entries}
        else:
            merged[table] = entries
    return merged


def to_json(dispersions):
    return {k: d.as_json() for k, d in dispersions.items()}


def from_json(data):
    return {k: Dispersion(v["table"], k, v["form"], tuple(v["args"])) for k, v in data.items()}


MAX_GRID_VALUES = 10_000   # values of one --grid quantity


def parse_grid(text):
    """``KEY=LO:HI:N`` -> (key, values): N evenly spaced values from LO to HI."""
    if "=" not in text:
        raise DispersionError(f"--grid must be KEY=LO:HI:N, got {text!r}")
    key, rng = (s.strip() for s in text.split("=", 1))
    if key not in ALL_KEYS:
        raise DispersionError(f"--grid: unknown quantity {key!r} (known: {', '.join(ALL_KEYS)})")
    parts = rng.split(":")
    try:
        from ..cliargs import _WHOLE, _float   # numbers as the docs write them: ASCII, no "1_0"
        if len(parts) != 3 or not _WHOLE.fullmatch(parts[2].strip()):
            raise ValueError
        lo, hi, n = _float(parts[0]), _float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        raise DispersionError(f"--grid {key}: expected LO:HI:N (numbers, N a whole number), got {rng!r}") from None
    if n > MAX_GRID_VALUES:
        raise DispersionError(f"--grid {key}: at most {MAX_GRID_VALUES} values a quantity, got {n}")
    if not (math.isfinite(lo) and math.isfinite(hi)) or n < 1 or (n == 1 and lo != hi) or lo > hi:
        raise DispersionError(f"--grid {key}: need finite LO <= HI and N >= 1 (N = 1 only with LO = HI), "
                              f"got {rng!r}")
    values = np.linspace(lo, hi, n)
    table = ALL_KEYS[key]
    _check_range("--grid", table, key, float(values[0]), float(values[-1]))
    if key in INTEGER_KEYS:
        if not np.allclose(values, np.round(values)):
            raise DispersionError(f"--grid {key}: {key} is a whole number of samples; {rng!r} gives fractions")
        return key, [int(round(v)) for v in values]
    return key, [float(v) for v in values]
