"""The exact-linearization identity, through the compiled C, every failure case.

d/dt phi(x_hat) = J_phi (f_hat + G_hat (alpha + beta v)) = A_r phi(x_hat) + B_r v.
"""
import numpy as np
import pytest

from rotorloss import FailureCase

ROTORS = (1, 2, 3, 4)


@pytest.fixture(scope="module", params=ROTORS)
def case(request, clib):
    return FailureCase(request.param, library=clib)


def test_identity_at_random_points(case, rng):
    A, B, _C = case.linearization()
    worst = 0.0
    for _ in range(200):
        xh = np.concatenate([rng.uniform(-1.2, 1.2, 2), rng.uniform(-5, 5, 3)])
        v = rng.uniform(-50, 50, 3)
        u_hat = case.alpha(xh) + case.beta(xh) @ v
        lhs = case.coords_jacobian(xh) @ (case.drift(xh) + case.input_matrix(xh) @ u_hat)
        rhs = A @ case.coords(xh) + B @ v
        # relative to the size of the terms that cancel
        scale = max(np.linalg.norm(rhs), np.linalg.norm(B @ v), np.linalg.norm(A @ case.coords(xh)))
        worst = max(worst, np.linalg.norm(lhs - rhs) / scale)
    assert worst < 1e-8, worst


def test_law_at_origin(case):
    z = np.zeros(5)
    np.testing.assert_allclose(case.alpha(z), 0, atol=1e-12)
    np.testing.assert_allclose(case.beta(z), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(case.coords(z), 0, atol=1e-15)


def test_coords_are_identity_to_first_order(case, rng):
    """phi(x_hat) = x_hat + O(|x_hat|^2): the remainder shrinks quadratically."""
    direction = rng.normal(size=5)
    rem = [np.linalg.norm(case.coords(e * direction) - e * direction) for e in (1e-2, 5e-3)]
    assert rem[0] > 0
    assert 3.5 < rem[0] / rem[1] < 4.5  # halving the step quarters the remainder


def test_equilibrium_input_holds_hover(case):
    """u_eq through the allocation and the verification plant: a steady spin
    carried by the healthy pair alone (m g / 2 each), opposite rotor at 0."""
    v = case.vehicle
    f = case.allocation(case.u_eq)
    opposite = (case.rotor + 1) % 4 + 1
    assert f[case.rotor - 1] == 0
    np.testing.assert_allclose(f[opposite - 1], 0, atol=1e-12)
    np.testing.assert_allclose(np.delete(f, [case.rotor - 1, opposite - 1]), v.m * v.g / 2)
    x = np.zeros(12)
    x[5] = case.r_bar
    xdot = case.library.function("plant")(x, f, v.params)
    np.testing.assert_allclose(xdot, np.r_[0, 0, case.r_bar, np.zeros(9)], atol=1e-12)
