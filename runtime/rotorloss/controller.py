"""The onboard controller (csrc/rotorloss.c) driven from Python, one call at a time.

For tests, harnesses and replays: the same compiled controller the world
flies, through its public C API (rl_init_design, rl_set_target,
rl_set_feedforward, rl_report_failure, rl_set_attitude_reference,
rl_set_thrust_estimate, rl_step, rl_references).  Flights are flown by the world in C (rotorloss.simulator), not
through this per-call path.
"""
from __future__ import annotations

import ctypes

import numpy as np

from .design import Design


class ControllerError(RuntimeError):
    """A controller call returned an error code."""


class OnboardController:
    """A caller-owned ``rl_controller`` on ``design`` (its precision's build).

    Parameters
    ----------
    design : Design
    position : 3 floats (m), the healthy hold point
    yaw : float (rad)
    """

    def __init__(self, design: Design, position=(0.0, 0.0, 0.0), yaw=0.0):
        from .native import flight_library
        self.design = design
        self._fl = flight_library(design.precision)
        self._real = self._fl.real
        self.state = self._fl.structs["rl_controller"]()
        lib = self._fl.lib
        for name in ("rl_init_design", "rl_set_target", "rl_set_feedforward", "rl_report_failure",
                     "rl_set_attitude_reference", "rl_set_thrust_estimate", "rl_step", "rl_references"):
            getattr(lib, name).restype = ctypes.c_int
        self._lib = lib
        self._meas = (self._real * 12)()
        self._cmd = (self._real * 4)()
        self._check(lib.rl_init_design(ctypes.byref(self.state), ctypes.byref(design.struct),
                                       self._vec(position, 3), self._real(yaw)), "rl_init_design")

    def _vec(self, values, n):
        a = np.asarray(values, dtype=float).ravel()
        if a.size != n:
            raise ValueError(f"expected {n} numbers, got {a.size}")
        return (self._real * n)(*a.tolist())

    @staticmethod
    def _check(code, name):
        if code < 0:
            raise ControllerError(f"{name} returned {code}")
        return code

    def set_target(self, target):
        return self._check(self._lib.rl_set_target(ctypes.byref(self.state), self._vec(target, 3)),
                           "rl_set_target")

    def set_feedforward(self, vel=(0.0, 0.0, 0.0), accel=(0.0, 0.0, 0.0)):
        """Earth-frame velocity (m/s) and acceleration (m/s^2) feedforward of the
        healthy position loops (healthy mode only)."""
        return self._check(self._lib.rl_set_feedforward(ctypes.byref(self.state), self._vec(vel, 3),
                                                         self._vec(accel, 3)),
                           "rl_set_feedforward")

    def report_failure(self, rotor):
        return self._check(self._lib.rl_report_failure(ctypes.byref(self.state), ctypes.c_int(rotor)),
                           "rl_report_failure")

    def set_attitude_reference(self, ref):
        return self._check(self._lib.rl_set_attitude_reference(ctypes.byref(self.state),
                                                                self._vec(ref, 3)),
                           "rl_set_attitude_reference")

    def set_thrust_estimate(self, f):
        return self._check(self._lib.rl_set_thrust_estimate(ctypes.byref(self.state), self._vec(f, 4)),
                           "rl_set_thrust_estimate")

    def step(self, meas):
        """One controller period: returns (code, thrust commands[4]); code is the
        mode (>= 0) or a negative RL_ERR_* (the command is then the safe one)."""
        m = np.asarray(meas, dtype=float).ravel()
        if m.size != 12:
            raise ValueError(f"meas must be 12 numbers, got {m.size}")
        self._meas[:] = m.tolist()
        code = self._lib.rl_step(ctypes.byref(self.state), self._meas, self._cmd)
        return code, np.array(self._cmd[:], dtype=float)

    @property
    def references(self):
        """(phi_d, theta_d, r_d) in use, in the vehicle's own ZYX angles (the
        reflected frame's references mapped back, see rl_references)."""
        out = (self._real * 3)()
        self._check(self._lib.rl_references(ctypes.byref(self.state), out), "rl_references")
        return np.array(out[:], dtype=float)
