"""Vehicle parameters: the paper's vehicle (Table 1 + NOTES.md) and user files.

Every value carries its unit and where it comes from; assumptions say so.
User vehicles are TOML files with one key per parameter::

    name = "my-quad"
    extends = "paper"      # optional: inherit the keys you leave out
    m = 0.62
    f_max = 4.0
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np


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

_POSITIVE = ("m", "g", "Ixx", "Izz", "l", "d", "kr", "b", "rate_limit")
_NON_NEGATIVE = ("kt", "IR", "f_min")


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
        """The vehicle of Table 1 with the decisions of NOTES.md."""
        values = {k: p.value for k, p in PARAMETER_TABLE.items()}
        values["name"] = "paper"
        unknown = set(overrides) - set(values)
        if unknown:
            raise VehicleError(f"unknown vehicle parameter(s): {', '.join(sorted(unknown))}")
        values.update(overrides)
        return cls(**values)

    @classmethod
    def from_toml(cls, path):
        """Load a vehicle from a TOML file (see module docstring)."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise VehicleError(f"vehicle file not found: {path}") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise VehicleError(f"vehicle file {path} is not valid TOML: {e}") from None
        return cls.from_mapping(data, source=str(path))

    @classmethod
    def from_mapping(cls, data, source="vehicle"):
        data = dict(data)
        name = data.pop("name", Path(source).stem)
        extends = data.pop("extends", None)
        unknown = sorted(set(data) - set(PARAMETER_TABLE))
        if unknown:
            raise VehicleError(f"{source}: unknown key(s) {', '.join(unknown)}; "
                               f"known: {', '.join(PARAMETER_TABLE)}")
        if extends is not None:
            if extends != "paper":
                raise VehicleError(f"{source}: extends = {extends!r}; only 'paper' is known")
            base = {k: p.value for k, p in PARAMETER_TABLE.items()}
        else:
            base = {}
        missing = [k for k in PARAMETER_TABLE if k not in data and k not in base]
        if missing:
            raise VehicleError(f"{source}: missing key(s) {', '.join(missing)} "
                               "(or set extends = \"paper\")")
        values = {**base, **data}
        for k, v in values.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise VehicleError(f"{source}: {k} must be a number, got {v!r}")
        return cls(name=str(name), **{k: float(v) for k, v in values.items()})

    def replace(self, **changes):
        return replace(self, **changes)

    # -- checks --------------------------------------------------------------
    def validate(self):
        for f in fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise VehicleError(f"vehicle parameter {f.name} must be a finite number, got {v!r}")
        for k in _POSITIVE:
            if getattr(self, k) <= 0:
                raise VehicleError(f"vehicle parameter {k} must be positive, got {getattr(self, k)!r}")
        for k in _NON_NEGATIVE:
            if getattr(self, k) < 0:
                raise VehicleError(f"vehicle parameter {k} must be non-negative, got {getattr(self, k)!r}")
        if self.f_min >= self.f_max:
            raise VehicleError(f"f_min ({self.f_min} N) must be below f_max ({self.f_max} N)")
        weight = self.m * self.g
        if 2 * self.f_max < weight:
            raise VehicleError(
                f"the two remaining opposite rotors cannot hover this vehicle: "
                f"2 f_max = {2 * self.f_max:g} N < m g = {weight:g} N")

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
