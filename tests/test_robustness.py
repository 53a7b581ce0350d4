"""The propellers' gyroscopic moment at the spinning hover (docs/robustness.md,
"The net gyroscopic coupling"): inner_design.propeller_gyroscopic_terms against a
finite-difference Jacobian of the verification plant, which has Eq. 5 (the
control model does not)."""
import numpy as np
import pytest

from rotorloss.failure_case import FailureCase, plant
from rotorloss.inner_design import design_parked_rotor_loop, propeller_gyroscopic_terms
from rotorloss.vehicle import Vehicle


def hover(vehicle, rotor):
    """The spinning hover written out: failed and partner rotor at 0 N, the pair
    at m g / 2 each, r = +m g d / k_r for rotors 2, 4 and - for 1, 3 (README)."""
    f = np.full(4, vehicle.m * vehicle.g / 2)
    f[rotor - 1] = 0.0
    f[(rotor + 1) % 4] = 0.0
    x = np.zeros(12)
    x[5] = (1 if rotor in (2, 4) else -1) * vehicle.m * vehicle.g * vehicle.d / vehicle.kr
    x[8] = 2.0
    return x, f


def rate_jacobian(vehicle, rotor, h=1e-6):
    """d(p', q') / d(p, q) of the verification plant at the hover (central differences)."""
    x, f = hover(vehicle, rotor)
    J = np.zeros((2, 2))
    for k in (0, 1):
        e = np.zeros(12)
        e[3 + k] = h
        J[:, k] = (np.asarray(plant(x + e, f, vehicle)).ravel()[3:5]
                   - np.asarray(plant(x - e, f, vehicle)).ravel()[3:5]) / (2 * h)
    return J


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_gyroscopic_terms_are_the_plants(rotor):
    v = Vehicle.paper()
    without = Vehicle.paper(IR=1e-12)      # the same plant without the blades' momentum
    expected = rate_jacobian(v, rotor) - rate_jacobian(without, rotor)
    dA = propeller_gyroscopic_terms(FailureCase(rotor, v))
    assert np.allclose(dA[2:4, 2:4], expected, rtol=1e-6, atol=1e-9)
    # nothing else changes: the moment acts on p' and q' only, through p and q
    mask = np.ones((5, 5), bool)
    mask[2, 3] = mask[3, 2] = False
    assert not dA[mask].any()


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_gyroscopic_terms_oppose_the_body_coupling(rotor):
    """The working pair turns against the body's spin: its momentum takes away
    I_R 2 sqrt(m g / 2 b) / ((I_zz - I_xx) |r_bar|) = 75 % of the coupling (paper vehicle)."""
    v = Vehicle.paper()
    case = FailureCase(rotor, v)
    A, _B, _C = case.linearization()
    dA = propeller_gyroscopic_terms(case)
    share = v.IR * 2 * np.sqrt(v.m * v.g / (2 * v.b)) / ((v.Izz - v.Ixx) * v.m * v.g * v.d / v.kr)
    assert share == pytest.approx(0.7509, abs=1e-3)
    for i, k in ((2, 3), (3, 2)):
        assert np.sign(dA[i, k]) == -np.sign(A[i, k])
        assert abs(dA[i, k]) == pytest.approx(share * abs(A[i, k]), rel=1e-9)


def test_gyroscopic_design_option_is_off_by_default():
    case = FailureCase(2)
    plain = design_parked_rotor_loop(case)
    with_gyro = design_parked_rotor_loop(case, gyroscopic=True)
    assert np.allclose(plain.G.A, case.linearization()[0])
    assert np.allclose(with_gyro.G.A, case.linearization()[0] + propeller_gyroscopic_terms(case))
    assert with_gyro.report()["closed_loop_stable"]
