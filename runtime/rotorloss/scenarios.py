"""Flight scenarios of Sec. IV and their summaries."""
from __future__ import annotations

import math

import numpy as np

from .failure_case import FailureCase
from .metrics import settled_after
from .simulator import TABLE3, SimulationResult, Simulator

def inner_initial_state(case: FailureCase):
    """Sec. IV.A initial condition: Table 3's attitude and rates (docs/derivation.md).

    Table 3's r = 2.7 rad/s is the paper's rotor-2 case (r_bar > 0).  For
    rotors 1 and 3 the hover spins the other way (r_bar < 0), so the mirrored
    r = -2.7 rad/s keeps the same distance from the hover; pass an explicit
    initial state to start elsewhere (the spin reversal from +2.7 flies too,
    docs/inner_loop.md).
    """
    x0 = TABLE3.copy()
    x0[5] = math.copysign(TABLE3[5], case.r_bar)
    return x0


def run_inner(case: FailureCase, duration=60.0, crossover=None, rate_hz=None, dt=None,
              x0=None, sim=None):
    """Sec. IV.A: inner loop only, phi_d = theta_d = 0, r_d = r_bar.

    Altitude is not controlled in this scenario (as in the paper, which
    reports only the angular states): the ground is not modeled here.
    """
    kw = {k: v for k, v in (("crossover", crossover), ("rate_hz", rate_hz)) if v is not None}
    sim = sim or Simulator(case, dt=dt, **kw)
    x0 = inner_initial_state(case) if x0 is None else x0
    return sim.run(duration, x0=x0, refs=(0.0, 0.0, None), check_ground=False), sim


def summarize(result: SimulationResult, window=5.0):
    """The numbers a user checks first (JSON-ready)."""
    t = result.t
    last = t >= t[-1] - window
    dr = result["r"] - result.r_bar
    sat = result.saturation_times()
    fail = result.settings.get("failure") or {}
    healthy = "t_fail" in fail and fail["t_fail"] is None
    if not healthy:
        sat[f"f{result.rotor}"]["failed_rotor"] = True
    tilt = np.maximum(np.abs(result["phi"]), np.abs(result["theta"]))

    def fl(v):
        return None if not np.isfinite(v) else float(v)

    return {
        "status": result.status,
        "failed_rotor": None if healthy else result.rotor,
        "r_bar": result.r_bar,
        "duration_flown_s": float(t[-1]),
        "settings": result.settings,
        "settling_time_s": {
            "phi_1e-3": fl(result.settling_time("phi", 1e-3)),
            "theta_1e-3": fl(result.settling_time("theta", 1e-3)),
            "r_1e-2": fl(result.settling_time("r", 1e-2, ref=result.r_bar)),
        },
        "final_error": {"phi": float(result["phi"][-1]), "theta": float(result["theta"][-1]),
                        "r_minus_r_bar": float(dr[-1])},
        f"max_abs_last_{window:g}s": {"phi": float(np.max(np.abs(result["phi"][last]))),
                                     "theta": float(np.max(np.abs(result["theta"][last]))),
                                     "r_minus_r_bar": float(np.max(np.abs(dr[last])))},
        "max_abs_phi": float(np.max(np.abs(result["phi"]))),
        "max_abs_theta": float(np.max(np.abs(result["theta"]))),
        "max_tilt": float(np.max(tilt)),
        "altitude_change_m": float(result["z"][-1] - result["z"][0]),
        "saturation_s": sat,
    }


# -- Sec. IV.B, the mid-flight failure and the healthy flight ---------------------------

OUTER_TARGET = (0.0, 0.0, 1.0)
FAILURE_START = (0.0, 0.0, 2.0)
FAILURE_TARGET = (0.0, 0.0, 2.0)


def outer_simulator(case: FailureCase, rate_hz=None, dt=None, **kw):
    """A simulator of the outer and failure scenarios (parked-rotor inner
    loop, docs/outer_loop.md); ``kw``: Simulator's true_vehicle, precision,
    world, outer_design, nominal_design."""
    from .defaults import DEFAULT_RATE
    return Simulator(case, rate_hz=rate_hz or DEFAULT_RATE, dt=dt, inner="parked", **kw)


