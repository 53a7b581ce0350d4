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
import control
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


@pytest.fixture(scope="module")
def parked(case):
    return design_parked_rotor_loop(case)


def freq(sys, w):
    """Frequency response at j w: C (j w I - A)^-1 B + D for a state-space system."""
    if isinstance(sys, control.StateSpace):
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sys.A, sys.B, sys.C, sys.D))
        if A.size == 0:
            return D.astype(complex)
        return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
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


# -- the weights are the documented ones (inner_design's module docstring) ---------------

def documented_shapes(wc, s):
    """w_angle = (s + wc/3)(s + wc/10) / (s (s + 3 wc)), w_rate = (s + wc/10) / s,
    roll-off 3 wc / (s + 3 wc)."""
    w_angle = (s + wc / 3) * (s + wc / 10) / (s * (s + 3 * wc))
    w_rate = (s + wc / 10) / s
    return w_angle, w_rate, 3 * wc / (s + 3 * wc)


@pytest.mark.parametrize("wc", CROSSOVERS)
def test_weights_have_the_documented_zeros_and_poles(designs, wc):
    """M(0) W1 = diag(k1 w_angle, k2 w_angle, k3 w_rate) and W2 = diag(1, 1, roll-off):
    each channel divided by its documented shape is one constant over four decades
    (a zero or pole moved by any factor makes the ratio vary)."""
    d = designs[wc]
    M0 = d.case.decoupling_matrix(np.zeros(5))
    ws = wc * np.logspace(-2, 2, 9)
    ratios = []
    for w in ws:
        s = 1j * w
        w_angle, w_rate, rolloff = documented_shapes(wc, s)
        W1 = M0 @ freq(d.ncf.W1, w)
        W2 = freq(d.ncf.W2, w)
        np.testing.assert_allclose(W1 - np.diag(np.diag(W1)), 0.0, atol=1e-9 * np.abs(W1).max())
        np.testing.assert_allclose(np.diag(W2), [1.0, 1.0, rolloff], rtol=1e-12)
        ratios.append(np.diag(W1) / np.array([w_angle, w_angle, w_rate]))
    ratios = np.array(ratios)
    np.testing.assert_allclose(ratios, np.broadcast_to(ratios[0], ratios.shape), rtol=1e-9)
    assert np.all(np.abs(ratios[0].imag) <= 1e-9 * np.abs(ratios[0])) and np.all(ratios[0].real > 0)


def test_parked_weights_are_the_documented_ones(case, parked):
    """design_parked_rotor_loop: W2 = diag(10, 10, 1, 1, 3) on x_hat and
    W1 = diag(1 / |B_r S_k|) diag(1, (s + 0.3) / s) (its docstring's defaults)."""
    d = parked
    A, B, C = case.linearization()
    scale = 1.0 / np.linalg.norm(B @ d.S, axis=0)
    for w in (0.01, 0.3, 3.0, 30.0):
        np.testing.assert_allclose(freq(d.ncf.W2, w), np.diag([10.0, 10.0, 1.0, 1.0, 3.0]), rtol=1e-12)
        np.testing.assert_allclose(freq(d.ncf.W1, w), np.diag(scale * [1.0, (1j * w + 0.3) / (1j * w)]),
                                   rtol=1e-12, atol=1e-14 * scale.max())


def test_reported_stability_is_that_of_the_closed_loop(designs):
    """The report's closed_loop_stable is the sign of the poles of G with K in
    positive feedback (u = K y), assembled here from the state-space matrices."""
    for wc, d in designs.items():
        G, K = d.G, d.K
        A, B, C = (np.asarray(m) for m in (G.A, G.B, G.C))
        Ak, Bk, Ck, Dk = (np.asarray(m) for m in (K.A, K.B, K.C, K.D))
        Acl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
        assert np.max(np.linalg.eigvals(Acl).real) < 0
        assert np.max(np.linalg.eigvals(A).real) >= 0        # open loop: not stable by itself
        assert d.report()["closed_loop_stable"] is True


