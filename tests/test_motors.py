"""The world's motors, exact in time (csrc/world.c).

With the command held over a step, each rotor's thrust follows
df/dt = clamp((c - f) / tau, -R, R), c the command saturated to [f_min, f_max]
(tau = 0: at the rate limit R until it reaches c).  The world evaluates it in
closed form; here it is checked against

* a numerical integration of that equation (SciPy's DOP853 with the kink
  located), independent of the closed form;
* its own invariants: continuous, monotone towards c, never past it, never
  faster than R;
* the flights: each logged thrust is the model applied to the sample before
  it under that sample's command;
* the motor model it replaced, the thrust moved once per RK4 step and held
  (``motors="staircase"``), which converges to it at first order as the step
  shrinks: the two model one equation.
"""
import ctypes

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rotorloss import scenarios as sc
from rotorloss.failure_case import FailureCase
from rotorloss.native import flight_library
from rotorloss.simulator import ConfigError, Simulator

F_MIN, F_MAX = 0.0, 6.0


def _config(tau, rate_limit, dt=1e-3):
    lib = flight_library("double")
    W = lib.structs["rl_world_config"]()
    W.f_min, W.f_max, W.rate_limit, W.tau_motor, W.dt = F_MIN, F_MAX, rate_limit, tau, dt
    return lib, W


def motor_thrust(W, lib, f0, cmd, t):
    fn = lib.lib.rl_world_motor_thrust
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                   ctypes.POINTER(ctypes.c_double)]
    out = ctypes.c_double(np.nan)
    rc = fn(ctypes.addressof(W), f0, cmd, t, ctypes.byref(out))
    return rc, out.value


def _integrated(f0, cmd, tau, R, t):
    """df/dt = clamp((c - f) / tau, -R, R) by DOP853, the rate limit's release
    found as an event (so that the integrator never steps over the kink)."""
    c = min(max(cmd, F_MIN), F_MAX)

    def rhs(_t, f):
        return [min(max((c - f[0]) / tau, -R), R)]

    def release(_t, f):
        return abs(c - f[0]) - R * tau
    release.terminal = True
    sol = solve_ivp(rhs, (0.0, t), [f0], method="DOP853", rtol=1e-12, atol=1e-14, events=release)
    if sol.status == 1 and sol.t[-1] < t:  # released: the lag from there on
        sol = solve_ivp(rhs, (sol.t[-1], t), sol.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[0, -1]


def test_the_closed_form_is_the_integrated_equation():
    rng = np.random.default_rng(11)
    released = ramped = checked = 0
    for n in range(150):
        tau = rng.uniform(0.002, 0.05)
        R = rng.uniform(5.0, 200.0)
        f0, cmd = rng.uniform(F_MIN, F_MAX), rng.uniform(-1.0, 7.0)   # beyond the limits too
        t = rng.uniform(1e-4, 1e-3)
        if n % 3 == 0:   # the rate limit lets go within the step
            cmd = 3.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.3)
            f0 = cmd - np.sign(cmd - 3.0) * (R * tau + R * t * rng.uniform(0.05, 0.95))
            if not F_MIN < f0 < F_MAX:
                continue
        lib, W = _config(tau, R)
        rc, got = motor_thrust(W, lib, f0, cmd, t)
        assert rc == 0
        assert got == pytest.approx(_integrated(f0, cmd, tau, R, t), abs=1e-10)
        e = abs(min(max(cmd, F_MIN), F_MAX) - f0)
        ramped += e > R * tau
        released += R * tau < e < R * tau + R * t
        checked += 1
    assert checked > 120 and ramped > 20 and released > 5   # ramps and releases within the step seen


def test_instant_motors_move_at_the_rate_limit_until_they_reach_the_command():
    lib, W = _config(0.0, 50.0)
    for f0, cmd, t in ((1.0, 3.0, 1e-3), (1.0, 1.02, 1e-3), (5.0, -2.0, 5e-4), (2.0, 2.0, 1e-3)):
        _rc, got = motor_thrust(W, lib, f0, cmd, t)
        c = min(max(cmd, F_MIN), F_MAX)
        assert got == pytest.approx(f0 + np.sign(c - f0) * min(50.0 * t, abs(c - f0)), abs=1e-15)


