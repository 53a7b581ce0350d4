"""ncfsyn / ncfmargin against published numbers.

Skogestad & Postlethwaite, Multivariable Feedback Control (2nd ed.), Example
9.3; MATLAB Robust Control Toolbox documentation of ncfmargin.
"""
import control
import numpy as np
import pytest

from rotorloss.loopshaping import _loop, hinfnorm, is_stable, ncfmargin, ncfsyn

s = control.tf("s")


def ss(tf):
    return control.tf2ss(tf)


def test_skogestad_example_9_3():
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    r = ncfsyn(ss(G), ss((s + 2) / s))
    assert r.gamma_min == pytest.approx(2.3388, abs=1e-4)
    assert r.emax == pytest.approx(1 / r.gamma_min)
    assert r.gamma == pytest.approx(1.1 * r.gamma_min)


def test_second_order_plant_with_integral_weight():
    P = (s + 5) / (s ** 2 + 2 * s + 10)
    W1 = 1 / s
    r = ncfsyn(ss(P), ss(W1), factor=1.1)
    assert r.gamma_min == pytest.approx(1.4506, abs=1e-4)
    assert ncfmargin(r.Gs, r.Ks, +1) == pytest.approx(0.6325, abs=1e-4)
    assert ncfmargin(ss(P), ss(W1) * r.Ks, +1) == pytest.approx(0.4472, abs=1e-4)
    # K = W1 Ks W2 with W2 = I
    assert ncfmargin(ss(P), r.K, +1) == pytest.approx(0.4472, abs=1e-4)


def test_matlab_ncfmargin_example():
    p = ss(4 / (s - 0.001))
    assert ncfmargin(p, 1, sign=-1) == pytest.approx(0.7069, abs=1e-4)
    assert ncfmargin(p, 10, sign=-1) == pytest.approx(0.0995, abs=1e-4)
    # the same controller in positive feedback destabilizes the loop
    assert ncfmargin(p, 1, sign=+1) == 0.0


@pytest.mark.parametrize("factor", [1.05, 1.1, 1.5])
def test_guarantee_and_stability_mimo_with_feedthrough(factor):
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    A[0, 0] += 2.0  # unstable
    G = control.ss(A, rng.normal(size=(4, 2)), rng.normal(size=(2, 4)), 0.3 * rng.normal(size=(2, 2)))
    r = ncfsyn(G, np.diag([2.0, 0.5]), factor=factor)
    cl = _loop(r.Gs, r.Ks, +1)
    assert is_stable(cl)
    norm, _ = hinfnorm(cl)
    assert norm <= r.gamma * (1 + 1e-6)
    assert 1 / norm >= 1 / r.gamma - 1e-9
    assert is_stable(_loop(G, r.K, +1))


def test_hinfnorm_of_known_systems():
    wn, z = 3.0, 0.1  # resonance peak 1/(2 z sqrt(1 - z^2))
    g = ss(wn ** 2 / (s ** 2 + 2 * z * wn * s + wn ** 2))
    norm, w = hinfnorm(g)
    assert norm == pytest.approx(1 / (2 * z * np.sqrt(1 - z ** 2)), rel=1e-7)
    assert w == pytest.approx(wn * np.sqrt(1 - 2 * z ** 2), rel=1e-4)
    assert hinfnorm(ss(1 / (s - 1)))[0] == np.inf


def test_bad_arguments():
    with pytest.raises(ValueError, match="sign"):
        ncfmargin(ss(1 / (s + 1)), 1, sign=0)
    with pytest.raises(ValueError, match="factor"):
        ncfsyn(ss(1 / (s + 1)), factor=0.9)
