"""How the onboard controller computes, checked against what it must equal.

* The loop-shaping controller Ks is flown in a sparse real-modal realization
  (design.modal_form, design.rounding_zeros, csrc sparse_rows): it must be the
  same transfer function as the Glover-McFarlane design it came from, and its
  sparse rows must hold the same matrix.
* The yaw that reaches sin/cos and the healthy yaw loop is taken modulo whole
  turns: whole turns of measured yaw change nothing, the yaw error goes the
  short way round, and a yaw beyond RL_YAW_MAX is refused.
* A detection hands over after the declaring call: that call flies the
  healthy law, the next the fault-tolerant one.
"""
import numpy as np
import pytest

from rotorloss import design as dz
from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.design import discretized_inner_loop
from rotorloss.vehicle import Vehicle
from struct_blocks import struct_block


def _freq_response(A, B, C, D, Ts, w):
    n = A.shape[0]
    return np.array([D + C @ np.linalg.solve(z * np.eye(n) - A, B) for z in np.exp(1j * w * Ts)])


def _dense_from_struct(I, prefix, n, n_in, n_out, block=0):
    """The dense (A, B, C, D) that the compressed rows of the C struct hold."""
    M = struct_block(I, prefix, block, n, n_in, n_out)
    return M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:]


# the default schedule: designs at these hover-spin ratios, the design vehicle with k_r / rho
SCHEDULE = (0.85, 1.0, 1.15, 1.3, 1.45, 1.6)
# the blades' moment designed at these multiples of the model's, one per design
# (docs/robustness.md: the lightest at 1.5, the others at 1.3)
GYRO_SCALES = (1.5, 1.3, 1.3, 1.3, 1.3, 1.3)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
@pytest.mark.parametrize("k", [0, 1, 2, 5])
def test_flown_ks_is_the_designed_transfer_function(rotor, k):
    """The struct's sparse Ks of scheduled design k (read back from the C
    layout) against the dense Ks designed on the paper's vehicle with
    k_r / rho_k and the propellers' gyroscopic moment (python-control's
    discretization, W2 folded in as the controller does): the same frequency
    response to 1e-9 of its largest gain, and far fewer entries than the
    dense 6 x 6 + 6 x 5 + 2 x 6 + 2 x 5."""
    v = Vehicle.paper()
    d = build_design(v)
    assert d.struct.nsched == len(SCHEDULE) and d.struct.sched_home == 1
    I = d.struct.inner[rotor - 1]
    vk = Vehicle.paper(kr=0.006 / SCHEDULE[k])
    _case, _d, ctl = discretized_inner_loop(vk, rotor, "parked", None, 1000.0, (("gyro_scale", GYRO_SCALES[k]), ("gyroscopic", True)))
    KA, KB, KC, KD = (np.atleast_2d(M) for M in ctl.Ks)
    W2 = ctl.W2[3]
    KB, KD = KB @ W2, KD @ W2                      # the static W2 folded in (z = y - ref)
    A, B, C, D = _dense_from_struct(I, "ks", I.nks, I.ny, I.nw, block=k)
    w = np.logspace(-3, np.log10(np.pi * 1000.0), 200)
    H0 = _freq_response(KA, KB, KC, KD, 1e-3, w)
    H1 = _freq_response(A, B, C, D, 1e-3, w)
    assert np.abs(H1 - H0).max() <= 1e-9 * np.abs(H0).max()
    # the design it flies about: r_bar = m g d / k_r of that vehicle (Eq. 22a)
    assert abs(I.sched_r_bar[k]) == pytest.approx(0.5 * 9.81 * 0.0024 / vk.kr, rel=1e-12)
    nrow = I.nks + I.nw + 1
    nnz = I.ks_row[(k + 1) * nrow - 1] - I.ks_row[k * nrow]
    assert nnz == np.count_nonzero(np.c_[np.r_[A, C], np.r_[B, D]])
    assert nnz <= 0.5 * KA.size + KB.size + KC.size + KD.size  # modal A: at most 2n entries
    # A is block diagonal with 1x1 and 2x2 blocks
    off = np.abs(A) * (np.abs(np.subtract.outer(np.arange(I.nks), np.arange(I.nks))) > 1)
    assert not off.any()


def test_modal_form_keeps_an_ill_conditioned_realization_and_checks_its_response():
    """A Jordan-like block (nearly repeated eigenvalue): the eigenvector basis
    is ill-conditioned, and the realization is kept as it came."""
    A = np.array([[0.9, 1.0], [1e-14, 0.9]])
    B, C, D = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    Am, Bm, Cm, Dm = dz.modal_form(A, B, C, D, 1e-3)
    assert np.array_equal(Am, A) and np.array_equal(Bm, B)
    # a well-conditioned complex pair becomes [[s, w], [-w, s]]
    A2 = np.array([[0.99, 0.02], [-0.05, 0.98]])
    Am2, Bm2, Cm2, _ = dz.modal_form(A2, B, C, D, 1e-3)
    lam = np.linalg.eigvals(A2)
    assert Am2[0, 0] == pytest.approx(lam.real[0]) and Am2[1, 1] == pytest.approx(lam.real[0])
    assert Am2[0, 1] == pytest.approx(-Am2[1, 0]) and abs(Am2[0, 1]) == pytest.approx(abs(lam.imag[0]))
    w = np.logspace(-2, 3, 50)
    assert np.allclose(_freq_response(Am2, Bm2, Cm2, D, 1e-3, w),
                       _freq_response(A2, B, C, D, 1e-3, w), rtol=1e-10, atol=1e-12)


