"""Closed-loop simulation on the verification model (Sec. II.B, IV).

The whole loop (RK4 plant with gyroscopic moment, actuator saturation and
rate limits, the sampled controller with the generated linearizing law) runs
in compiled C (csrc/sim.c); Python only prepares the matrices and reads the
log.  60 s of flight at 0.5 ms steps takes a few milliseconds.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from .failure_case import FailureCase
from .inner_design import DEFAULT_CROSSOVER, DEFAULT_RATE, design_inner_loop
from .metrics import settled_after

LOG_COLUMNS = ("t", "phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz",
               "f1", "f2", "f3", "f4", "phi_ref", "theta_ref", "r_ref",
               "f1_cmd", "f2_cmd", "f3_cmd", "f4_cmd", "v1", "v2", "v3", "mode",
               "x_ref", "y_ref", "z_ref")
STATUS = {0: "ok", 1: "lost_control", 2: "crashed"}
STATE_NAMES = LOG_COLUMNS[1:13]

# Table 3 of the paper (NOTES.md: also the inner-loop initial condition).
TABLE3 = np.array([0.075, 0.025, 0.1, 0.03, 0.02, 2.7, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0])


class ConfigError(ValueError):
    """A simulation that cannot be set up (bad input)."""


class _LTI(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("m", ctypes.c_int), ("p", ctypes.c_int),
                ("A", ctypes.c_void_p), ("B", ctypes.c_void_p),
                ("C", ctypes.c_void_p), ("D", ctypes.c_void_p)]


class _Config(ctypes.Structure):
    _fields_ = [("rotor", ctypes.c_int), ("n_samples", ctypes.c_long),
                ("steps_per_sample", ctypes.c_int), ("dt", ctypes.c_double),
                ("params", ctypes.c_double * 10),
                ("f_min", ctypes.c_double), ("f_max", ctypes.c_double),
                ("rate_limit", ctypes.c_double), ("tilt_limit", ctypes.c_double),
                ("check_ground", ctypes.c_int),
                ("W2", _LTI), ("Ks", _LTI), ("W1h", _LTI), ("N", ctypes.c_void_p),
                ("ny", ctypes.c_int), ("nw", ctypes.c_int), ("S", ctypes.c_void_p), ("Spinv", ctypes.c_void_p),
                ("outer", ctypes.c_int), ("target", ctypes.c_double * 3),
                ("kp_xy", ctypes.c_double), ("kd_xy", ctypes.c_double), ("ki_xy", ctypes.c_double),
                ("kp_z", ctypes.c_double), ("kd_z", ctypes.c_double), ("ki_z", ctypes.c_double),
                ("tilt_ref_max", ctypes.c_double), ("outer_period", ctypes.c_double),
                ("spin_band", ctypes.c_double),
                ("ref_const", ctypes.c_double * 3),
                ("failure", ctypes.c_int), ("t_fail", ctypes.c_double), ("detect_delay", ctypes.c_double),
                ("kp_att", ctypes.c_double), ("kd_att", ctypes.c_double),
                ("kp_pos", ctypes.c_double), ("kd_pos", ctypes.c_double),
                ("kp_alt", ctypes.c_double), ("kd_alt", ctypes.c_double),
                ("kp_yaw", ctypes.c_double), ("kd_yaw", ctypes.c_double)]


def _lti(mats, keep):
    A, B, C, D = (np.ascontiguousarray(M, dtype=float) for M in mats)
    keep.extend([A, B, C, D])
    n = A.shape[0] if A.size else 0
    return _LTI(n, D.shape[1], D.shape[0], A.ctypes.data, B.ctypes.data, C.ctypes.data, D.ctypes.data)


@dataclass
class SimulationResult:
    """A flight: the log (one row per controller sample) and its status."""

    log: np.ndarray
    status: str
    rotor: int
    r_bar: float
    vehicle: object
    settings: dict = field(default_factory=dict)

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


class Simulator:
    """Verification-model flight of ``case`` under the inner (and outer) loop.

    Parameters
    ----------
    case : FailureCase
    crossover : float
        Inner-loop crossover (rad/s).
    rate_hz : float
        Controller rate (default 1 kHz); must be >= 10x the crossover.
    dt : float
        RK4 step (s), default 0.5 ms; the controller period must be a whole
        number of steps.
    """

    def __init__(self, case: FailureCase, crossover=DEFAULT_CROSSOVER, rate_hz=DEFAULT_RATE,
                 dt=5e-4, tilt_limit=1.2, design=None):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"integration step must be positive, got {dt!r}")
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"controller rate must be positive, got {rate_hz!r}")
        self.case = case
        self.vehicle = case.vehicle
        Ts = 1.0 / rate_hz
        steps = Ts / dt
        if steps < 1 - 1e-9:
            raise ConfigError(f"integration step {dt:g} s is longer than the controller period {Ts:g} s")
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"controller period {Ts:g} s is not a whole number of {dt:g} s steps")
        self.steps_per_sample = int(round(steps))
        self.dt = Ts / self.steps_per_sample
        try:
            self.design = design or design_inner_loop(case, crossover)
            self.controller = self.design.discretize(rate_hz)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.rate_hz = rate_hz
        self.tilt_limit = tilt_limit
        lib = case.library.lib
        if lib is None:
            raise ConfigError("the simulator needs the compiled C backend (no C compiler found)")
        self._sim = lib.rl_simulate
        self._sim.restype = ctypes.c_long
        self._sim.argtypes = [ctypes.POINTER(_Config)] + [ctypes.c_void_p] * 6 + [ctypes.POINTER(ctypes.c_int)]

    def run(self, duration, x0=None, refs=(0.0, 0.0, None), outer=None, check_ground=True, f0=None,
            failure=None):
        """Fly for ``duration`` seconds from ``x0`` (default Table 3).

        refs : (phi_d, theta_d, r_d); r_d None means r_bar (inner scenario).
        outer : dict with ``target`` and the gains of OuterLoopDesign.gains(), or None.
        failure : dict with t_fail, detect_delay and NominalDesign.gains(): the
            healthy vehicle flies on four rotors until t_fail (needs ``outer``).
        """
        if not (np.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be positive, got {duration!r}")
        case, v, ctl = self.case, self.vehicle, self.controller
        x0 = TABLE3.copy() if x0 is None else np.asarray(x0, dtype=float)
        if x0.shape != (12,) or not np.all(np.isfinite(x0)):
            raise ConfigError("initial state must be 12 finite numbers "
                              "(phi, theta, psi, p, q, r, x, y, z, vx, vy, vz)")
        n_samples = int(round(duration * self.rate_hz))
        keep = []
        cfg = _Config()
        cfg.rotor = case.rotor
        cfg.n_samples = n_samples
        cfg.steps_per_sample = self.steps_per_sample
        cfg.dt = self.dt
        cfg.params[:] = list(v.params)
        cfg.f_min, cfg.f_max, cfg.rate_limit = v.f_min, v.f_max, v.rate_limit
        cfg.tilt_limit = self.tilt_limit
        cfg.check_ground = int(check_ground)
        cfg.W2 = _lti(ctl.W2, keep)
        cfg.Ks = _lti(ctl.Ks, keep)
        cfg.W1h = _lti(ctl.W1h, keep)
        N = np.ascontiguousarray(ctl.N, dtype=float)
        S = np.ascontiguousarray(ctl.S, dtype=float)
        Spinv = np.ascontiguousarray(np.linalg.pinv(S), dtype=float)
        keep.extend([N, S, Spinv])
        cfg.N, cfg.S, cfg.Spinv = N.ctypes.data, S.ctypes.data, Spinv.ctypes.data
        cfg.ny, cfg.nw = N.shape[0], S.shape[1]
        r_d = case.r_bar if refs[2] is None else refs[2]
        cfg.ref_const[:] = [refs[0], refs[1], r_d - case.r_bar]
        if outer:
            cfg.outer = 1
            cfg.target[:] = list(outer["target"])
            for k in ("kp_xy", "kd_xy", "ki_xy", "kp_z", "kd_z", "ki_z", "tilt_ref_max", "outer_period",
                      "spin_band"):
                setattr(cfg, k, float(outer[k]))
        else:
            cfg.target[:] = [np.nan, np.nan, np.nan]
        if failure:
            cfg.failure = 1
            for k in ("t_fail", "detect_delay", "kp_att", "kd_att", "kp_pos", "kd_pos", "kp_alt", "kd_alt",
                      "kp_yaw", "kd_yaw"):
                setattr(cfg, k, float(failure[k]))
        states = [np.zeros(max(M[0].shape[0], 1)) for M in (ctl.W2, ctl.Ks, ctl.W1h)]
        if f0 is None:
            f0 = (np.full(4, v.m * v.g / 4) if failure else case.allocation(case.u_eq))
        f0 = np.clip(np.asarray(f0, dtype=float), v.f_min, v.f_max)
        log = np.empty((n_samples + 1, len(LOG_COLUMNS)))
        status = ctypes.c_int(0)
        rows = self._sim(ctypes.byref(cfg), x0.ctypes.data, f0.ctypes.data,
                         *(s.ctypes.data for s in states), log.ctypes.data, ctypes.byref(status))
        if status.value == 3:
            raise ConfigError("simulator rejected the configuration")
        return SimulationResult(log=log[:rows].copy(), status=STATUS[status.value], rotor=case.rotor,
                                r_bar=case.r_bar, vehicle=v,
                                settings={"duration": duration, "dt": self.dt, "rate_hz": self.rate_hz,
                                          "inner_loop": self.design.name,
                                          "crossover": self.design.crossover, "outer": bool(outer),
                                          "failure": dict(failure) if failure else None})
