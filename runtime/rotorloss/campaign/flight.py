"""One campaign flight: ``fly(spec) -> dict`` (metrics and outcome), ``simulate(spec)`` (full log).

``spec`` is the JSON-ready mapping of :meth:`Plan.spec`: design vehicle (the
controller's), true vehicle and world (the plant's), scenario values.  The
controller is designed on the design vehicle only; designs are cached per
process, so a worker designs each failed rotor once.

Success criteria (Sec. IV of the paper and the project's flight tests):

* ``outer``: no loss of control, within 0.05 m of the target over the last 10 s;
* ``failure``: no loss of control, within 0.1 m of the target at the end;
* ``inner``: no loss of control, |phi|, |theta| < 1e-3 rad and
  |r - r_bar| < 1e-2 rad/s over the last 5 s.

``fly`` is the one place that decides how a flight is flown; ``fly_batch``
flies several the same way, their plants side by side (the world's lanes,
docs/world.md), each flight's numbers its own bit for bit.  Failure and
outer flights take the metrics-only path when the simulator has one
(``Simulator.run(log=False)``: the world computes its summary on the fly and
no per-sample log reaches Python); their metrics are then the world's
summary, with or without a log, so a replay with the full log reproduces the
campaign row.  Inner flights (and a simulator without that path) are reduced
from the full log by ``scenarios.summarize``/``summarize_flight``.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import time

import numpy as np

from . import dispersions as dsp

SUCCESS_CRITERIA = {
    "outer": "status ok and max position error over the last 10 s < 0.05 m",
    "failure": "status ok and final position error < 0.1 m",
    "inner": "status ok and, over the last 5 s, |phi|, |theta| < 1e-3 rad and |r - r_bar| < 1e-2 rad/s",
    "healthy": "status ok and no rotor declared failed (no false alarm) over a flight with position steps",
}
# summary entries that are settings or inputs, not outcomes
_NOT_METRICS = {"status", "failed_rotor", "r_bar", "settings", "target", "saturation_s", "fail_at_s",
                "detect_delay_s", "declared_rotor", "detection_time_s"}
REPORTED = ("declared_rotor", "detection_time_s")   # columns when the flight reports them

_CACHE = {}


class FlightError(RuntimeError):
    """A flight that cannot be flown as specified."""


def _has(f, *names):
    return set(names) <= set(inspect.signature(f).parameters)


@functools.lru_cache(maxsize=None)   # a signature per flight cost ~0.1 ms
def world_support():
    """Whether the simulator takes a true vehicle and a world (``true_vehicle=``, ``world=``)."""
    from ..simulator import Simulator
    return _has(Simulator.__init__, "true_vehicle", "world")


@functools.lru_cache(maxsize=None)
def metrics_only_support():
    """Whether ``Simulator.run`` can skip the per-sample log (``log=False``)."""
    from ..simulator import Simulator
    return _has(Simulator.run, "log")


@functools.lru_cache(maxsize=None)
def lanes_support():
    """Whether the simulator flies several metrics-only flights side by side
    (``Simulator.run(defer=True)`` and ``simulator.fly_lanes``)."""
    from .. import simulator
    return _has(simulator.Simulator.run, "defer") and hasattr(simulator, "fly_lanes")


def is_ideal(spec):
    """True vehicle = design vehicle and an ideal world (no lag, noise, bias, latency)."""
    ideal_world = all(spec["world"][k] == d[0] for k, d in dsp.WORLD_KEYS.items())
    return ideal_world and spec["true_vehicle"] == spec["design_vehicle"]


def _vehicle(mapping):
    from ..vehicle import Vehicle
    return Vehicle(**mapping)


@dataclasses.dataclass(frozen=True)
class _CoastingNominal:
    """The healthy law with the horizontal position loop open: the vehicle
    coasts level at its velocity until the failure (altitude and attitude held).
    A value (frozen, compared by its base), so that a worker builds the
    coasting design once (design.build_design's cache)."""

    base: object = None

    def __post_init__(self):
        if self.base is None:
            from ..outer_design import NominalDesign
            object.__setattr__(self, "base", NominalDesign())

    def gains(self):
        return {**self.base.gains(), "kp_pos": 0.0, "kd_pos": 0.0, "ki_pos": 0.0, "pv_pos": 0.0}


def _case_and_sim(spec):
    """The failure case (design vehicle, cached per process) and this flight's simulator."""
    from .. import scenarios as sc
    from ..defaults import DEFAULT_CROSSOVER
    from ..failure_case import FailureCase
    from ..simulator import Simulator
    scenario, rotor = spec["scenario"], spec["rotor"]
    key = (rotor, tuple(sorted(spec["design_vehicle"].items())))
    if key not in _CACHE:
        _CACHE[key] = FailureCase(rotor, _vehicle(spec["design_vehicle"]))
    case = _CACHE[key]
    coast = bool(spec["scenario_values"].get("coast"))
    kw = {}
    if world_support():
        from ..outer_design import controller_designs
        name = spec.get("controller", "robust")
        kw = {"true_vehicle": _vehicle(spec["true_vehicle"]), "world": dict(spec["world"])}
        outer, nominal = controller_designs(name)
        if name != "robust":
            kw["outer_design"], kw["nominal_design"] = outer, nominal
        if coast:
            kw["nominal_design"] = _CoastingNominal(nominal)
    elif not is_ideal(spec):
        raise FlightError("this simulator has no true_vehicle=/world= yet: only [scenario] "
                          "dispersions can be flown")
    if scenario == "inner":
        kw.pop("outer_design", None)
        kw.pop("nominal_design", None)
        sim = Simulator(case, crossover=DEFAULT_CROSSOVER, **kw)
    else:
        sim = sc.outer_simulator(case, **kw)
    return case, sim


def initial_state(spec, case):
    """x0 of the flight: the scenario's default state plus the drawn offsets; for a
    coasting failure flight, the start that reaches the failure point (the default
    start plus dx, dy) at t_fail with the drawn horizontal velocity, after the
    banked manoeuvre of the last ``manoeuvre`` seconds when a ``tilt`` is drawn;
    with a drawn climb, the start below (or above) it by climb * t_fail, climbing
    at it."""
    from .. import scenarios as sc
    scen = spec["scenario_values"]
    if spec["scenario"] in ("failure", "healthy"):
        x0 = sc.failure_initial_state()
    else:
        x0 = sc.inner_initial_state(case)
    for k, i in dsp.STATE_OFFSET_INDEX.items():
        x0[i] += scen.get(k, 0.0)
    if spec["scenario"] == "failure" and scen.get("coast"):
        # level coast: x'' = -(k_t/m) x' (Eq. 5 drag, true vehicle), so v(t) = v0 e^{-c t}
        tv = spec["true_vehicle"]
        c, T = tv["kt"] / tv["m"], scen["t_fail"]
        v_fail = scen.get("speed", 0.0) * _unit(scen["heading"])
        travel = np.zeros(2)
        if scen.get("tilt"):
            v_fail, travel, T_m = _manoeuvre_start(spec, v_fail, c)
            T -= T_m
        v0 = v_fail * math.exp(c * T)
        travel = travel + v0 * _way(c, T)
        x0[6:8] -= travel
        x0[9:11] = v0
    if spec["scenario"] == "failure" and scen.get("climb"):
        # a commanded climb (or descent) that passes the failure point at t_fail
        x0[8] -= scen["climb"] * scen["t_fail"]
        x0[11] = scen["climb"]
    return x0


def _unit(psi):
    """The horizontal unit vector of heading psi (rad)."""
    return np.array([math.cos(psi), math.sin(psi)])


def _way(c, T):
    """int_0^T e^{-c t} dt: the way a unit speed decaying with drag c covers in T."""
    return -math.expm1(-c * T) / c if c > 0 else T


def _manoeuvre_start(spec, v_fail, c):
    """Velocity at the manoeuvre's start, the way flown during it and its
    duration T_m, for a vehicle that reaches ``v_fail`` at the failure.

    During the manoeuvre the bank follows the healthy attitude loop's step
    response, critically damped at w = w_att (PD on the linearized double
    integrator): s(t) = 1 - (1 + w t) e^{-w t}; the vehicle accelerates at
    a s(t) with a = g tan(tilt) toward tilt_heading, against the drag c:
    v' = a s(t) - c v, so v(t) = e^{-c t} v_m + a J(t) with
    J(t) = int_0^t e^{-c (t - u)} s(u) du (trapezoidal, 1 ms steps)."""
    from ..outer_design import controller_designs
    scen, tv = spec["scenario_values"], spec["true_vehicle"]
    T_m = min(scen["manoeuvre"], scen["t_fail"])
    w = controller_designs(spec.get("controller", "robust"))[1].w_att
    a = tv["g"] * math.tan(scen["tilt"]) * _unit(scen["tilt_heading"])
    t = np.linspace(0.0, T_m, max(2, int(round(T_m / 1e-3)) + 1))
    integrand = np.exp(c * t) * (1.0 - (1.0 + w * t) * np.exp(-w * t))
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(t))))
    J = np.exp(-c * t) * cum
    v_m = (v_fail - a * J[-1]) * math.exp(c * T_m)
    way_of_a = float(np.sum(0.5 * (J[1:] + J[:-1]) * np.diff(t)))
    return v_m, v_m * _way(c, T_m) + a * way_of_a, T_m


