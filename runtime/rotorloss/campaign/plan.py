"""A campaign's plan: which flights, and the exact specification of each.

Flights are numbered ``K = (s * n_rotors + j) * n_draws + i`` over the
scenarios ``s``, the failed rotors ``j`` and the draws ``i``.  Flight K's
draws depend only on (seed, i): every failed rotor and scenario of draw i
meets the same true vehicle, world and scenario (common random numbers, so
rotors and scenarios are compared on equal terms), and the result of a
flight does not depend on how many processes or machines fly the campaign.
With a grid, draw ``i`` sits at grid point ``i // n`` (its repeat ``i % n``).
"""
from __future__ import annotations

import itertools
import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..limits import RANGES
from ..vehicle import PARAMETER_TABLE, Vehicle
from . import dispersions as dsp

SCENARIOS = ("failure", "outer", "inner", "healthy")
ROTORS = (1, 2, 3, 4)
# initial altitude of each scenario's default initial state (m): scenarios.py
# FAILURE_START and Table 3
_START_Z = {"failure": 2.0, "outer": 5.0, "healthy": 2.0}
# bounds before work: a campaign's size and a flight's length (the flight's as simulate's)
MAX_FLIGHTS = 1_000_000
MAX_DURATION = RANGES["duration"][1]   # s, as simulate's
CLIMB_START_MIN_Z = 0.5  # m: the lowest start of a commanded climb to its failure point


# a drawn direction (uniform in [0, 2 pi)) follows each of these quantities
_DIRECTIONS = {"speed": "heading", "tilt": "tilt_heading"}
_DIRECTION_OF = {v: k for k, v in _DIRECTIONS.items()}


class CampaignError(ValueError):
    """A campaign that cannot be set up or resumed (one-line message)."""