def phase_crossover_margins(design, i, wc):
    """Gain margins (dB) of loop i at every frequency in wc/100..100 wc where its
    phase crosses -180 deg (mod 360), from the loop-at-a-time return ratio:
    angle(-L_i) changes sign there (a log grid brackets, brentq refines)."""
    L = lambda x: loop_at_a_time(design.G, design.K, np.exp(x), i)
    lw = np.linspace(np.log(wc / 100), np.log(100 * wc), 600)
    a = np.array([np.angle(-L(x)) for x in lw])
    out = []
    for j in np.flatnonzero((a[:-1] * a[1:] < 0) & (np.abs(a[:-1] - a[1:]) < np.pi)):
        x = brentq(lambda y: np.angle(-L(y)), lw[j], lw[j + 1], xtol=1e-13)
        out.append(-20 * np.log10(abs(L(x))))
    return out


def test_reported_gain_and_phase_margins_are_the_loops(designs):
    """The report's loop-at-a-time margins: the gain margin (dB) is the smallest
    -20 log10 |L_i| at a -180 deg crossing, the phase margin 180 deg + angle L_i
    at the achieved crossover; both from the return ratio computed here."""
    wc = 30.0
    d = designs[wc]
    rep = d.report()
    for i in range(3):
        gms = phase_crossover_margins(d, i, wc)
        if gms:
            assert rep["gain_margin_db"][i] == pytest.approx(min(gms, key=abs), abs=0.02), (i, gms)
        else:
            assert rep["gain_margin_db"][i] == float("inf")
        w = achieved_crossover(d, i)
        pm = 180.0 + np.degrees(np.angle(loop_at_a_time(d.G, d.K, w, i)))
        assert rep["phase_margin_deg"][i] == pytest.approx((pm + 180.0) % 360.0 - 180.0, abs=0.05)


def test_reported_peaks_of_s_and_t(designs):
    """peak_S, peak_T: the largest singular values of S = (I - Gs Ks)^-1 and
    T = I - S (positive feedback) over frequency, from the shaped plant's and
    controller's frequency responses (a dense grid bounds the exact peak from below)."""
    d = designs[30.0]
    rep = d.report()
    ws = np.logspace(-2, 4, 1500)
    s_peak = t_peak = 0.0
    for w in ws:
        S = np.linalg.inv(np.eye(3) - freq(d.ncf.Gs, w) @ freq(d.ncf.Ks, w))
        s_peak = max(s_peak, np.linalg.svd(S, compute_uv=False)[0])
        t_peak = max(t_peak, np.linalg.svd(np.eye(3) - S, compute_uv=False)[0])
    assert s_peak <= rep["peak_S"] * (1 + 1e-6) and rep["peak_S"] <= s_peak * 1.01
    assert t_peak <= rep["peak_T"] * (1 + 1e-6) and rep["peak_T"] <= t_peak * 1.01


@pytest.mark.parametrize("loop", ["full", "parked"])
def test_stability_margin_lies_between_1_over_gamma_and_its_optimum(designs, parked, loop):
    """Glover-McFarlane (McFarlane & Glover 1990): the controller built at gamma
    achieves b(Gs, Ks) >= 1/gamma, and no controller exceeds 1/gamma_min."""
    d = designs[30.0] if loop == "full" else parked
    rep = d.report()
    assert 1.0 / rep["gamma"] * (1 - 1e-9) <= rep["b_shaped"] <= 1.0 / rep["gamma_min"] * (1 + 1e-9)
    assert rep["gamma"] == pytest.approx(1.1 * rep["gamma_min"], rel=1e-12)


def test_parked_report_poles_are_the_closed_loops(parked):
    d = parked
    A, B = np.asarray(d.G.A), np.asarray(d.G.B)
    Ak, Bk, Ck, Dk = (np.asarray(m) for m in (d.K.A, d.K.B, d.K.C, d.K.D))
    C = np.eye(5)                                       # state feedback: y = x_hat
    poles = np.linalg.eigvals(np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]]))
    rep = d.report()
    assert rep["closed_loop_stable"] is True
    assert rep["slowest_pole"] == pytest.approx(poles.real.max(), rel=1e-9, abs=1e-12)


