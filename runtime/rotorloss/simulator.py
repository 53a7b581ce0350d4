"""Closed-loop simulation: the onboard controller in a verification world.

The controller (csrc/rotorloss.c) is the module a vehicle would fly: it is
built from a :class:`~rotorloss.design.Design` on the *design* vehicle and
sees only measurements.  The world (csrc/world.c) has its own *true*
vehicle, motors (lag, rate limit, saturation), sensors (noise, gyro bias,
latency) and the failure; it calls the controller through its public C API
once per controller period.  Python prepares both and reads the log; 60 s of
flight at the default step (the 1 ms period) takes a few tens of milliseconds.
"""
from __future__ import annotations

import ctypes
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .defaults import DEFAULT_RATE, INNER_LOOP_NAMES, default_step
from .failure_case import FailureCase
from .metrics import settled_after

_CSRC = Path(__file__).resolve().parent / "csrc"


def _log_columns():
    """The log's column names, read from csrc/world.h (the C side writes them)."""
    text = (_CSRC / "world.h").read_text()
    m = re.search(r"#define RL_LOG_COLUMN_NAMES((?:\s*\\\s*\n\s*\"[^\"]*\")+)", text)
    return tuple("".join(re.findall(r"\"([^\"]*)\"", m.group(1))).split(","))


LOG_COLUMNS = _log_columns()
STATUS = {0: "ok", 1: "lost_control", 2: "crashed", 4: "interrupted"}
STATE_NAMES = LOG_COLUMNS[1:13]

# Table 3 of the paper (also the inner-loop initial condition, docs/derivation.md).
TABLE3 = np.array([0.075, 0.025, 0.1, 0.03, 0.02, 2.7, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0])

# Limits on the work one flight may take (README, "Guarantees").
MAX_LOG_BYTES = 2 << 30          # the per-sample log
MAX_RK4_STEPS = 4_000_000_000    # integration steps of one flight
MAX_STEPS_PER_SAMPLE = 1_000_000

# the world's motor models: exact in time (the default), or the thrust moved once
# per RK4 step and held over it (the integration study's comparison)
MOTOR_MODELS = ("exact", "staircase")

WORLD_KEYS = {"tau_motor": (0.0, 1.0), "noise_attitude": (0.0, 1.0), "noise_rate": (0.0, 10.0),
              "noise_position": (0.0, 10.0), "noise_velocity": (0.0, 10.0),
              "gyro_bias": (0.0, 1.0), "latency_samples": (0, 64), "seed": (0, 2 ** 63 - 1),
              "fail_fraction": (0.0, 1.0)}


class ConfigError(ValueError):
    """A simulation that cannot be set up (bad input)."""


@dataclass
class SimulationResult:
    """A flight: the log (one row per controller sample), its status and summary.

    ``vehicle`` is the true vehicle (the plant), ``design_vehicle`` the
    controller's; ``r_bar`` is the controller's hover spin.  ``summary`` is
    what the world computed on the fly; ``measurements`` (when asked for) the
    12 measurements the controller received each sample.
    """

    log: np.ndarray
    status: str
    rotor: int
    r_bar: float
    vehicle: object
    settings: dict = field(default_factory=dict)
    design_vehicle: object = None
    summary: dict = field(default_factory=dict)
    measurements: np.ndarray | None = None

    @property
    def columns(self):
        """Logged columns; the outer references only when the outer loop flew."""
        return LOG_COLUMNS if self.settings.get("outer") else LOG_COLUMNS[:-3]

    @property
    def table(self):
        return self.log[:, :len(self.columns)]

    def __getitem__(self, name):
        return self.log[:, LOG_COLUMNS.index(name)]

    @property
    def t(self):
        return self["t"]

    def saturation_times(self, tol=1e-9):
        """Seconds each rotor spent on its lower and upper thrust limit."""
        v = self.vehicle
        dt = np.diff(self.t, append=self.t[-1])
        out = {}
        for j in range(1, 5):
            f = self[f"f{j}"]
            out[f"f{j}"] = {"at_f_min_s": float(np.sum(dt[f <= v.f_min + tol])),
                            "at_f_max_s": float(np.sum(dt[f >= v.f_max - tol]))}
        return out

    def settling_time(self, signal, band, ref=None):
        """First time after which |signal - ref| stays within band (nan if never)."""
        e = np.abs(self[signal] - (self[ref] if isinstance(ref, str) else (ref or 0.0)))
        ts = settled_after(self.t, e <= band)
        return float("nan") if ts is None else ts


