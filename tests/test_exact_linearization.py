"""The exact-linearization identity, through the compiled C, every failure case.

d/dt phi(x_hat) = J_phi (f_hat + G_hat (alpha + beta v)) = A_r phi(x_hat) + B_r v.
"""
import numpy as np
import pytest

from newton_euler import P, thrusts_for_inputs, xdot_reference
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


def inner_rates_physics(case, xh, u_hat):
    """x_hat' from the independent Newton-Euler model (tests/newton_euler.py),
    I_R = 0 (the control model), thrusts from Eq. (4) with rotor j stopped."""
    q = {**P, "IR": 0.0}
    x = np.zeros(12)
    x[[0, 1, 3, 4, 5]] = xh + np.r_[0, 0, 0, 0, case.r_bar]
    f = thrusts_for_inputs(case.u_eq + u_hat, case.rotor, q)
    return xdot_reference(x, f, q)[[0, 1, 3, 4, 5]]


def test_inner_model_is_the_physics(case, rng):
    """f_hat + G_hat u_hat (generated C) = the Newton-Euler rates, I_R = 0, at random points."""
    for _ in range(100):
        xh = np.concatenate([rng.uniform(-1.2, 1.2, 2), rng.uniform(-5, 5, 3)])
        u_hat = rng.normal(size=3) * np.array([2.0, 0.2, 0.01])
        got = case.drift(xh) + case.input_matrix(xh) @ u_hat
        np.testing.assert_allclose(got, inner_rates_physics(case, xh, u_hat), rtol=1e-11, atol=1e-11)


def _jacobian(fun, x0, h):
    return np.column_stack([(fun(x0 + h * e) - fun(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))])


def test_law_at_origin(case):
    """At the spinning hover the robust law is the identity to first order and
    (A_r, B_r) is the physics' Jacobian linearization (Eq. 26).

    alpha(0) = 0 and beta(0) = I hold by construction of Eq. (21) whatever the
    model; what can fail: d alpha / d x_hat (0) = 0 (else L of Eq. 21 is wrong),
    and A_r, B_r against central differences of the independent Newton-Euler
    model (else the model or its linearization is wrong)."""
    z = np.zeros(5)
    np.testing.assert_allclose(case.alpha(z), 0, atol=1e-12)
    np.testing.assert_allclose(case.beta(z), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(case.coords(z), 0, atol=1e-15)
    A, B, _C = case.linearization()
    dalpha = _jacobian(case.alpha, z, 1e-5)       # measured ~1e-11; B^+ A (the size of a
    scale = np.abs(np.linalg.pinv(B) @ A).max()   # feedback that moves A_r) is 2.5
    assert np.abs(dalpha).max() < 1e-8 * scale, dalpha
    A_fd = _jacobian(lambda xh: inner_rates_physics(case, xh, np.zeros(3)), z, 1e-6)
    B_fd = _jacobian(lambda uh: inner_rates_physics(case, z, uh), np.zeros(3), 1e-6)
    np.testing.assert_allclose(A, A_fd, rtol=1e-7, atol=1e-7 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=1e-7, atol=1e-7 * np.abs(B).max())
    np.testing.assert_allclose(inner_rates_physics(case, z, np.zeros(3)), 0, atol=1e-12)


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