def tustin_matches_at_the_prewarp(cont, disc, Ts, w):
    """A Tustin map prewarped at w is exact there: Kd(e^{j w Ts}) = K(j w)."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in disc)
    z = np.exp(1j * w * Ts)
    Kd = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D
    np.testing.assert_allclose(Kd, freq(cont, w), rtol=1e-8, atol=1e-10 * np.abs(freq(cont, w)).max())


@pytest.mark.parametrize("loop", ["full", "parked"])
@pytest.mark.parametrize("rate_hz", [1000.0, 400.0])
def test_discretized_blocks_are_tustin_at_the_sample_time(designs, parked, loop, rate_hz):
    """Ts = 1/rate_hz, and Ks and W1 (rebuilt from the Hanus form: A = Ah + Bh C,
    B = Bh D) equal their continuous blocks at the prewarp frequency."""
    d = designs[30.0] if loop == "full" else parked
    ctl = d.discretize(rate_hz)
    assert ctl.Ts == 1.0 / rate_hz
    tustin_matches_at_the_prewarp(d.ncf.Ks, ctl.Ks, ctl.Ts, d.crossover)
    Ah, Bh, C, D = ctl.W1h
    tustin_matches_at_the_prewarp(d.ncf.W1, (Ah + Bh @ C, Bh @ D, C, D), ctl.Ts, d.crossover)


def test_reported_stability_is_of_this_controller_not_a_scaled_one(designs):
    """The stability flag of a controller scaled to just inside its stability
    limit: a report of any other loop gain (2 K, the open loop) would differ."""
    from dataclasses import replace

    d = designs[30.0]
    A, B, C = (np.asarray(m) for m in (d.G.A, d.G.B, d.G.C))
    Ak, Bk, Ck, Dk = (np.asarray(m) for m in (d.K.A, d.K.B, d.K.C, d.K.D))

    def stable(a):          # u = a K y, positive feedback
        Acl = np.block([[A + a * B @ Dk @ C, a * B @ Ck], [Bk @ C, Ak]])
        return np.max(np.linalg.eigvals(Acl).real) < 0

    lo, hi = 1.0, 1.0
    while stable(hi):
        hi *= 1.5
    for _ in range(40):                        # the largest stable scaling, by bisection
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    a = 0.7 * lo                               # stable; 2a is beyond the limit
    assert stable(a) and not stable(2 * a)
    scaled = replace(d, ncf=replace(d.ncf, K=a * d.K), _report=None)
    assert scaled.report()["closed_loop_stable"] is True
    beyond = replace(d, ncf=replace(d.ncf, K=2 * a * d.K), _report=None)
    assert beyond.report()["closed_loop_stable"] is False


def rate_at_exactly_ten_times(wc):
    """A float rate r with 2 pi r == 10 wc exactly in floating point (searched
    among the neighbours of 10 wc / (2 pi)), or None."""
    r = 10.0 * wc / (2.0 * np.pi)
    for _ in range(64):
        if 2 * np.pi * r == 10 * wc:
            return r
        r = np.nextafter(r, np.inf if 2 * np.pi * r < 10 * wc else -np.inf)
    return None


@pytest.mark.parametrize("loop", ["full", "parked"])
def test_rate_of_exactly_ten_times_the_crossover_is_accepted(designs, parked, loop):
    """docs/guarantees.md: "at least 10x the crossover": the bound itself is allowed."""
    d = designs[30.0] if loop == "full" else parked
    r = rate_at_exactly_ten_times(d.crossover)
    if r is None:
        pytest.skip("no float rate hits 10 wc exactly for this crossover")
    assert d.discretize(r).Ts == 1.0 / r