def simulate(spec, log=True, defer=False):
    """Fly ``spec`` -> SimulationResult (``log=False``: the world's summary only,
    when the simulator offers it and the scenario's metrics need no log;
    ``defer``: its PendingFlight, for ``simulator.fly_lanes``)."""
    from .. import scenarios as sc
    case, sim = _case_and_sim(spec)
    x0 = initial_state(spec, case)
    scen, duration = spec["scenario_values"], spec["duration"]
    run_kw = {} if log or not metrics_only_support() else {"log": False}
    if defer:
        run_kw["defer"] = True
    if spec["scenario"] == "failure" and not world_support() and scen.get("coast"):
        run_kw["nominal_design"] = _CoastingNominal()
    delay = None if scen.get("detector") else scen.get("detect_delay")
    if spec["scenario"] == "failure" and scen.get("climb"):
        # the set point moves with the vehicle from its start at the climb rate,
        # which the guidance feeds forward as a velocity (rl_set_feedforward)
        run_kw["ramp"] = (tuple(np.array(x0[6:9], float)), (0.0, 0.0, scen["climb"]), scen["t_fail"])
    if spec["scenario"] == "failure" and scen.get("tilt"):
        # the guidance feeds the acceleration of the bank forward, from the
        # manoeuvre's start on; the hand-over clears it (rl_report_failure).
        # g tilt: the healthy law's set points are small-angle, a / g
        accel = (*(spec["design_vehicle"]["g"] * scen["tilt"] * _unit(scen["tilt_heading"])), 0.0)
        run_kw["manoeuvre"] = (accel, max(0.0, scen["t_fail"] - scen["manoeuvre"]))
    return sc.run_scenario(spec["scenario"], case, sim, duration=duration, x0=x0,
                           fail_at=scen.get("t_fail"), detect_delay=delay, **run_kw)


