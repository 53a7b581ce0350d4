"""Level 1: symbolic identities of the derivation (SymPy, exact)."""
import numpy as np
import pytest
import sympy as sp

from derive import model
from newton_euler import P, thrusts_for_inputs, xdot_reference
from derive.failure import FailedQuadrotor
from derive.linearization import InnerLinearization

m, g, Ixx, Izz, l, d, kr = model.m, model.g, model.Ixx, model.Izz, model.l, model.d, model.kr
ROTORS = (1, 2, 3, 4)


def zero(mat):
    return all(sp.simplify(e) == 0 for e in sp.Matrix(mat))


@pytest.fixture(scope="module", params=ROTORS)
def lin(request):
    return InnerLinearization(request.param)


def test_rotor2_matches_paper_with_errata():
    il = InnerLinearization(2)
    phi, theta = il.states[0], il.states[1]
    S, C, T = sp.sin(phi), sp.cos(phi), sp.tan(theta)
    rb = m * g * d / kr
    # Eq. (25) with errata 4: (1,3) = C1 T2 / Izz - l/(2 d Ixx); row 3 = [0, 0, 1/Izz].
    M_paper = sp.Matrix([[l / (2 * Ixx), S * T / Ixx, C * T / Izz - l / (2 * d * Ixx)],
                         [0, C / Ixx, -S / Izz],
                         [0, 0, 1 / Izz]])
    assert zero(il.decoupling_matrix - M_paper)
    A_paper = sp.Matrix([[0, rb, 1, 0, 0],
                         [-rb, 0, 0, 1, 0],
                         [0, 0, -kr / Ixx, rb * (Ixx - Izz) / Ixx, 0],
                         [0, 0, -rb * (Ixx - Izz) / Ixx, -kr / Ixx, 0],
                         [0, 0, 0, 0, -kr / Izz]])
    # Eq. (26b) = G_hat(0) with erratum 3 (third row [l/(2Ixx), 0, -l/(2 d Ixx)]).
    B_paper = sp.Matrix([[0, 0, 0], [0, 0, 0],
                         [l / (2 * Ixx), 0, -l / (2 * d * Ixx)],
                         [0, 1 / Ixx, 0],
                         [0, 0, 1 / Izz]])
    A, B, C_r = il.jacobian_linearization
    assert zero(A - A_paper)
    assert zero(B - B_paper)
    assert C_r == sp.Matrix([[1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 0, 0, 1]])


def test_rotor2_allocation_is_eq9_with_erratum():
    fq = FailedQuadrotor(2)
    u1, u2, u3 = fq.inputs
    f1, _f2, f3, f4 = fq.thrusts
    # Eq. (9) with erratum 2 (1/q -> 1/d).
    assert sp.simplify(f1 - (u1 - 2 * u2 / l + u3 / d) / 4) == 0
    assert sp.simplify(f3 - (u1 + 2 * u2 / l + u3 / d) / 4) == 0
    assert sp.simplify(f4 - (2 * u1 - 2 * u3 / d) / 4) == 0
    assert sp.simplify(fq.lost_torque - l / 2 * (u1 - u3 / d)) == 0  # Eq. 14d


@pytest.mark.parametrize("rotor,sign", [(1, -1), (2, +1), (3, -1), (4, +1)])
def test_spin_direction_derived(rotor, sign):
    fq = FailedQuadrotor(rotor)
    assert sp.simplify(fq.r_bar - sign * m * g * d / kr) == 0
    assert sp.simplify(fq.u_eq[2] - kr * fq.r_bar) == 0
    assert fq.u_eq[1] == 0


def test_relative_degree_and_invertible_decoupling(lin):
    assert lin.relative_degrees == (2, 2, 1)
    det = sp.factor(lin.decoupling_matrix.det())
    phi = lin.states[0]
    # +-l cos(phi) / (2 Ixx^2 Izz): invertible for |phi| < pi/2.
    assert sp.simplify(det ** 2 - (l * sp.cos(phi) / (2 * Ixx ** 2 * Izz)) ** 2) == 0


def test_origin_is_equilibrium(lin):
    f_hat, _G, _h = lin.model
    assert zero(f_hat.subs({s: 0 for s in lin.states}))


