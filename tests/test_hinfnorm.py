"""rotorloss.loopshaping's H-infinity norm and static systems against independent values.

* A second-order resonance has the analytic peak 1 / (2 zeta sqrt(1 - zeta^2))
  at w_n sqrt(1 - 2 zeta^2) (any control textbook, e.g. Ogata, Modern Control
  Engineering, Sec. 8-2).  hinfnorm returns the best singular value it has
  evaluated once no frequency has sigma above (1 + 2 rtol) of it, so it is a
  lower bound within 2 rtol (rtol = 1e-9; measured 1.98e-9 below the exact
  peak for zeta = 0.05): checked as [1 - 2.5e-9, 1] of the exact value.
* Random stable MIMO systems: the norm is the largest singular value over
  frequency, so it is at least a dense grid's maximum and, the grid being
  refined around its best point, at most a hair above it.
* A static gain (a matrix, no states) of any shape keeps its shape.
"""
import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from rotorloss.loopshaping import _ss, hinfnorm


@pytest.mark.parametrize("zeta,wn", [(0.05, 3.0), (0.2, 40.0), (0.5, 0.7)])
def test_resonance_peak_is_analytic(zeta, wn):
    G = control.ss(control.tf([wn ** 2], [1.0, 2 * zeta * wn, wn ** 2]))
    norm, w = hinfnorm(G)
    exact = 1.0 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    assert exact * (1 - 2.5e-9) <= norm <= exact * (1 + 1e-14), (norm, exact)
    assert w == pytest.approx(wn * np.sqrt(1 - 2 * zeta ** 2), rel=1e-4)


def sigma_max(sys, w):
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    return np.linalg.svd(C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D, compute_uv=False)[0]


def random_stable(rng, n, p, m):
    """Lightly damped modes at spread frequencies (several separate peaks)."""
    blocks = []
    for k in range(n // 2):
        wk, zk = 10 ** rng.uniform(-1, 2), rng.uniform(0.02, 0.3)
        blocks.append(np.array([[-zk * wk, wk], [-wk, -zk * wk]]))
    A = np.zeros((n, n))
    for k, b in enumerate(blocks):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = b
    T = rng.normal(size=(n, n)) + 3 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    return control.ss(A, rng.normal(size=(n, m)), rng.normal(size=(p, n)), 0.1 * rng.normal(size=(p, m)))


@pytest.mark.parametrize("seed", range(6))
def test_norm_is_the_peak_singular_value(seed):
    rng = np.random.default_rng(seed)
    G = random_stable(rng, 8, 2, 3)
    norm, w_peak = hinfnorm(G)
    lw = np.linspace(-2.5, 3.5, 6000)
    vals = np.array([sigma_max(G, 10 ** x) for x in lw])
    k = int(np.argmax(vals))
    best = -minimize_scalar(lambda x: -sigma_max(G, 10 ** x), bounds=(lw[max(k - 1, 0)], lw[min(k + 1, lw.size - 1)]),
                            method="bounded", options={"xatol": 1e-12}).fun
    best = max(best, vals.max())
    assert norm >= best * (1 - 2.5e-9), (norm, best)
    assert norm <= best * (1 + 1e-7), (norm, best)
    assert sigma_max(G, w_peak) == pytest.approx(norm, rel=1e-12)


@pytest.mark.parametrize("shape", [(2, 3), (3, 2), (1, 4)])
def test_a_static_gain_keeps_its_shape(shape):
    D = np.arange(1.0, 1.0 + np.prod(shape)).reshape(shape)
    s = _ss(D)
    assert s.nstates == 0 and (s.noutputs, s.ninputs) == shape
    np.testing.assert_array_equal(np.asarray(s.D), D)
    norm, _ = hinfnorm(s)
    assert norm == pytest.approx(np.linalg.svd(D, compute_uv=False)[0], rel=1e-14)


def test_a_peak_at_dc_is_found():
    """1/(s + 1) and a MIMO low-pass: the largest gain is at w = 0."""
    norm, w = hinfnorm(control.ss(control.tf([1.0], [1.0, 1.0])))
    assert norm == pytest.approx(1.0, rel=1e-12) and w == 0.0
    G = control.ss(np.diag([-1.0, -4.0]), np.eye(2), np.array([[1.0, 0.5], [0.0, 2.0]]), np.zeros((2, 2)))
    H0 = np.asarray(G.C) @ np.linalg.solve(-np.asarray(G.A), np.asarray(G.B))
    assert hinfnorm(G)[0] == pytest.approx(np.linalg.svd(H0, compute_uv=False)[0], rel=1e-12)


def test_an_integrator_has_no_finite_norm():
    """A pole at s = 0 exactly: not stable, infinite norm."""
    from rotorloss.loopshaping import is_stable
    G = control.ss(control.tf([1.0], [1.0, 0.0]))
    assert not is_stable(G, tol=0.0)
    norm, w = hinfnorm(G)
    assert norm == np.inf and np.isnan(w)


def test_a_band_pass_with_real_poles_below_1_rad_s():
    """s / (s + 0.5)^2 peaks at w = 0.5 rad/s with gain 1 (|j w| / (w^2 + 0.25) at w = 0.5)."""
    G = control.ss(control.tf([1.0, 0.0], [1.0, 1.0, 0.25]))
    norm, w = hinfnorm(G)
    assert norm == pytest.approx(1.0, rel=2.5e-9) and w == pytest.approx(0.5, rel=1e-4)
