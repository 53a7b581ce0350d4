"""The controller designs checked by what they claim.

* inner loop (rotorloss.inner_design): the loop-shaping weights put each
  shaped channel's crossover at wc, and the final loop (after the
  Glover-McFarlane controller) crosses over near wc, loop at a time;
* the discretization refuses a controller rate below 10x the crossover, in
  consistent units (2 pi rate_hz against 10 wc, both rad/s);
* outer loop (rotorloss.outer_design): the PID with drag compensation places
  the closed-loop poles of each axis at (s + w)^3;
* parked-rotor loop: its input directions leave the rotor opposite the failed
  one at its hover thrust.

Every expected value is built here from the claim (frequency responses taken
apart, the closed loop assembled from the gains, the allocation Eq. 4 written
out), not read back from the design code.
"""
import numpy as np
import pytest
from scipy.optimize import brentq

from rotorloss import FailureCase
from rotorloss.inner_design import (design_inner_loop, design_parked_rotor_loop,
                                    high_frequency_gain, parked_rotor_directions)
from rotorloss.outer_design import NominalDesign, OuterLoopDesign

ROTORS = (1, 2, 3, 4)
CROSSOVERS = (10.0, 30.0, 100.0)   # rad/s: a decade and more above the open-loop
                                   # dynamics (|r_bar| = 1.96, k_r/I_xx = 1.0 rad/s)


@pytest.fixture(scope="module", params=ROTORS)
def case(request):
    return FailureCase(request.param)


@pytest.fixture(scope="module")
def designs(case):
    return {wc: design_inner_loop(case, wc) for wc in CROSSOVERS}


def freq(sys, w):
    return np.atleast_2d(np.asarray(sys(1j * w)))


def test_decoupling_weight_is_the_decoupling_matrix_at_hover(case):
    """W1's static part is M(0)^-1: the rows C_i A^(r_i - 1) B of (A_r, B_r, C_r)
    equal Eq. (25)'s decoupling matrix at x_hat = 0 (generated from the Lie derivatives)."""
    A, B, C = case.linearization()
    np.testing.assert_allclose(high_frequency_gain(A, B, C), case.decoupling_matrix(np.zeros(5)),
                               rtol=1e-12, atol=1e-12)


# -- inner loop: crossovers ---------------------------------------------------------

def shaped_diagonal(design, w):
    """|diag(W2 G W1)(j w)| from the three frequency responses, G the plant of the case."""
    G = design.case.state_space()
    L = freq(design.ncf.W2, w) @ freq(G, w) @ freq(design.ncf.W1, w)
    return np.abs(np.diag(L))


@pytest.mark.parametrize("wc", CROSSOVERS)
def test_weights_place_each_shaped_crossover_at_wc(designs, wc):
    """The weights' claim: each channel of the shaped plant W2 G W1 has unit gain
    at wc (exactly, by the channel gains k_i) and crosses 1 there, falling at
    about -20 dB/decade (slope between -0.8 and -1.5 over wc/2..2wc)."""
    d = designs[wc]
    np.testing.assert_allclose(shaped_diagonal(d, wc), 1.0, rtol=1e-9)
    assert np.all(shaped_diagonal(d, wc / 1.2) > 1.0)
    assert np.all(shaped_diagonal(d, 1.2 * wc) < 1.0)
    slope = np.log(shaped_diagonal(d, 2 * wc) / shaped_diagonal(d, wc / 2)) / np.log(4.0)
    assert np.all((-1.5 < slope) & (slope < -0.8)), slope


def loop_at_a_time(G, K, w, i):
    """Return ratio of loop i broken at output i, the others closed.

    K is a positive-feedback controller (u = K y).  With y_i replaced by an
    injected d, y = G K (E y + e_i d), E = I - e_i e_i^T; the negative-feedback
    loop gain is L_i = -y_i / d.
    """
    GK = freq(G, w) @ freq(K, w)
    n = GK.shape[0]
    e = np.zeros(n)
    e[i] = 1.0
    E = np.eye(n) - np.outer(e, e)
    y = np.linalg.solve(np.eye(n) - GK @ E, GK @ e)
    return -y[i]