@dataclass
class Plan:
    """Everything that fixes a campaign's results (stored with it, compared on --resume)."""

    scenarios: list
    rotors: list
    n: int
    seed: int
    duration: float
    dispersions: dict            # key -> Dispersion
    grid: list = field(default_factory=list)   # [(key, [values])]
    design: dict = field(default_factory=lambda: vehicle_mapping(Vehicle.paper()))
    controller: str = "robust"   # outer_design.CONTROLLERS: "robust" (the defaults), "fixed", "legacy"

    def __post_init__(self):
        for s in self.scenarios:
            if s not in SCENARIOS:
                raise CampaignError(f"unknown scenario {s!r} (known: {', '.join(SCENARIOS)})")
        for j in self.rotors:
            if j not in ROTORS:
                raise CampaignError(f"failed rotor must be 1, 2, 3 or 4, got {j!r}")
        if not self.scenarios or not self.rotors:
            raise CampaignError("a campaign needs at least one scenario and one failed rotor")
        from ..outer_design import CONTROLLERS
        if self.controller not in CONTROLLERS:
            raise CampaignError(f"unknown controller {self.controller!r} (known: {', '.join(CONTROLLERS)})")
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise CampaignError(f"--n must be a positive whole number, got {self.n!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise CampaignError(f"--duration must be positive, got {self.duration!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise CampaignError(f"--seed must be a non-negative whole number, got {self.seed!r}")
        keys = [k for k, _ in self.grid]
        if len(set(keys)) != len(keys):
            raise CampaignError(f"--grid names a quantity twice: {', '.join(keys)}")
        if self.n_flights > MAX_FLIGHTS:
            raise CampaignError(f"the campaign would fly {self.n_flights:.4g} flights, over the limit of "
                                f"{MAX_FLIGHTS:,} (fewer --n, scenarios, rotors or grid points)")
        if self.duration > MAX_DURATION:
            raise CampaignError(f"--duration must be at most {MAX_DURATION:g} s, got {self.duration:g}")
        from ..defaults import DEFAULT_RATE
        from ..limits import LimitError, whole_periods
        try:
            whole_periods(self.duration, DEFAULT_RATE)   # the campaign's controller rate
        except LimitError as e:
            raise CampaignError(str(e)) from None
        self._check_design_vehicle()
        self._check_feasible()

    def refuse_idle_options(self):
        """Refuse, for a new campaign, options that some of its flights would not
        use: a --grid over a quantity a scenario does not fly (its flights would
        be the same at every grid point), --detector without the failure
        scenario.  (Not part of a stored plan's validation: a campaign stored
        before these refusals is still resumed and replayed.)"""
        for k in self.grid_keys:
            idle = [s for s in self.scenarios if not applies(k, s)]
            if idle:
                raise CampaignError(f"--grid {k}: the {' and '.join(idle)} scenario{'s' if len(idle) > 1 else ''} "
                                    f"fl{'y' if len(idle) > 1 else 'ies'} no {k} (grid the scenarios it "
                                    f"applies to on their own)")
        if "detector" in self.dispersions and "failure" not in self.scenarios:
            raise CampaignError("--detector applies to the failure scenario only (the healthy "
                                "scenario always flies the detector; outer and inner start fault tolerant)")

    def _check_design_vehicle(self):
        """A design vehicle that can be flown and designed on: a vehicle, and
        one that leaves every scheduled fault-tolerant design of the
        controller a vehicle (before any flight, not as each flight's error)."""
        from ..design import scheduled_vehicles
        from ..outer_design import controller_designs
        from ..vehicle import VehicleError
        design = Vehicle(**self.design)
        outer, _ = controller_designs(self.controller)
        try:
            scheduled_vehicles(design, outer.schedule)
        except VehicleError as e:
            raise CampaignError(f"--vehicle: {e}") from None

    def _check_feasible(self):
        """Refuse what no flight of this plan could fly (before any flight)."""
        lo = {k: self._bounds(k)[0] for k in self.quantities}
        hi = {k: self._bounds(k)[1] for k in self.quantities}
        if "failure" in self.scenarios:
            t_fail = hi.get("t_fail", dsp.SCENARIO_KEYS["t_fail"][0])
            delay = hi.get("detect_delay", dsp.SCENARIO_KEYS["detect_delay"][0])
            if t_fail + delay >= self.duration:
                raise CampaignError(f"failure scenario: t_fail up to {t_fail:g} s + detect_delay up to "
                                    f"{delay:g} s is not before the end of the flight ({self.duration:g} s)")
        from ..outer_design import controller_designs
        outer, nominal = controller_designs(self.controller)
        if "failure" in self.scenarios and "tilt" in hi:
            lim = outer.tilt_ref_max  # the healthy law's too
            if hi["tilt"] > lim:
                raise CampaignError(f"failure scenario: a bank of up to {hi['tilt']:g} rad is more than "
                                    f"the healthy law's tilt limit ({lim:g} rad)")
            if hi["tilt"] > 0 and not lo.get("manoeuvre", dsp.SCENARIO_KEYS["manoeuvre"][0]) > 0:
                raise CampaignError("failure scenario: a bank needs a manoeuvre of positive duration")
        if "failure" in self.scenarios and "climb" in hi:
            for what, v, v_max in (("climb", hi["climb"], nominal.v_up),
                                   ("descent", -lo["climb"], nominal.v_down)):
                if v_max > 0 and v > v_max:
                    raise CampaignError(f"failure scenario: a {what} of up to {v:g} m/s is faster than "
                                        f"the healthy law's {what} limit ({v_max:g} m/s)")
            # a climb to the failure point starts below it by climb * t_fail
            z_fail = _START_Z["failure"] + lo.get("dz", 0.0)
            t_fail = hi.get("t_fail", dsp.SCENARIO_KEYS["t_fail"][0])
            if hi["climb"] > 0 and z_fail - hi["climb"] * t_fail < CLIMB_START_MIN_Z:
                raise CampaignError(
                    f"failure scenario: climbing at up to {hi['climb']:g} m/s until t_fail up to "
                    f"{t_fail:g} s starts below {CLIMB_START_MIN_Z:g} m (failure at {z_fail:g} m): "
                    f"dz must be at least "
                    f"{CLIMB_START_MIN_Z + hi['climb'] * t_fail - _START_Z['failure']:g} m")
        for s, z in _START_Z.items():
            if s in self.scenarios and "dz" in lo and z + lo["dz"] < 0:
                raise CampaignError(f"{s} scenario: dz down to {lo['dz']:g} m starts below ground "
                                    f"(start altitude {z:g} m)")

    def _bounds(self, key):
        if key in self.grid_keys:
            vals = dict(self.grid)[key]
            return min(vals), max(vals)
        d = self.dispersions[key]
        if d.form == "with":
            lo, hi = self._bounds(d.args[0])
            other = self.design[d.args[0]]
            return self.design[key] * lo / other, self.design[key] * hi / other
        if d.form == "constant":
            return d.args[0], d.args[0]
        if d.form == "uniform":
            return d.args
        design = self.design[key]
        a = d.args[0] if d.form == "rel_uniform" else 5 * d.args[0]
        return design * (1 - a), design * (1 + a)

    # -- sizes and numbering -------------------------------------------------------
    @property
    def grid_keys(self):
        return [k for k, _ in self.grid]

    @property
    def grid_points(self):
        return list(itertools.product(*(v for _, v in self.grid))) if self.grid else [()]

    @property
    def n_draws(self):
        return self.n * math.prod(len(v) for _, v in self.grid)

    def grid_point(self, i):
        """Grid point ``i`` in the order of ``grid_points`` (the last key fastest)."""
        point = []
        for _, values in reversed(self.grid):
            i, r = divmod(i, len(values))
            point.append(values[r])
        return tuple(reversed(point))

    @property
    def n_flights(self):
        return len(self.scenarios) * len(self.rotors) * self.n_draws

    @property
    def quantities(self):
        """Every quantity with a value per flight: dispersions, then grid keys (file order)."""
        keys = list(self.dispersions) + [k for k in self.grid_keys if k not in self.dispersions]
        table_order = {t: i for i, t in enumerate(dsp.TABLES)}
        return sorted(keys, key=lambda k: (table_order[dsp.ALL_KEYS[k]], list(dsp.TABLES[dsp.ALL_KEYS[k]]).index(k)))

    def columns(self):
        """Drawn-value columns of flights.csv (``heading`` follows ``speed``,
        ``tilt_heading`` follows ``tilt``)."""
        out = []
        for k in self.quantities:
            out.append(k)
            if k in _DIRECTIONS:
                out.append(_DIRECTIONS[k])
        return out

    def locate(self, flight):
        """flight K -> (scenario, rotor, draw index)."""
        if not 0 <= flight < self.n_flights:
            raise CampaignError(f"flight {flight} is not in this campaign (0..{self.n_flights - 1})")
        block, draw = divmod(flight, self.n_draws)
        s, j = divmod(block, len(self.rotors))
        return self.scenarios[s], self.rotors[j], draw

    # -- one flight ----------------------------------------------------------------
    def draws(self, draw):
        """The drawn values of draw index ``draw`` (all scenarios' keys).

        Every failed rotor and scenario of a campaign flies the same draws:
        each is computed once per plan (a plan is not changed once made)."""
        cache = self.__dict__.setdefault("_draws", {})
        if draw not in cache:
            cache[draw] = self._draw_values(draw)
        return dict(cache[draw])

    def _draw_values(self, draw):
        point = dict(zip(self.grid_keys, self.grid_point(draw // self.n)))
        values = {}
        later = []
        for k in self.quantities:
            if k in point:
                values[k] = point[k]
            elif self.dispersions[k].form == "with":
                later.append(k)
                continue
            else:
                values[k] = self.dispersions[k].draw(self.seed, draw, self.design.get(k))
            if k in _DIRECTIONS:
                name = _DIRECTIONS[k]
                rng = np.random.default_rng(np.random.SeedSequence(
                    self.seed, spawn_key=(draw, zlib.crc32(f"scenario.{name}".encode()))))
                values[name] = float(rng.uniform(0.0, 2 * np.pi))
        for k in later:
            other = self.dispersions[k].args[0]
            values[k] = self.dispersions[k].draw(self.seed, draw, self.design[k],
                                                 values[other] / self.design[other])
        return {k: values[k] for k in self.columns() if k in values}

    def world_seed(self, draw):
        """The world's random seed (sensor noise) of draw ``draw``."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(draw, zlib.crc32(b"world.seed")))
        return int(ss.generate_state(1, np.uint32)[0])

    def spec(self, flight):
        """The complete, JSON-ready specification of flight K (what ``fly`` needs)."""
        scenario, rotor, draw = self.locate(flight)
        values = self.draws(draw)
        used = {k: v for k, v in values.items() if applies(k, scenario)}
        true_vehicle = {**self.design, **{k: v for k, v in used.items() if k in dsp.VEHICLE_KEYS}}
        world = {k: d[0] for k, d in dsp.WORLD_KEYS.items()}
        world.update({k: v for k, v in used.items() if k in dsp.WORLD_KEYS})
        seed = self.world_seed(draw)
        world["seed"] = seed
        scen = {k: used.get(k, d[0]) for k, d in dsp.SCENARIO_KEYS.items() if scenario in d[2]}
        if scenario == "failure":
            # the healthy phase coasts at the drawn velocity (and accelerates at the drawn bank)
            scen["coast"] = "speed" in used or "tilt" in used
            scen["heading"] = used.get("heading", 0.0)
            if "tilt" in used:
                scen["tilt_heading"] = used.get("tilt_heading", 0.0)
        return {"flight": flight, "draw": draw, "seed": seed, "scenario": scenario, "rotor": rotor,
                "duration": self.duration, "drawn": used, "design_vehicle": dict(self.design),
                "true_vehicle": true_vehicle, "world": world, "scenario_values": scen,
                "controller": self.controller}

    # -- storage -------------------------------------------------------------------
    def to_json(self):
        return {"scenarios": list(self.scenarios), "rotors": list(self.rotors), "n": self.n,
                "seed": self.seed, "duration": self.duration,
                "dispersions": dsp.to_json(self.dispersions),
                "grid": [[k, list(v)] for k, v in self.grid], "design": dict(self.design),
                "controller": self.controller,
                "controller_designs": controller_designs_json(self.controller),
                "world": world_json()}

    @classmethod
    def from_json(cls, data):
        return cls(scenarios=list(data["scenarios"]), rotors=list(data["rotors"]), n=int(data["n"]),
                   seed=int(data["seed"]), duration=float(data["duration"]),
                   dispersions=dsp.from_json(data["dispersions"]),
                   grid=[(k, list(v)) for k, v in data["grid"]], design=dict(data["design"]),
                   controller=data.get("controller", "robust"))


# the world a campaign was flown in, when its plan records none: the builds
# before the motors were exact in time moved them once per 0.5 ms RK4 step
WORLD_BEFORE = {"motors": "staircase", "max_step_s": 5e-4}


def world_json():
    """How this build's world integrates a flight (docs/world.md), as stored
    with a campaign: its motor model and the longest default RK4 step.  A
    campaign is resumed, and its flights replay as stored, only in the world
    it was flown in."""
    from ..defaults import MAX_DEFAULT_STEP
    # thrust_model: what the world seeds the controller's thrust model with at
    # a failure or healthy flight's start ("design": nothing, the design's own
    # hover; a world stored without the key seeded the true vehicle's hover)
    return {"motors": "exact", "max_step_s": MAX_DEFAULT_STEP, "thrust_model": "design"}


def describe_world(world):
    seed = {"design": "the design's hover"}.get(world.get("thrust_model"), "the true vehicle's hover")
    return (f"motors {world['motors']}, RK4 steps of at most {1e3 * world['max_step_s']:g} ms, "
            f"the controller's thrust model started at {seed}")


def controller_designs_json(name):
    """What the named controller is in this build (its outer-loop, healthy-law
    and detector designs), as stored with a campaign: a campaign is resumed,
    and its flights replay, only with the controller it was flown with."""
    import json
    from dataclasses import asdict
    from ..outer_design import DetectorDesign, controller_designs
    outer, nominal = controller_designs(name)
    return json.loads(json.dumps({"outer": asdict(outer), "nominal": asdict(nominal),
                                  "detector": asdict(DetectorDesign())}))


def applies(key, scenario):
    """Whether quantity ``key`` takes part in ``scenario`` (t_fail only in failure, ...)."""
    base = _DIRECTION_OF.get(key, key)
    if base in dsp.SCENARIO_KEYS:
        return scenario in dsp.SCENARIO_KEYS[base][2]
    return True


def vehicle_mapping(vehicle: Vehicle):
    """A vehicle as a JSON-ready mapping of its parameters (and name)."""
    return {**{k: float(getattr(vehicle, k)) for k in PARAMETER_TABLE}, "name": vehicle.name}