def _world_metrics(spec, s):
    """Metrics of the world's on-the-fly summary (the same with or without a log)."""
    none_if = lambda v, bad: None if v == bad or not math.isfinite(v) else float(v)
    m = {"duration_flown_s": float(s["t_end"]), "final_position_error_m": float(s["final_error"]),
         "max_position_error_last_10s_m": float(s["max_error_last"]),
         "max_speed_last_10s_mps": float(s["max_speed_last"]),
         "largest_distance_from_target_m": float(s["max_error"]),
         "max_tilt": float(s["max_tilt"]), "min_altitude_m": float(s["min_z"]),
         "controller_errors": float(s["ctl_errors"])}
    if "sched_end" in s:  # the scheduled inner-loop design at the end (index) and its moves
        m["scheduled_design_at_end"] = float(s["sched_end"])
        m["schedule_switches"] = float(s["sched_switches"])
    reported = {}
    if spec["scenario"] == "healthy":
        reported["declared_rotor"] = int(s["declared_rotor"]) or None
        reported["detection_time_s"] = None if s["declared_at"] < 0 else float(s["declared_at"])
    if spec["scenario"] == "failure":
        t_fail = spec["scenario_values"]["t_fail"]
        # the world fails the rotor at the first sample t with t + FAIL_TOLERANCE >= t_fail:
        # a flight that ended before it (lost or crashed) has no failure, and nothing after one
        from ..scenarios import FAIL_TOLERANCE
        happened = float(s["t_end"]) + FAIL_TOLERANCE >= t_fail
        m["max_tilt_after_failure_rad"] = float(s["max_tilt_after_fail"]) if happened else None
        m["drop_below_failure_altitude_m"] = (max(0.0, float(s["z_at_fail"]) - float(s["min_z"]))
                                              if happened else None)
        m["vertical_speed_at_failure_mps"] = float(s["vz_at_fail"]) if happened else None
        m["tilt_at_failure_rad"] = float(s["tilt_at_fail"]) if happened else None
        reported["declared_rotor"] = int(s["declared_rotor"]) or None
        reported["detection_time_s"] = (None if s["declared_at"] < 0
                                        else float(s["declared_at"]) - t_fail)
    return m, reported