def achieved_crossover(design, i):
    """First frequency above wc/10 where |L_i| falls through 1 (log-grid scan, then brentq)."""
    wc = design.crossover
    f = lambda lw: np.log(abs(loop_at_a_time(design.G, design.K, np.exp(lw), i)))
    grid = np.linspace(np.log(wc / 10), np.log(10 * wc), 400)
    vals = np.array([f(g) for g in grid])
    k = int(np.argmax(vals < 0))
    assert k > 0 and vals[k - 1] > 0, "no gain crossover in wc/10..10wc"
    return float(np.exp(brentq(f, grid[k - 1], grid[k], xtol=1e-12)))


@pytest.mark.parametrize("wc", CROSSOVERS)
def test_achieved_crossovers_near_wc(designs, wc):
    """Loop at a time (others closed), the designed loops cross over near wc.

    Tolerance: the Glover-McFarlane controller Ks has gain below 1 around
    crossover, which lowers every crossover.  Measured (all rotors,
    wc = 10..100 rad/s): roll/pitch 0.89-0.96 wc, yaw rate 0.70-0.71 wc (its
    shaped slope is shallower, so the same gain loss moves it further).
    Stated: roll/pitch within 15 % of wc, yaw rate 0.6..1.0 wc; a weight that
    misplaces the shaped crossover by 1.5x leaves both bands.  The design's own
    report must agree with this independent computation to 0.5 %.
    """
    d = designs[wc]
    got = np.array([achieved_crossover(d, i) for i in range(3)])
    ratio = got / wc
    assert np.all(np.abs(ratio[:2] - 1.0) <= 0.15), ratio
    assert 0.6 <= ratio[2] <= 1.0, ratio
    np.testing.assert_allclose(d.report()["crossover_achieved"], got, rtol=5e-3)


# -- discretization: rate check in rad/s ------------------------------------------------

@pytest.mark.parametrize("wc", (30.0, 100.0))
def test_rate_check_compares_rad_per_s(case, designs, wc):
    """2 pi rate_hz >= 10 wc: just above the limit discretizes, just below is refused."""
    limit_hz = 10.0 * wc / (2.0 * np.pi)
    ctl = designs[wc].discretize(limit_hz * (1 + 1e-6))
    assert ctl.Ts == pytest.approx(1.0 / (limit_hz * (1 + 1e-6)), rel=1e-12)
    with pytest.raises(ValueError, match="10x"):
        designs[wc].discretize(limit_hz * (1 - 1e-6))


def test_reference_scaling_is_the_dc_gain_of_w2(designs):
    """N = W2d(1) = W2(0) (Tustin keeps the DC gain): identity for W2 = diag(1, 1, 3wc/(s+3wc));
    the full-input loop drives v directly (S = I)."""
    for wc, d in designs.items():
        ctl = d.discretize()
        np.testing.assert_allclose(ctl.N, np.eye(3), atol=1e-9)
        np.testing.assert_array_equal(ctl.S, np.eye(3))


def test_parked_rate_check_compares_rad_per_s(case):
    d = design_parked_rotor_loop(case)
    limit_hz = 10.0 * d.crossover / (2.0 * np.pi)
    d.discretize(limit_hz * (1 + 1e-6))
    with pytest.raises(ValueError, match="10x"):
        d.discretize(limit_hz * (1 - 1e-6))


# -- outer loop: poles at (s + w)^3 ------------------------------------------------------

def outer_axis_closed_loop(kp, kd, ki, drag):
    """State (int e, x, v) of one axis, x_ref = 0: x'' = a - drag v with
    a = kp e - kd v + ki int(e) + drag v (drag compensation), e = -x."""
    return np.array([[0.0, -1.0, 0.0],
                     [0.0, 0.0, 1.0],
                     [ki, -kp, -kd + drag - drag]])


@pytest.mark.parametrize("design", [OuterLoopDesign(), OuterLoopDesign(w_xy=0.7, w_z=1.9),
                                    OuterLoopDesign(w_xy=2.5, w_z=0.3)],
                         ids=["paper-vehicle-defaults", "w0.7-1.9", "w2.5-0.3"])