@pytest.mark.parametrize("tau, R", [(0.0, 50.0), (0.015, 50.0), (0.03, 10.0), (0.005, 500.0)])
def test_the_thrust_is_continuous_monotone_and_never_faster_than_the_rate_limit(tau, R):
    lib, W = _config(tau, R)
    ts = np.linspace(1e-6, 1e-3, 400)
    for f0, cmd in ((0.5, 5.5), (5.5, 0.2), (2.0, 2.01), (3.0, 9.0)):
        f = np.array([motor_thrust(W, lib, f0, cmd, t)[1] for t in ts])
        c = min(max(cmd, F_MIN), F_MAX)
        d = np.diff(np.concatenate([[f0], f]))
        assert np.all(np.sign(c - f0) * d >= -1e-15)                     # towards c
        assert np.all(np.sign(c - f0) * (c - f) >= -1e-15)               # never past it
        assert np.max(np.abs(d) / np.diff(np.concatenate([[0.0], ts]))) <= R * (1 + 1e-9)


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_a_nan_command_gives_a_nan_thrust(tau):
    """Not a thrust from nowhere: the world's flight then ends as lost control."""
    lib, W = _config(tau, 50.0)
    rc, got = motor_thrust(W, lib, 1.0, float("nan"), 5e-4)
    assert rc == 0 and np.isnan(got)


def test_bad_arguments_are_refused():
    lib, W = _config(0.02, 50.0)
    for t in (0.0, -1e-4, 2e-3, np.nan):
        assert motor_thrust(W, lib, 1.0, 2.0, t)[0] == 1
    lib, W = _config(-0.01, 50.0)
    assert motor_thrust(W, lib, 1.0, 2.0, 5e-4)[0] == 1
    with pytest.raises(ConfigError, match="motors must be one of exact, staircase"):
        Simulator(FailureCase(2), motors="stepped")


@pytest.mark.parametrize("dt, tau, f_max", [(1e-3, 0.02, None), (5e-4, 0.0, None), (1e-3, 0.01, 3.2)])
def test_each_logged_thrust_is_the_model_over_the_sample_before(dt, tau, f_max):
    """A noisy failure flight: rotor j's thrust at sample k+1 is the model
    applied to its thrust at k under the command of k, step by step; the
    failed rotor delivers nothing from t_fail.  With motors weaker than the
    design's (f_max 3.2 N against 5 N), the commands pass the true limit and
    the thrust saturates at it."""
    from rotorloss.vehicle import Vehicle
    case = FailureCase(3)
    true = Vehicle.paper(f_max=f_max, name="weak") if f_max else None
    sim = sc.outer_simulator(case, dt=dt, true_vehicle=true,
                             world={"tau_motor": tau, "noise_rate": 3e-3, "noise_attitude": 2e-3, "seed": 5})
    x0 = sc.failure_initial_state()
    r = sim.run(3.0, x0=x0, outer={"target": tuple(x0[6:9])}, failure={"t_fail": 1.0, "detect_delay": 0.05})
    assert r.status == "ok" or f_max
    lib, W = _config(tau, sim.true_vehicle.rate_limit, dt)
    W.f_min, W.f_max = sim.true_vehicle.f_min, sim.true_vehicle.f_max
    f, cmd, t = r.log[:, 13:17], r.log[:, 20:24], r.log[:, 0]
    steps = round(1e-3 / dt)
    moved = 0
    for k in range(0, len(t) - 1, 7):
        for j in range(4):
            if j == 2 and t[k + 1] >= 1.0 - 1e-12:
                assert f[k + 1, j] == 0.0
                continue
            v = f[k, j]
            for _ in range(steps):
                v = motor_thrust(W, lib, v, cmd[k, j], dt)[1]
            assert f[k + 1, j] == v, (k, j)
            moved += f[k + 1, j] != f[k, j]
    assert moved > 100
    if f_max:
        assert np.max(cmd) > f_max + 0.5 and f_max - 1e-3 < np.max(f) <= f_max


def _flight(motors, dt, tau):
    case = FailureCase(2)
    sim = sc.outer_simulator(case, dt=dt, motors=motors, world={"tau_motor": tau})
    x0 = sc.failure_initial_state()
    r = sim.run(4.0, x0=x0, outer={"target": tuple(x0[6:9])}, failure={"t_fail": 1.0, "detect_delay": 0.05})
    assert r.status == "ok"
    return r.log[:, 1:13]


@pytest.mark.parametrize("tau", [0.0, 0.015])
def test_the_staircase_converges_to_the_exact_motors_at_first_order(tau):
    """The failure's first 3 s: the staircase's distance from the exact motors
    (at a fine step) halves with each halving of its step, and the exact
    motors at the default 1 ms step are far closer to that reference than the
    staircase at the 0.5 ms step it used to fly."""
    ref = _flight("exact", 1e-3 / 16, tau)
    errs = [np.max(np.abs(_flight("staircase", dt, tau) - ref)[:, :3]) for dt in (5e-4, 2.5e-4, 1.25e-4)]
    for e1, e2 in zip(errs, errs[1:]):
        assert 1.7 < e1 / e2 < 2.3, errs
    exact = np.max(np.abs(_flight("exact", 1e-3, tau) - ref)[:, :3])
    assert exact < errs[0] / 30, (exact, errs)