def outcome(spec, result):
    """The campaign row of a flown flight: status, success, metrics, reported values."""
    from .. import scenarios as sc
    world = getattr(result, "summary", None)
    if world and spec["scenario"] != "inner":
        metrics, reported = _world_metrics(spec, world)
    else:
        summary = sc.summarize_scenario(spec["scenario"], result)
        metrics = flatten_metrics(summary)
        reported = {k: summary[k] for k in REPORTED if k in summary}
    # a non-finite outcome (a vehicle far beyond any range) is no number: stored as null
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    status = result.status
    if spec["scenario"] == "healthy":
        metrics["false_alarm"] = float(bool(reported.get("declared_rotor")))
    return {"status": status, "success": bool(success(spec["scenario"], status, metrics)),
            "metrics": metrics, **reported}


def fly(spec):
    """Fly one campaign flight -> {status, success, metrics, elapsed_s[, declared_rotor, ...]}."""
    t0 = time.perf_counter()
    row = outcome(spec, simulate(spec, log=False))
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def lanes_flown(spec):
    """Whether :func:`fly_batch` flies ``spec`` in the lanes (metrics-only
    flights of a simulator that has them; an inner flight needs its log)."""
    return spec["scenario"] != "inner" and metrics_only_support() and lanes_support()


def fly_batch(specs):
    """Fly several campaign flights -> one ``(flight, "ok", row)`` or
    ``(flight, "error", exception)`` per spec, in order (``flight`` the spec's
    number, so that the caller can tell each result's flight).  Each row is
    ``fly(spec)``'s (the plants of up to RL_LANES flights integrated side by
    side, each flight's numbers its own bit for bit); ``elapsed_s`` is the
    flight's own set-up and outcome plus its share of the lanes' time.  One
    flight's error leaves the others flying; should the lanes themselves
    fail, their flights are flown one by one."""
    from ..simulator import fly_lanes
    out, pending = [None] * len(specs), []
    for i, spec in enumerate(specs):
        t0 = time.perf_counter()
        if not lanes_flown(spec):
            out[i] = _fly_alone(spec)
            continue
        try:
            pending.append((i, simulate(spec, log=False, defer=True), time.perf_counter() - t0))
        except Exception as e:
            out[i] = ("error", e)
    t0 = time.perf_counter()
    try:
        fly_lanes([p for _, p, _ in pending])
    except Exception:   # (not expected: each flight's own error comes from finish)
        for i, _, _ in pending:
            out[i] = _fly_alone(specs[i])
        pending = []
    share = (time.perf_counter() - t0) / max(1, len(pending))
    for i, p, setup in pending:
        t1 = time.perf_counter()
        try:
            row = outcome(specs[i], p.finish())
            row["elapsed_s"] = setup + share + time.perf_counter() - t1
            out[i] = ("ok", row)
        except Exception as e:
            out[i] = ("error", e)
    return [(spec["flight"], kind, payload) for spec, (kind, payload) in zip(specs, out)]


def _fly_alone(spec):
    try:
        return "ok", fly(spec)
    except Exception as e:
        return "error", e


def flatten_metrics(summary):
    """Numeric outcomes of a summary as {name: float or None} (nested names joined by '.')."""
    out = {}

    def walk(prefix, d):
        for k, v in d.items():
            name = f"{prefix}{k}"
            if not prefix and k in _NOT_METRICS:
                continue
            if isinstance(v, dict):
                walk(name + ".", v)
            elif v is None:
                out[name] = None
            elif isinstance(v, (bool, np.bool_)):
                out[name] = float(v)
            elif isinstance(v, (int, float, np.number)):
                out[name] = float(v) if math.isfinite(v) else None
    walk("", summary)
    return out


def success(scenario, status, m):
    """The scenario's success criterion (module docstring) on the flight's metrics."""
    if status != "ok":
        return False
    if scenario == "outer":
        return m["max_position_error_last_10s_m"] < 0.05
    if scenario == "failure":
        return m["final_position_error_m"] < 0.1
    if scenario == "healthy":
        return m.get("false_alarm", 0.0) == 0.0
    return (m["max_abs_last_5s.phi"] < 1e-3 and m["max_abs_last_5s.theta"] < 1e-3
            and m["max_abs_last_5s.r_minus_r_bar"] < 1e-2)
