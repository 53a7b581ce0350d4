"""Vehicle parameters: the paper's vehicle (Table 1 + docs/derivation.md) and user files.

Every value carries its unit and where it comes from; assumptions say so.
User vehicles are TOML files with one key per parameter::

    name = "my-quad"
    extends = "paper"      # optional: inherit the keys you leave out
    m = 0.62
    f_max = 4.0
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .tomlfile import MAX_FILE_BYTES  # input files are read up to 1 MiB


class VehicleError(ValueError):
    """A vehicle definition that cannot be flown (one-line message)."""


@dataclass(frozen=True)
class Parameter:
    value: float
    unit: str
    description: str
    provenance: str


# The order of the first ten is the generated functions' `params` vector.
PARAMETER_TABLE = {
    "m": Parameter(0.5, "kg", "total mass", "Table 1"),
    "g": Parameter(9.81, "m/s^2", "gravity acceleration", "Table 1"),
    "Ixx": Parameter(5.9e-3, "kg m^2", "inertia about x_B (= I_yy)", "Table 1"),
    "Izz": Parameter(1.16e-2, "kg m^2", "inertia about z_B",
                     "Table 1 prints 1.16e-3; flat frame gives ~Ixx+Iyy = 1.18e-2; "
                     "Hou, Lu, Tu 2020 (Aerosp. Sci. Technol. 98) use 1.16e-2"),
    "l": Parameter(0.255, "m", "arm length (rotor to c.g.)", "Table 1"),
    "d": Parameter(2.4e-3, "m", "ratio of blade drag to thrust coefficient", "Table 1"),
    "kr": Parameter(6e-3, "N m s", "rotational drag", "missing from the copy; Hou, Lu, Tu 2020"),
    "kt": Parameter(6e-3, "N s/m", "translational drag", "missing from the copy; Hou, Lu, Tu 2020"),
    "IR": Parameter(1.5e-5, "kg m^2", "propeller inertia (gyroscopic moment, Eq. 5)",
                    "ASSUMPTION: typical for a vehicle of this class"),
    "b": Parameter(3.13e-5, "N s^2", "thrust coefficient, f = b w^2",
                   "ASSUMPTION: typical for a vehicle of this class"),
    "f_max": Parameter(5.0, "N", "upper thrust limit per rotor", "Sec. IV"),
    "f_min": Parameter(0.0, "N", "lower thrust limit per rotor", "Sec. IV"),
    "rate_limit": Parameter(50.0, "N/s", "thrust rate limit Delta_f per rotor", "Sec. IV"),
}
PARAM_ORDER = ("m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b")

# The physical range accepted for each parameter (inclusive, SI units): wide
# enough for any quadrotor from a 10 g toy to a 100 kg lifter, narrow enough
# that a typo (a missing "e-3", a value in the wrong unit) is refused instead of
# flown.  docs/guarantees.md documents the same table.
PHYSICAL_RANGE = {
    "m": (0.01, 100.0),
    "g": (0.5, 30.0),
    "Ixx": (1e-6, 10.0),
    "Izz": (1e-6, 20.0),
    "l": (0.01, 5.0),
    "d": (1e-5, 0.1),
    "kr": (1e-5, 1.0),
    "kt": (0.0, 10.0),
    "IR": (0.0, 0.1),
    "b": (1e-8, 1e-2),
    "f_max": (0.01, 5000.0),
    "f_min": (0.0, 5000.0),
    "rate_limit": (0.1, 1e5),
}
# |r_bar| = m g d / k_r, the hover spin after the failure (rad/s): above this a
# rotor-failure hover is not a flight but a centrifuge.
MAX_SPIN_RATE = 100.0
MAX_NAME_LENGTH = 80


def _number(key, v, source):
    """``v`` as a finite float, or a VehicleError naming ``key`` (one line)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise VehicleError(f"{source}: {key} must be a number, got {_short(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise VehicleError(f"{source}: {key} = {_short(v)} is out of range "
                           f"{_range_text(key)}") from None
    if not math.isfinite(x):
        raise VehicleError(f"{source}: {key} must be a finite number, got {x!r}")
    return x


def _short(v, n=40):
    text = repr(v)
    return text if len(text) <= n else f"{text[:n - 12]}...({len(text)} chars)"


def _range_text(key):
    lo, hi = PHYSICAL_RANGE[key]
    return f"[{lo:g}, {hi:g}] {PARAMETER_TABLE[key].unit}"