def test_rounding_zeros_keeps_a_genuine_entry():
    A = np.array([[0.5, 0.0], [0.0, 0.9]])
    B = np.array([[1.0], [1e-13]])       # tiny, but its state has a slow pole and a big C
    C = np.array([[1.0, 1e12]])
    out = dz.rounding_zeros(A, B, C, np.zeros((1, 1)), 1e-3)
    assert out[1][1, 0] == 1e-13         # kept: dropping it would change the response
    B2 = np.array([[1.0], [1e-17]])      # residue: 1e-16 of the gain, below rounding
    C2 = np.array([[1.0, 1.0]])
    out2 = dz.rounding_zeros(A, B2, C2, np.zeros((1, 1)), 1e-3)
    assert out2[1][1, 0] == 0.0


def _hover(z=2.0, psi=0.0):
    m = np.zeros(12)
    m[8], m[2] = z, psi
    return m


@pytest.mark.parametrize("precision", ["double", "float"])
def test_whole_turns_of_measured_yaw_change_nothing(precision):
    """The same failure-mode samples, with the measured yaw shifted by 100
    whole turns: the same commands (float: to its rounding of the shifted yaw)."""
    d = build_design(precision=precision)
    rng = np.random.default_rng(3)
    a = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    b = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    for c in (a, b):
        c.report_failure(2)
    worst = 0.0
    for k in range(400):
        m = _hover(psi=0.3 + 0.02 * k)
        m[[0, 1, 3, 4, 5]] += rng.normal(0, [0.02, 0.02, 0.1, 0.1, 0.1])
        m[5] += -20.0
        fa = a.step(m)[1]
        m2 = m.copy()
        m2[2] += 200.0 * np.pi
        fb = b.step(m2)[1]
        worst = max(worst, np.abs(fa - fb).max() / np.abs(fa).max())
    assert worst <= (1e-12 if precision == "double" else 1e-3)


def test_healthy_yaw_error_goes_the_short_way_round():
    """Holding yaw pi - 0.01 and measuring -pi + 0.01 is a 0.02 rad error, not
    2 pi - 0.02: the yaw torque is that of +0.02 rad."""
    d = build_design()
    near = OnboardController(d, position=(0, 0, 2), yaw=np.pi - 0.01)
    ref = OnboardController(d, position=(0, 0, 2), yaw=-0.01)
    f_near = near.step(_hover(psi=-np.pi + 0.01))[1]
    f_ref = ref.step(_hover(psi=0.01))[1]
    # yaw torque d (f1 - f2 + f3 - f4): the same small correction
    tau = lambda f: f[0] - f[1] + f[2] - f[3]
    assert tau(f_near) == pytest.approx(tau(f_ref), rel=1e-6, abs=1e-12)
    assert tau(f_ref) < 0.0  # yaw 0.02 rad past the hold: turned back, the short way


def test_a_yaw_beyond_its_range_is_refused():
    d = build_design()
    ctl = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    code, f = ctl.step(_hover())
    assert code == 0
    code2, f2 = ctl.step(_hover(psi=1.0e9))
    assert code2 == -1 and np.array_equal(f2, f)
    assert ctl.step(_hover(psi=0.999e9))[0] == 0


def test_the_declaring_call_flies_the_healthy_law():
    """Feed the rates of a stopped rotor 2 until the detector declares: the
    declaring call returns the healthy mode with the healthy law's command
    (rotor 2 not zeroed), the controller is already fault tolerant, and the
    next call flies the fault-tolerant loop."""
    d = build_design()
    ctl = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    ctl.set_thrust_estimate(np.full(4, d.vehicle.m * d.vehicle.g / 4))
    # rotor 2 (at -y) stopped: roll acceleration +l f / Ixx
    pdot = d.vehicle.l * d.vehicle.m * d.vehicle.g / 4 / d.vehicle.Ixx
    Ts = 1.0 / d.rate_hz
    for k in range(200):
        m = _hover()
        if k >= 20:
            m[3] = pdot * (k - 19) * Ts
            m[0] = 0.5 * pdot * ((k - 19) * Ts) ** 2
        mode, f = ctl.step(m)
        if ctl.state.mode == 1:
            break
    else:
        pytest.fail("the detector never declared")
    assert mode == 0 and ctl.state.failed == 2 and f[1] > 0.0
    mode2, f2 = ctl.step(m)
    assert mode2 == 1 and f2[1] == 0.0