def _finite(name, value, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ConfigError(f"{name} = {v:g} is outside [{lo_s}, {hi_s}]")
    return v


def gyro_bias_axes(bound, seed):
    """A flight's constant gyro bias (p, q, r) for the world key ``gyro_bias``
    = ``bound``: uniform within +-bound per axis, from the world's seed."""
    return np.random.default_rng(seed).uniform(-bound, bound, 3) if bound else np.zeros(3)


def _whole(name, value, lo, hi):
    """A whole number within [lo, hi], exactly: an integer as given (never
    through a float, which would round one above 2**53), or a float that is
    a whole number below 2**53 (where every integer is a float, and a float
    is the number written)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        v = int(value)
    else:
        f = _finite(name, value)
        if f != int(f):
            raise ConfigError(f"{name} must be a whole number, got {value!r}")
        if abs(f) >= 2 ** 53:
            raise ConfigError(f"{name} = {value!r} is a float beyond 2**53, where it may not be the "
                              f"number written: give it as an integer")
        v = int(f)
    if not lo <= v <= hi:
        raise ConfigError(f"{name} = {v} is outside [{lo}, {hi}]")
    return v


def _vector(name, value, n):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {n} numbers") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be {n} finite numbers, got shape {a.shape}")
    return a


class Simulator:
    """The onboard controller of ``case.vehicle`` flying a world of its own.

    Parameters
    ----------
    case : FailureCase
        The failed rotor (and the design vehicle ``case.vehicle``).
    crossover : float, optional
        Inner-loop crossover (rad/s) of the ``inner='full'`` loop.
    rate_hz : float
        Controller rate (default 1 kHz).
    dt : float, optional
        RK4 step (s); the controller period must be a whole number of steps.
        Default: the period in the fewest whole steps of at most 1 ms
        (``defaults.default_step``; the motors are exact in time,
        docs/world.md).
    motors : {'exact', 'staircase'}
        The world's motor model: exact in time (default), or the thrust
        moved once per step and held over it (the model before, for the
        integration study).
    tilt_limit : float
        |phi| or |theta| beyond this is loss of control (rad).
    inner : {'parked', 'full', None}
        The inner loop: 'parked' flies every scenario; 'full' is the
        crossover-study loop (Sec. IV.A). None: 'full' when a crossover is
        given, else 'parked'.
    true_vehicle : Vehicle, optional
        The plant's vehicle (default: the design vehicle).
    precision : {'double', 'float'}
        Which build of the controller flies.
    world : dict, optional
        Motors and sensors: tau_motor (s), noise_attitude (rad), noise_rate
        (rad/s), noise_position (m), noise_velocity (m/s) - standard
        deviations per sample -, gyro_bias (rad/s, a per-axis constant, or its
        uniform bound when drawn), latency_samples, seed, fail_fraction.
        Default: ideal (the paper's scenarios).
    outer_design, nominal_design : OuterLoopDesign, NominalDesign, optional
    """

    def __init__(self, case: FailureCase, crossover=None, rate_hz=DEFAULT_RATE, dt=None,
                 tilt_limit=1.2, inner=None, true_vehicle=None, precision="double", world=None,
                 outer_design=None, nominal_design=None, inner_weights=None, detector_design=None,
                 tau_motor_model=None, motors="exact"):
        from .design import build_design
        from .native import GeneratedCodeError, flight_library
        rate_hz = _finite("controller rate", rate_hz)
        if not rate_hz > 0:
            raise ConfigError(f"controller rate must be positive, got {rate_hz!r}")
        dt = default_step(rate_hz) if dt is None else _finite("integration step", dt)
        if not dt > 0:
            raise ConfigError(f"integration step must be positive, got {dt!r}")
        self.tilt_limit = _finite("tilt limit", tilt_limit, 1e-3, 1.4)
        if motors not in MOTOR_MODELS:
            raise ConfigError(f"motors must be one of {', '.join(MOTOR_MODELS)}, got {motors!r}")
        self.motors = motors
        if case.library.lib is None:
            raise ConfigError("the simulator needs the compiled C backend (no C compiler found)")
        self.case = case
        self.vehicle = case.vehicle
        self.true_vehicle = true_vehicle or case.vehicle
        Ts = 1.0 / rate_hz
        steps = Ts / dt
        if steps < 1 - 1e-9:
            raise ConfigError(f"integration step {dt:g} s is longer than the controller period {Ts:g} s")
        if steps > MAX_STEPS_PER_SAMPLE:
            raise ConfigError(f"integration step {dt:g} s gives {steps:.3g} steps per controller "
                              f"period (limit {MAX_STEPS_PER_SAMPLE:g})")
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"controller period {Ts:g} s is not a whole number of {dt:g} s steps")
        self.steps_per_sample = int(round(steps))
        self.dt = Ts / self.steps_per_sample
        self.rate_hz = rate_hz
        inner = inner or ("full" if crossover is not None else "parked")
        try:
            self.onboard = build_design(self.vehicle, rate_hz=rate_hz, precision=precision,
                                        inner=inner, crossover=crossover,
                                        outer=outer_design, nominal=nominal_design,
                                        weights=inner_weights, detector=detector_design,
                                        **({} if tau_motor_model is None else
                                           {"tau_motor_model": tau_motor_model}))
            # the Python-side design (python-control) only when asked for: a
            # campaign worker flies the onboard struct alone (docs/robustness.md)
            self._inner_args = (self.vehicle, case.rotor, inner, crossover, float(rate_hz),
                                tuple(sorted((inner_weights or {}).items())))
            self._inner_loop = None
            self._flight = flight_library(precision)
        except GeneratedCodeError as e:
            raise ConfigError(str(e)) from None
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.precision = precision
        self.inner = inner
        self.world = self._check_world(world or {})

    @staticmethod
    def _check_world(world):
        unknown = sorted(set(world) - set(WORLD_KEYS))
        if unknown:
            raise ConfigError(f"unknown world key(s) {', '.join(unknown)}; known: {', '.join(WORLD_KEYS)}")
        out = {}
        for k, v in world.items():
            lo, hi = WORLD_KEYS[k]
            if k == "gyro_bias" and not np.isscalar(v):
                out[k] = [_finite(f"world.{k}", x, -hi, hi) for x in _vector(f"world.{k}", v, 3)]
                continue
            if k in ("latency_samples", "seed"):
                out[k] = _whole(f"world.{k}", v, lo, hi)
                continue
            out[k] = _finite(f"world.{k}", v, lo, hi)
        return out

    def run(self, duration, x0=None, refs=(0.0, 0.0, None), outer=None, check_ground=True, f0=None,
            failure=None, measurements=False, log=True, defer=False):
        """Fly for ``duration`` seconds from ``x0`` (default Table 3).

        refs : (phi_d, theta_d, r_d) of the inner-loop-only flight; r_d None means r_bar.
        outer : dict with ``target`` (position set point, m): fly both loops.
            Optional ``waypoints`` [(t, position)], and ``ramp`` (start, rate,
            until): the set point moves from ``start`` (m) at ``rate`` (m/s),
            fed forward as a velocity, until ``until`` (s), then becomes
            ``target``; ``manoeuvre`` (accel, from): the guidance feeds the
            Earth-frame acceleration ``accel`` (m/s^2) forward from ``from``
            (s) on (rl_set_feedforward; the hand-over clears both).
        failure : dict with ``t_fail`` and ``detect_delay`` (s): the healthy
            vehicle flies on four rotors until t_fail; the world reports the
            failure to the controller detect_delay later (needs ``outer``).
            Optional ``fail_fraction``: thrust the failed rotor keeps.
        measurements : also return the measurements the controller received.
        log : False returns only the on-the-fly summary (campaigns).
        defer : with ``log=False``, return a :class:`PendingFlight` instead of
            flying: :func:`fly_lanes` flies several side by side (campaigns).
        """
        if defer and (log or measurements):
            raise ConfigError("a deferred flight is metrics only (log=False, no measurements)")
        duration = _finite("duration", duration)
        if not duration > 0:
            raise ConfigError(f"duration must be positive, got {duration!r}")
        case, tv = self.case, self.true_vehicle
        x0 = TABLE3.copy() if x0 is None else _vector("initial state (phi, theta, psi, p, q, r, x, y, z, "
                                                      "vx, vy, vz)", x0, 12)
        n_samples = int(round(duration * self.rate_hz))
        if n_samples * self.steps_per_sample > MAX_RK4_STEPS:
            raise ConfigError(f"the flight needs {n_samples * self.steps_per_sample:.3g} RK4 steps "
                              f"(limit {MAX_RK4_STEPS:.3g}): shorten --duration or lengthen --step")
        ncol = len(LOG_COLUMNS)
        log_bytes = (n_samples + 1) * ncol * 8 * (1 + (12 / ncol if measurements else 0))
        if log and log_bytes > MAX_LOG_BYTES:
            raise ConfigError(f"the flight's log would take {log_bytes / 2**30:.3g} GiB (limit "
                              f"{MAX_LOG_BYTES / 2**30:g} GiB): shorten --duration or lower --rate")
        if failure and not outer:
            raise ConfigError("a mid-flight failure needs the outer loop (a position target)")
        W = self._flight.structs["rl_world_config"]()
        W.params[:] = list(tv.params)
        W.f_min, W.f_max, W.rate_limit = tv.f_min, tv.f_max, tv.rate_limit
        W.dt, W.steps_per_sample, W.n_samples = self.dt, self.steps_per_sample, n_samples
        W.tilt_limit, W.check_ground = self.tilt_limit, int(bool(check_ground))
        W.fail_rotor = case.rotor
        W.fail_fraction = float(self.world.get("fail_fraction", 0.0))
        W.report = 1
        W.hold[:] = list(x0[6:9])
        W.yaw = x0[2]
        W.window = 10.0
        detector = 0
        if failure and failure.get("t_fail") is None:
            W.fail_rotor, W.report = 0, 0            # a healthy flight (false alarms)
            detector = self.onboard.detector.enable
        elif failure:
            t_fail = _finite("failure time", failure["t_fail"], 0.0)
            delay = failure.get("detect_delay")
            W.t_fail = t_fail
            if delay is None:
                W.report = 0                       # the onboard detector must find out
                detector = self.onboard.detector.enable
            else:
                W.t_report = t_fail + _finite("detection delay", delay, 0.0)
            if failure.get("fail_fraction") is not None:
                W.fail_fraction = _finite("fail_fraction", failure["fail_fraction"], 0.0, 1.0)
        else:
            W.t_fail, W.t_report = 0.0, 0.0       # failed from the start
        if outer:
            W.has_target = 1
            W.target[:] = list(_vector("target", outer["target"], 3))
            steps = outer.get("waypoints") or ()
            cap = self._flight.structs["#defines"]["RL_WORLD_MAX_WAYPOINTS"]
            if len(steps) > cap:
                raise ConfigError(f"at most {cap} waypoints, got {len(steps)}")
            W.n_waypoints = len(steps)
            for i, (t_wp, pos) in enumerate(steps):
                W.waypoint_t[i] = _finite("waypoint time", t_wp, 0.0)
                W.waypoint[3 * i:3 * i + 3] = list(_vector("waypoint", pos, 3))
            if outer.get("ramp") is not None:
                # a commanded climb or cruise: the set point moves from `start`
                # (m) at `rate` (m/s) until `until` (s), then becomes the target
                start, rate, until = outer["ramp"]
                W.ramp_from[:] = list(_vector("ramp start", start, 3))
                W.ramp_rate[:] = list(_vector("ramp rate", rate, 3))
                W.ramp_until = _finite("ramp end", until, 0.0)
            if outer.get("manoeuvre") is not None:
                if len(outer["manoeuvre"]) != 2:
                    raise ConfigError("manoeuvre must be (acceleration, start time)")
                accel, t_from = outer["manoeuvre"]
                W.accel[:] = list(_vector("manoeuvre acceleration", accel, 3))
                W.accel_at = _finite("manoeuvre start", t_from, 0.0)
            else:
                W.accel_at = -1.0
        else:
            r_d = case.r_bar if refs[2] is None else refs[2]
            W.attitude_only = 1
            W.att_ref[:] = list(_vector("inner references", (refs[0], refs[1], r_d), 3))
        wd = self.world
        W.tau_motor = wd.get("tau_motor", 0.0)
        W.staircase_motors = int(self.motors == "staircase")
        W.noise_attitude = wd.get("noise_attitude", 0.0)
        W.noise_rate = wd.get("noise_rate", 0.0)
        W.noise_position = wd.get("noise_position", 0.0)
        W.noise_velocity = wd.get("noise_velocity", 0.0)
        W.latency_samples = wd.get("latency_samples", 0)
        W.seed = wd.get("seed", 0)
        gb = wd.get("gyro_bias", 0.0)
        W.gyro_bias[:] = list(gyro_bias_axes(gb, W.seed) if np.isscalar(gb) else gb)
        # The motors start at the true vehicle's hover (failure and healthy
        # flights) or at the design's equilibrium allocation (outer and inner
        # flights, fault tolerant from the start).  The controller's thrust
        # model is seeded only with the second, a value of its own design;
        # otherwise it starts at its design's hover (rl_init_design), never
        # at the true vehicle's, and never at thrusts a caller gives the motors.
        seed = None if f0 is not None or failure else np.asarray(case.allocation(case.u_eq), dtype=float)
        if f0 is None:
            f0 = np.full(4, tv.m * tv.g / 4) if failure else seed
        f0 = np.clip(_vector("initial thrusts", f0, 4), tv.f_min, tv.f_max)   # (the motors' own range)
        if seed is not None:   # (the design's values as they are: the controller clamps to its own limits)
            W.seed_thrusts, W.f_seed[:] = 2, list(seed)
        else:
            W.seed_thrusts = 0
        log_arr = np.empty((n_samples + 1, ncol)) if log else None
        meas = np.empty((n_samples + 1, 12)) if measurements else None
        summ = self._flight.structs["rl_world_summary"]()
        self.onboard.struct.det_enable = int(detector)   # the detector flies unless an oracle reports
        settings = {"duration": duration, "dt": self.dt, "rate_hz": self.rate_hz,
                    "inner_loop": INNER_LOOP_NAMES[self.inner], "crossover": self.onboard.crossover,
                    "outer": bool(outer), "precision": self.precision,
                    "design_vehicle": self.vehicle.name, "true_vehicle": tv.name,
                    "world": dict(self.world),
                    "failure": dict(failure) if failure else None}

        def finish(rows):
            if summ.status == 3:
                raise ConfigError("the world rejected the configuration")
            if summ.status == 4:
                raise KeyboardInterrupt
            from .cstruct import to_dict
            empty = np.empty((0, ncol))
            return SimulationResult(
                log=log_arr[:rows].copy() if log else empty, status=STATUS[summ.status],
                rotor=case.rotor, r_bar=case.r_bar, vehicle=tv, design_vehicle=self.vehicle,
                summary=to_dict(summ), measurements=None if meas is None else meas[:rows].copy(),
                settings=settings)

        if defer:
            # the design as this run set it (det_enable): a later run of this
            # simulator sets its own on the simulator's struct, not on this copy
            design = type(self.onboard.struct).from_buffer_copy(self.onboard.struct)
            return PendingFlight(self, W, design, np.ascontiguousarray(x0, dtype=float),
                                 np.ascontiguousarray(f0, dtype=float), summ, finish)
        return finish(self._call(W, x0, f0, log_arr, meas, summ))

    def _discretized(self):
        if self._inner_loop is None:
            from .design import discretized_inner_loop
            self._inner_loop = discretized_inner_loop(*self._inner_args)
        return self._inner_loop

    @property
    def design(self):
        """The inner-loop design on the design vehicle (inner_design.py)."""
        return self._discretized()[1]

    @property
    def controller(self):
        """Its discretization (DiscreteInnerController)."""
        return self._discretized()[2]

    def _call(self, W, x0, f0, log_arr, meas, summ):
        """rl_world_run, stoppable (_stoppable)."""
        x0 = np.ascontiguousarray(x0, dtype=float)
        f0 = np.ascontiguousarray(f0, dtype=float)
        return _stoppable(lambda stop: self._flight.lib.rl_world_run(
            ctypes.addressof(W), ctypes.addressof(self.onboard.struct), x0.ctypes.data,
            f0.ctypes.data, None if log_arr is None else log_arr.ctypes.data,
            None if meas is None else meas.ctypes.data, stop, ctypes.addressof(summ)))


def _stoppable(call):
    """``call(stop)`` (stop: the address of a C int the world polls every
    sample) in a worker thread, so that Ctrl-C (and SIGTERM turned into an
    exception) stops the C loop within a sample; its return value."""
    stop = ctypes.c_int(0)
    out = {}

    def target():
        out["value"] = call(ctypes.addressof(stop))

    th = threading.Thread(target=target, daemon=True)
    th.start()
    try:
        while th.is_alive():
            th.join(0.05)
    except BaseException:
        stop.value = 1
        th.join()
        raise
    return out["value"]


class PendingFlight:
    """A metrics-only flight set up and not yet flown (``Simulator.run(...,
    defer=True)``): its world configuration, its own copy of the design as
    the run set it, its start and its summary."""

    def __init__(self, sim, W, design, x0, f0, summ, finish):
        self.sim, self.W, self.design, self.x0, self.f0, self.summ = sim, W, design, x0, f0, summ
        self.flown = False
        self._finish = finish

    def finish(self):
        """The flown flight's SimulationResult (after :func:`fly_lanes`; it
        raises as ``Simulator.run`` would for a refused or interrupted flight,
        and ConfigError for a flight not flown)."""
        if not self.flown:
            raise ConfigError("this deferred flight has not been flown (simulator.fly_lanes)")
        return self._finish(int(self.summ.rows))


def fly_lanes(pending):
    """Fly PendingFlights side by side, ``RL_LANES`` at a time
    (``rl_world_run_lanes``: each flight's summary is the one its own
    ``Simulator.run`` would give, bit for bit); then each one's
    ``finish()`` gives its SimulationResult.  Flights of different flight
    libraries (precisions) fly in separate groups."""
    pending = list(pending)
    groups = {}
    for p in pending:
        groups.setdefault(id(p.sim._flight), []).append(p)
    for group in groups.values():
        flight = group[0].sim._flight
        for start in range(0, len(group), flight.lanes):
            lane = group[start:start + flight.lanes]
            ptrs = lambda values: (ctypes.c_void_p * len(lane))(*values)
            W = ptrs(ctypes.addressof(p.W) for p in lane)
            D = ptrs(ctypes.addressof(p.design) for p in lane)
            X = ptrs(p.x0.ctypes.data for p in lane)
            F = ptrs(p.f0.ctypes.data for p in lane)
            S = ptrs(ctypes.addressof(p.summ) for p in lane)
            if _stoppable(lambda stop: flight.lib.rl_world_run_lanes(len(lane), W, D, X, F, stop, S)):
                raise ConfigError("the world refused the flights' lanes")
            for p in lane:
                p.flown = True
