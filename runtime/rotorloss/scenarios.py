"""Flight scenarios of Sec. IV and their summaries."""
from __future__ import annotations

import math

import numpy as np

from .failure_case import FailureCase
from .simulator import TABLE3, ConfigError, SimulationResult, Simulator

SCENARIOS = ("inner",)


def inner_initial_state(case: FailureCase):
    """Sec. IV.A initial condition: Table 3's attitude and rates (NOTES.md).

    Table 3's r = 2.7 rad/s is the paper's rotor-2 case (r_bar > 0).  For
    rotors 1 and 3 the hover spins the other way (r_bar < 0), so the mirrored
    r = -2.7 rad/s keeps the same distance from the hover; pass an explicit
    initial state to start elsewhere (the spin reversal from +2.7 flies too,
    docs/inner_loop.md).
    """
    x0 = TABLE3.copy()
    x0[5] = math.copysign(TABLE3[5], case.r_bar)
    return x0


def run_inner(case: FailureCase, duration=60.0, crossover=None, rate_hz=None, dt=5e-4,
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
    failed = f"f{result.rotor}"
    sat[failed]["failed_rotor"] = True
    tilt = np.maximum(np.abs(result["phi"]), np.abs(result["theta"]))

    def fl(v):
        return None if not np.isfinite(v) else float(v)

    return {
        "status": result.status,
        "failed_rotor": result.rotor,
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