def run_outer(case: FailureCase, duration=60.0, target=OUTER_TARGET, x0=None, sim=None,
              outer_design=None, **run_kw):
    """Sec. IV.B: both loops, from Table 3 to a hover at ``target``."""
    sim = sim or outer_simulator(case, outer_design=outer_design)
    x0 = inner_initial_state(case) if x0 is None else x0
    return sim.run(duration, x0=x0, outer={"target": tuple(target)}, **run_kw), sim


def failure_initial_state(start=FAILURE_START):
    x0 = np.zeros(12)
    x0[6:9] = start
    return x0


def run_failure(case: FailureCase, duration=60.0, fail_at=2.0, detect_delay=None,
                target=FAILURE_TARGET, x0=None, sim=None, outer_design=None, nominal_design=None,
                fail_fraction=None, ramp=None, manoeuvre=None, **run_kw):
    """Healthy hover under the nominal law, rotor J fails at ``fail_at``, the
    world reports it ``detect_delay`` later (None: the controller must detect
    it) and the fault-tolerant loops fly to ``target``.  ``ramp`` (start, rate,
    until): a commanded climb or cruise before the failure; ``manoeuvre``
    (accel, from): an acceleration fed forward from ``from`` on (Simulator.run)."""
    sim = sim or outer_simulator(case, outer_design=outer_design, nominal_design=nominal_design)
    x0 = failure_initial_state() if x0 is None else x0
    failure = {"t_fail": fail_at, "detect_delay": detect_delay, "fail_fraction": fail_fraction}
    outer = {"target": tuple(target)}
    if ramp is not None:
        outer["ramp"] = ramp
    if manoeuvre is not None:
        outer["manoeuvre"] = manoeuvre
    return sim.run(duration, x0=x0, outer=outer, failure=failure, **run_kw), sim


# position steps of the healthy flight (false-alarm checks): (time s, target m)
HEALTHY_STEPS = ((10.0, (2.0, 0.0, 2.0)), (20.0, (2.0, 2.0, 3.0)), (30.0, (0.0, 2.0, 2.0)),
                 (40.0, (0.0, 0.0, 1.5)), (50.0, (0.0, 0.0, 2.0)))


def run_healthy(case: FailureCase, duration=60.0, target=FAILURE_TARGET, x0=None, sim=None,
                steps=HEALTHY_STEPS, **run_kw):
    """No failure: the healthy vehicle hovers and flies position steps with
    the onboard detector running (false alarms); ``case`` only names the
    controller build (all four failure cases are in every design)."""
    sim = sim or outer_simulator(case)
    x0 = failure_initial_state() if x0 is None else x0
    outer = {"target": tuple(target), "waypoints": [s for s in steps if s[0] < duration]}
    return sim.run(duration, x0=x0, outer=outer, failure={"t_fail": None}, **run_kw), sim


SCENARIOS = ("inner", "outer", "failure", "healthy")


def run_scenario(scenario, case: FailureCase, sim, duration=60.0, x0=None, target=None, fail_at=2.0,
                 detect_delay=None, **run_kw):
    """Fly one named scenario (``SCENARIOS``) -> SimulationResult: the one
    dispatch the command line, the replay and the campaigns share.  ``target``
    None keeps each scenario's default; ``run_kw`` goes to Simulator.run
    (not for ``inner``, which is always logged)."""
    tgt = {} if target is None else {"target": tuple(target)}
    if scenario == "inner":
        return run_inner(case, duration=duration, x0=x0, sim=sim)[0]
    if scenario == "outer":
        return run_outer(case, duration=duration, x0=x0, sim=sim, **tgt, **run_kw)[0]
    if scenario == "healthy":
        return run_healthy(case, duration=duration, x0=x0, sim=sim, **tgt, **run_kw)[0]
    if scenario == "failure":
        return run_failure(case, duration=duration, fail_at=fail_at, detect_delay=detect_delay,
                           x0=x0, sim=sim, **tgt, **run_kw)[0]
    raise ValueError(f"unknown scenario {scenario!r} (known: {', '.join(SCENARIOS)})")


