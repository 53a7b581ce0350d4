"""bench/coupling_identification.py's estimator recovers the blades' coefficient.

Synthetic data written here from the pitch equation (forward Euler at the
controller's period, so the block increments are exact sums): the least
squares must return the kappa the data were made with, and must not when
the body's term it assumes is wrong.
"""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location(
    "coupling_identification", Path(__file__).resolve().parents[1] / "bench" / "coupling_identification.py")
ci = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(ci)


def _excitation(n, dt, phase=0.0):
    """Prescribed roll rate, spin and thrusts of a rotor-1 failure (rotor 1 at 0 N,
    the partner near 0 N, the working pair near m g / 2)."""
    t = np.arange(n) * dt
    p = 0.3 * np.sin(7.0 * t) + 0.1 * np.sin(23.0 * t + 1.0)
    r = -2.0 + 0.4 * np.cos(3.0 * t)
    f = np.column_stack([np.zeros(n), 2.4 + 0.3 * np.sin(5.0 * t), 0.2 + 0.2 * np.sin(11.0 * t) ** 2,
                         2.5 + 0.3 * np.cos(4.0 * t + phase)])
    return p, r, f


def _pitch_data(kappa, alpha, n=2000, dt=1e-3, seed=3):
    p, r, f = _excitation(n, dt, np.random.default_rng(seed).uniform())
    W = np.sqrt(f[:, 0]) + np.sqrt(f[:, 2]) - np.sqrt(f[:, 1]) - np.sqrt(f[:, 3])
    d, e1, e3, e0 = -0.9, 0.0, -41.0, 0.05
    q = np.empty(n)
    q[0] = 0.02
    for i in range(n - 1):
        qd = alpha * p[i] * r[i] + kappa * p[i] * W[i] + d * q[i] + e1 * f[i, 0] + e3 * f[i, 2] + e0
        q[i + 1] = q[i] + dt * qd
    return q, p, r, f, dt


@pytest.mark.parametrize("kappa", [-0.68, -0.35, -1.1])
def test_the_blades_coefficient_is_recovered_from_exact_data(kappa):
    alpha = 0.966
    q, p, r, f, dt = _pitch_data(kappa, alpha)
    got = ci.fit_kappa(q, p, r, f, dt, alpha, 0, len(q))
    assert got == pytest.approx(kappa, rel=1e-8)


def test_a_wrong_body_term_biases_the_estimate():
    q, p, r, f, dt = _pitch_data(-0.68, 0.966)
    got = ci.fit_kappa(q, p, r, f, dt, 0.966 * 1.5, 0, len(q))
    assert abs(got / -0.68 - 1.0) > 0.05


def test_the_onboard_motor_model_lags_and_limits():
    class V:
        f_min, f_max, rate_limit = 0.0, 6.0, 100.0
    cmd = np.zeros((200, 4))
    cmd[10:, 0] = 3.0        # a step: first order with tau = 15 ms, rate at most 0.1 N per ms
    cmd[10:, 1] = 9.0        # above f_max: clipped to 6 N
    f = ci.onboard_thrusts(cmd, V, tau=0.015, Ts=1e-3)
    assert f[10, 0] == 0.0                      # the estimate lags the command by a sample
    lag = 1.0 - np.exp(-1e-3 / 0.015)
    assert f[11, 0] == pytest.approx(min(lag * 3.0, 0.1))
    assert np.all(np.diff(f[:, 0]) <= 0.1 + 1e-12) and f[-1, 1] <= 6.0
    assert f[-1, 0] == pytest.approx(3.0, abs=3e-3)


def _plant_params(v):
    from rotorloss.vehicle import PARAM_ORDER
    return np.array([v[k] for k in PARAM_ORDER], dtype=float)


def test_the_pitch_equation_and_its_truth_are_the_generated_plants():
    """Noise-free pitch rates from the generated verification plant (Eqs. 3, 5), with p, r
    and the thrusts prescribed: the fit returns kappa_of(true vehicle) to 1e-8, so both the
    regression model and the truth formula are the plant's."""
    from rotorloss.native import default_library
    from rotorloss.vehicle import Vehicle
    plant = default_library().function("plant")
    veh = Vehicle.paper(IR=1.9e-5, b=2.6e-5, Ixx=5.5e-3, Izz=5.5e-3 * 0.0122 / 0.0062)
    v = {k: getattr(veh, k) for k in ("m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b")}
    params = _plant_params(v)
    n, dt = 1500, 1e-3
    p, r, f = _excitation(n, dt)
    q = np.empty(n)
    q[0] = 0.02
    x = np.zeros(12)
    x[0:2] = 0.05, -0.03                         # tilted: the rates are body rates all the same
    for i in range(n - 1):
        x[3], x[4], x[5] = p[i], q[i], r[i]
        q[i + 1] = q[i] + dt * float(np.asarray(plant(x, f[i], params)).ravel()[4])
    alpha = (v["Izz"] - v["Ixx"]) / v["Ixx"]
    got = ci.fit_kappa(q, p, r, f, dt, alpha, 0, n)
    assert got == pytest.approx(ci.kappa_of(v), rel=1e-8)


def test_the_net_coupling_is_the_plants_pitch_coupling_at_the_hover():
    """d q' / d p of the generated plant at rotor 1's spinning hover (the pair at m g / 2,
    r = r_bar of the generated equilibrium) is -c / I_xx, c = net_coupling."""
    from rotorloss.failure_case import FailureCase
    from rotorloss.native import default_library
    from rotorloss.vehicle import Vehicle
    plant = default_library().function("plant")
    for over in ({}, {"IR": 2.6e-5}, {"b": 2.0e-5, "kr": 6.5e-3}):
        veh = Vehicle.paper(**over)
        v = {k: getattr(veh, k) for k in ("m", "g", "Ixx", "Izz", "l", "d", "kr", "kt", "IR", "b")}
        r_bar = FailureCase(1, veh).r_bar
        assert abs(abs(r_bar) - v["m"] * v["g"] * v["d"] / v["kr"]) < 1e-9 * abs(r_bar)
        f = np.array([0.0, v["m"] * v["g"] / 2, 0.0, v["m"] * v["g"] / 2])
        x0, x1 = np.zeros(12), np.zeros(12)
        x0[5] = x1[5] = r_bar
        x1[3] = 1.0
        dq = (float(np.asarray(plant(x1, f, _plant_params(v))).ravel()[4])
              - float(np.asarray(plant(x0, f, _plant_params(v))).ravel()[4]))
        assert dq == pytest.approx(-ci.net_coupling(v) / v["Ixx"], rel=1e-9)


def test_the_onboard_motor_model_holds_a_declared_rotor_at_zero():
    class V:
        f_min, f_max, rate_limit = 0.0, 6.0, 100.0
    cmd = np.full((120, 4), 2.0)
    f = ci.onboard_thrusts(cmd, V, Ts=1e-3, stopped=0, stopped_from=60)
    assert f[59, 0] > 1.0 and np.all(f[60:, 0] == 0.0)   # declared: 0 N at once, as rotorloss.c
    assert np.all(f[60:, 1:] > 1.0)