@dataclass(frozen=True)
class Vehicle:
    """Quadrotor parameters (SI units; see PARAMETER_TABLE for each)."""

    m: float
    g: float
    Ixx: float
    Izz: float
    l: float
    d: float
    kr: float
    kt: float
    IR: float
    b: float
    f_max: float
    f_min: float
    rate_limit: float
    name: str = "custom"

    def __post_init__(self):
        self.validate()

    # -- construction ----------------------------------------------------------
    @classmethod
    def paper(cls, **overrides):
        """The vehicle of Table 1 with the decisions of docs/derivation.md."""
        values = {k: p.value for k, p in PARAMETER_TABLE.items()}
        values["name"] = "paper"
        unknown = set(overrides) - set(values)
        if unknown:
            raise VehicleError(f"unknown vehicle parameter(s): {', '.join(sorted(unknown))}")
        values.update(overrides)
        return cls(**values)

    @classmethod
    def from_toml(cls, path):
        """Load a vehicle from a TOML file (see module docstring); at most 1 MiB."""
        from .tomlfile import load_toml
        path = Path(path)
        data = load_toml(path, "vehicle file", VehicleError)
        return cls.from_mapping(data, source=str(path))

    @classmethod
    def from_mapping(cls, data, source="vehicle"):
        """A vehicle from {key: number}, ``name`` and ``extends`` (TOML's keys)."""
        data = dict(data)
        name = data.pop("name", Path(source).stem)
        extends = data.pop("extends", None)
        if not isinstance(name, str):
            raise VehicleError(f"{source}: name must be a string, got {_short(name)}")
        unknown = sorted(set(data) - set(PARAMETER_TABLE))
        if unknown:
            raise VehicleError(f"{source}: unknown key(s) {_short(', '.join(unknown), 120)}; "
                               f"known: {', '.join(PARAMETER_TABLE)}")
        if extends is not None:
            if extends != "paper":
                raise VehicleError(f"{source}: extends = {_short(extends)}; only 'paper' is known")
            base = {k: p.value for k, p in PARAMETER_TABLE.items()}
        else:
            base = {}
        missing = [k for k in PARAMETER_TABLE if k not in data and k not in base]
        if missing:
            raise VehicleError(f"{source}: missing key(s) {', '.join(missing)} "
                               "(or set extends = \"paper\")")
        values = {k: _number(k, v, source) for k, v in {**base, **data}.items()}
        try:
            return cls(name=name, **values)
        except VehicleError as e:
            raise VehicleError(f"{source}: {e}") from None

    def replace(self, **changes):
        """A copy with ``changes`` (validated like any vehicle)."""
        unknown = sorted(set(changes) - set(PARAMETER_TABLE) - {"name"})
        if unknown:
            raise VehicleError(f"unknown vehicle parameter(s): {', '.join(unknown)}")
        return replace(self, **changes)

    # -- checks --------------------------------------------------------------
    def validate(self):
        """Refuse what cannot be flown: non-numbers, NaN/inf, values outside
        PHYSICAL_RANGE, f_min >= f_max, Izz > 2 Ixx (no rigid body has it),
        a floor too high to hover on (4 f_min >= m g),
        a hover the two remaining opposite rotors cannot hold (2 f_max < m g)
        and a hover spin |r_bar| above MAX_SPIN_RATE."""
        if not isinstance(self.name, str) or not self.name.strip() or len(self.name) > MAX_NAME_LENGTH \
                or not self.name.isprintable():
            raise VehicleError(f"vehicle name must be 1 to {MAX_NAME_LENGTH} printable characters, "
                               f"got {_short(self.name)}")
        for k in PARAMETER_TABLE:
            v = _number(k, getattr(self, k), "vehicle")
            lo, hi = PHYSICAL_RANGE[k]
            if not lo <= v <= hi:
                raise VehicleError(f"vehicle parameter {k} = {v:g} {PARAMETER_TABLE[k].unit} is outside "
                                   f"its physical range {_range_text(k)}")
        if self.f_min >= self.f_max:
            raise VehicleError(f"f_min ({self.f_min:g} N) must be below f_max ({self.f_max:g} N)")
        if self.Izz > 2 * self.Ixx * (1 + 1e-9):
            raise VehicleError(f"Izz = {self.Izz:g} kg m^2 exceeds Ixx + Iyy = {2 * self.Ixx:g} kg m^2 "
                               "(no rigid body has that)")
        weight = self.m * self.g
        if 4 * self.f_min >= weight:
            raise VehicleError(
                f"f_min = {self.f_min:g} N is too high to hover: the four rotors at their lowest thrust "
                f"lift 4 f_min = {4 * self.f_min:g} N >= m g = {weight:g} N")
        if 2 * self.f_max < weight:
            raise VehicleError(
                f"the two remaining opposite rotors cannot hover this vehicle: "
                f"2 f_max = {2 * self.f_max:g} N < m g = {weight:g} N")
        if self.spin_rate > MAX_SPIN_RATE:
            raise VehicleError(f"hover spin |r_bar| = m g d / kr = {self.spin_rate:.4g} rad/s exceeds "
                               f"{MAX_SPIN_RATE:g} rad/s (check d and kr)")

    # -- views -----------------------------------------------------------------
    @property
    def params(self):
        """The `params` vector of the generated functions (C API order)."""
        return np.array([getattr(self, k) for k in PARAM_ORDER], dtype=float)

    @property
    def spin_rate(self):
        """|r_bar| = m g d / k_r, the magnitude of the hover spin (rad/s)."""
        return self.m * self.g * self.d / self.kr

    def describe(self):
        """A table of values, units and provenance."""
        lines = [f"vehicle {self.name!r}"]
        for k, p in PARAMETER_TABLE.items():
            lines.append(f"  {k:<10} = {getattr(self, k):<10g} {p.unit:<7} {p.description} [{p.provenance}]")
        return "\n".join(lines)