def summarize_scenario(scenario, result: SimulationResult):
    """The summary a scenario is judged by: attitudes for ``inner``, position otherwise."""
    return summarize(result) if scenario == "inner" else summarize_flight(result)


FAIL_TOLERANCE = 1e-12   # the world's tolerance on the failure's sample time (csrc/world.c)


def summarize_flight(result: SimulationResult, window=10.0, band=0.05):
    """Position-level summary of an outer or failure flight (JSON-ready)."""
    base = summarize(result, window=window)
    t = result.t
    target = np.array([result["x_ref"][-1], result["y_ref"][-1], result["z_ref"][-1]])
    pos = np.c_[result["x"], result["y"], result["z"]]
    err = np.linalg.norm(pos - target, axis=1)
    speed = np.linalg.norm(np.c_[result["vx"], result["vy"], result["vz"]], axis=1)
    last = t >= t[-1] - window
    settle = settled_after(t, err <= band)
    base.update({
        "target": target.tolist(),
        "final_position_error_m": float(err[-1]),
        f"max_position_error_last_{window:g}s_m": float(np.max(err[last])),
        f"max_speed_last_{window:g}s_mps": float(np.max(speed[last])),
        f"settling_time_{band:g}m_s": settle,
        "largest_distance_from_target_m": float(np.max(err)),
        "min_altitude_m": float(np.min(result["z"])),
    })
    world = result.summary or {}
    fail = result.settings.get("failure")
    scheduled = bool(fail) and fail.get("t_fail") is not None
    # the world fails the rotor at the first sample t with t + 1e-12 >= t_fail
    # (csrc/world.c): a flight that ended (crashed, lost control, or was
    # shorter) before that never had the failure, and has no after-failure numbers
    failed = scheduled and bool(len(t)) and t[-1] + FAIL_TOLERANCE >= fail["t_fail"]
    declared = int(world.get("declared_rotor", 0)) or None
    base.update({
        "failure_time_s": (fail["t_fail"] if failed else None) if fail else 0.0,
        "declared_rotor": declared,
        "declared_at_s": float(world["declared_at"]) if declared else None,
        "declared_by": ("detector" if fail and fail.get("detect_delay") is None else "oracle")
        if declared else None,
    })
    if scheduled and not failed:
        base.update({
            "fail_at_s": fail["t_fail"], "detect_delay_s": fail["detect_delay"],
            "time_to_spin_up_s": None, "max_tilt_after_failure_rad": None,
            "altitude_lost_m": None, "time_to_recover_s": None,
        })
    if failed:
        t_fail = fail["t_fail"]
        after = t + FAIL_TOLERANCE >= t_fail
        z_fail = float(np.interp(t_fail, t, result["z"]))
        tilt = np.maximum(np.abs(result["phi"]), np.abs(result["theta"]))
        # recovered: the spinning hover's inner loop has caught the vehicle, i.e. the
        # spin is within 5 % of r_bar and roll and pitch within 0.05 rad of their
        # set points, from then on
        track = np.maximum(np.abs(result["phi"] - result["phi_ref"]),
                           np.abs(result["theta"] - result["theta_ref"]))
        ok = (track < 0.05) & (np.abs(result["r"] - result.r_bar) < 0.05 * abs(result.r_bar))
        def since_failure(inside):
            ts = settled_after(t, ~after | inside)
            return None if ts is None else max(0.0, ts - t_fail)

        recover = since_failure(ok)
        spun = np.abs(result["r"] - result.r_bar) < 0.05 * abs(result.r_bar)
        spin_up = since_failure(spun)
        base.update({
            "fail_at_s": t_fail, "detect_delay_s": fail["detect_delay"],
            "time_to_spin_up_s": spin_up,
            "max_tilt_after_failure_rad": float(np.max(tilt[after])) if after.any() else None,
            "altitude_lost_m": float(max(0.0, z_fail - np.min(result["z"][after]))) if after.any() else None,
            "time_to_recover_s": recover,
        })
    return base