def test_outer_loop_poles_at_triple_w(design):
    """Characteristic polynomial of each axis = (s + w)^3, i.e. s^3 + 3w s^2 + 3w^2 s + w^3."""
    from rotorloss.vehicle import Vehicle
    v = Vehicle.paper()
    g = design.gains()
    for w, (kp, kd, ki) in ((design.w_xy, (g["kp_xy"], g["kd_xy"], g["ki_xy"])),
                            (design.w_z, (g["kp_z"], g["kd_z"], g["ki_z"]))):
        A = outer_axis_closed_loop(kp, kd, ki, v.kt / v.m)
        np.testing.assert_allclose(np.poly(A), [1.0, 3 * w, 3 * w ** 2, w ** 3], rtol=1e-12)
        poles = np.linalg.eigvals(A)
        np.testing.assert_allclose(poles.real, -w, atol=1e-4 * w)   # triple root: eps^(1/3) spread
        np.testing.assert_allclose(poles.imag, 0.0, atol=1e-4 * w)


@pytest.mark.parametrize("design", [NominalDesign(), NominalDesign(w_att=17.0, w_pos=0.6, w_yaw=3.5),
                                    NominalDesign(w_int=0.0)],
                         ids=["defaults", "w17-0.6-3.5", "pd-only"])
def test_nominal_loops_place_their_poles(design):
    """The healthy law makes each output a double integrator, y'' = w.  Attitude
    and yaw: PD, s^2 + kd s + kp = (s + w)^2.  Position and altitude: PID,
    s^3 + kd s^2 + kp s + ki = (s + w_pos)^2 (s + w_int), and kp / kd the
    speed-loop form's position gain."""
    g = design.gains()
    for w, kp, kd in ((design.w_att, g["kp_att"], g["kd_att"]), (design.w_yaw, g["kp_yaw"], g["kd_yaw"])):
        A = np.array([[0.0, 1.0], [-kp, -kd]])
        np.testing.assert_allclose(np.poly(A), [1.0, 2 * w, w ** 2], rtol=1e-12)
    w, wi = design.w_pos, design.w_int
    expect = np.polymul([1.0, 2 * w, w ** 2], [1.0, wi])
    for axis in ("pos", "alt"):
        kp, kd, ki = g[f"kp_{axis}"], g[f"kd_{axis}"], g[f"ki_{axis}"]
        # state (int e, e, e'): the third derivative of int e is -ki int e - kp e - kd e'
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]])
        np.testing.assert_allclose(np.poly(A), expect, rtol=1e-12, atol=1e-15)
        assert g[f"pv_{axis}"] == pytest.approx(kp / kd, rel=1e-15)


# -- parked-rotor directions -------------------------------------------------------------

def eq4(vehicle):
    """Eq. (4): (u_f, tau_p, tau_q, tau_r) = A f."""
    l, d = vehicle.l, vehicle.d
    return np.array([[1, 1, 1, 1], [0, -l, 0, l], [-l, 0, l, 0], [d, -d, d, -d]], dtype=float)


def test_parked_directions_keep_the_opposite_rotor(case, rng):
    """Along v = S w the rotor opposite the failed one keeps its hover thrust (0 N),
    checked through the allocation; the allocation itself checked against Eq. 4."""
    v = case.vehicle
    S = parked_rotor_directions(case)
    assert S.shape == (3, 2) and np.linalg.matrix_rank(S) == 2
    failed, opposite = case.rotor - 1, (case.rotor + 1) % 4
    kept = {1: 1, 3: 1, 2: 2, 4: 2}[case.rotor]   # row of Eq. 4 kept: tau_p (1, 3 lost), tau_q (2, 4)
    f_eq = case.allocation(case.u_eq)
    for _ in range(20):
        u = case.u_eq + S @ (rng.normal(size=2) * np.array([0.05, 0.5]))
        f = case.allocation(u)
        wrench = eq4(v) @ f
        assert f[failed] == 0.0
        np.testing.assert_allclose(wrench[[0, kept, 3]], u, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(f[opposite], f_eq[opposite], atol=1e-12)
    # a direction outside S (plain collective) does move it: the check can fail
    f = case.allocation(case.u_eq + np.array([0.5, 0.0, 0.0]))
    assert abs(f[opposite] - f_eq[opposite]) > 0.1
    # and the controller flies along these directions
    np.testing.assert_allclose(design_parked_rotor_loop(case).discretize().S, S)
