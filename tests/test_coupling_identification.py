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


def _pitch_data(kappa, alpha, n=2000, dt=1e-3, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    p = 0.3 * np.sin(7.0 * t) + 0.1 * np.sin(23.0 * t + 1.0)
    r = -2.0 + 0.4 * np.cos(3.0 * t)
    f = np.empty((n, 4))
    f[:, 0] = 0.0                                   # the failed rotor
    f[:, 1] = 2.4 + 0.3 * np.sin(5.0 * t)
    f[:, 2] = 0.2 + 0.2 * np.sin(11.0 * t) ** 2     # the partner, near 0 N
    f[:, 3] = 2.5 + 0.3 * np.cos(4.0 * t + rng.uniform())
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