def test_classical_law_is_exact(lin):
    """J_phic f = A_c phi_c + B_c b and J_phic G = B_c M (Lie structure), M beta_c = I."""
    f, G, _h = lin.model
    J = lin.classical_coords.jacobian(lin.states)
    Ac, Bc = lin.brunovsky
    assert (J * f - Ac * lin.classical_coords - Bc * lin.lie_drift).applyfunc(sp.expand) == sp.zeros(5, 1)
    assert (J * G - Bc * lin.decoupling_matrix).applyfunc(sp.expand) == sp.zeros(5, 3)
    _alpha_c, beta_c = lin.classical_law
    assert zero(lin.decoupling_matrix * beta_c - sp.eye(3))


def test_robust_law_lands_on_jacobian_linearization(lin):
    """With w = L x_r + R^-1 v (Eq. 21) the Brunovsky system becomes (A_r, B_r):
    T^-1 (A_c T + B_c L) = A_r and T^-1 B_c R^-1 = B_r (Eq. 21 with Eq. 19)."""
    T, L, R = lin.robust_matrices
    Ac, Bc = lin.brunovsky
    A, B, _C = lin.jacobian_linearization
    assert zero(T.inv() * (Ac * T + Bc * L) - A)
    assert zero(T.inv() * Bc * R.inv() - B)
    alpha, beta, phi = lin.robust_linearizing_law
    at0 = {s: 0 for s in lin.states}
    assert zero(alpha.subs(at0))
    assert zero(beta.subs(at0) - sp.eye(3))
    assert zero(phi.subs(at0))
    assert zero(phi.jacobian(lin.states).subs(at0) - sp.eye(5))


def _numeric_point(rng):
    """A random state, input and parameter set as SymPy substitutions (and as numbers)."""
    x = np.r_[rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3, 1), rng.uniform(-5, 5, 3),
              rng.uniform(-5, 5, 3), rng.uniform(-4, 4, 3)]
    u = np.array([rng.uniform(2, 8), rng.uniform(-0.3, 0.3), rng.uniform(-0.02, 0.02)])
    q = {k: P[k] * rng.uniform(0.5, 2.0) for k in P}
    subs = dict(zip(model.STATE, x))
    subs.update({sym: q[name] for sym, name in zip(model.PARAMS, model.PARAM_NAMES)})
    return x, u, q, subs


@pytest.mark.parametrize("rotor", ROTORS)
def test_control_model_is_newton_euler_without_gyroscope(rotor):
    """Eq. (14) (the control model with rotor j stopped, driven by u) equals the
    independent Newton-Euler model of tests/newton_euler.py with I_R = 0 and the
    thrusts from Eq. (4) solved there, at random states and parameters."""
    fq = FailedQuadrotor(rotor)
    rng = np.random.default_rng(rotor)
    for _ in range(5):
        x, u, q, subs = _numeric_point(rng)
        subs.update(dict(zip(fq.inputs, u)))
        got = np.array([float(e) for e in fq.rhs.subs(subs).evalf(30)])
        ref = xdot_reference(x, thrusts_for_inputs(u, rotor, q), {**q, "IR": 0.0})
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_verification_plant_is_newton_euler_with_gyroscope():
    """The symbolic verification plant (Eq. 5 included) equals the independent model."""
    plant = model.verification_plant()
    rng = np.random.default_rng(5)
    for _ in range(5):
        x, _u, q, subs = _numeric_point(rng)
        f = rng.uniform(0.0, 5.0, 4)
        subs.update(dict(zip(model.THRUSTS, f)))
        got = np.array([float(e) for e in plant.subs(subs).evalf(30)])
        np.testing.assert_allclose(got, xdot_reference(x, f, q), rtol=1e-12, atol=1e-12)


def test_gyroscopic_moment_sign():
    """Eq. (5) is the reaction -Omega x h of the propellers' angular momentum
    h = I_R sum_j s_j w_j e_z, w_j = sqrt(f_j / b), with s = (-1, +1, -1, +1):
    M1, M3 clockwise, M2, M4 counter-clockwise seen from above (Fig. 1)."""
    F = sp.symbols("F1:5", positive=True)
    mg = sp.Matrix(model.gyroscopic_moment(model.THRUSTS)).subs(dict(zip(model.THRUSTS, F)))
    p, q, r = model.STATE[3:6]
    h = model.IR * sum(s * sp.sqrt(Fj / model.b) for s, Fj in zip((-1, 1, -1, 1), F))
    expected = -sp.Matrix([p, q, r]).cross(sp.Matrix([0, 0, h]))
    assert zero(mg - expected)
