"""The fault-tolerant tilt set points' washout in the spinning frame
(OuterLoopDesign.ref_washout; docs/robustness.md, "A washout in the spinning
frame").

* A set point that stays fixed in the spinning (yawed) frame decays as the
  continuous high-pass y = u exp(-w t) does, discretized by backward Euler:
  (1 + w h)^-n after n outer samples (h = 10 ms).
* A set point fixed on Earth turns in that frame at the spin and passes
  with the gain and the phase of the discrete high-pass k (1 - 1/z) /
  (1 - k/z) at z = exp(-j r h), k = 1 / (1 + w h) (its frequency response,
  evaluated here, plus the start's transient k^n; the controller runs its
  recursion in time).
* Off (0), the set point is held; a corner that is not a number of rad/s
  in [0, pi / h) is refused by the Python design, a bad corner or gain by
  rl_init_design.

The flights are the controller alone, fed by hand: 2 m beside the target
(outside the horizontal integrators' 1 m zone) at its altitude, at rest,
so that the position loop's command (u~1, u~2) / u~3 is constant in the
frame the error is measured in.
"""
import math

import numpy as np
import pytest

from rotorloss.controller import ControllerError, OnboardController
from rotorloss.design import build_design
from rotorloss.outer_design import OuterLoopDesign

H = 0.01            # the outer loop's period (s) at the default 1 kHz
OFFSET = 2.0        # m beside the target, along x (outside the integrators' zone)


def _meas(psi, r=0.0):
    m = np.zeros(12)
    m[2], m[5] = psi, r
    m[6], m[8] = OFFSET, 2.0
    return m


def _tilt_refs(outer, psi_of_t, seconds, r=0.0):
    """(t, phi_d + j theta_d) at every outer sample after a rotor-1 hand-over."""
    d = build_design(outer=outer)
    assert d.struct.outer_every == 10
    ctl = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    ctl.report_failure(1)
    out = []
    for k in range(int(round(seconds * 1000))):
        t = k * 1e-3
        ctl.step(_meas(psi_of_t(t), r))
        if k % 10 == 0:
            ref = ctl.references
            out.append((t, ref[0] + 1j * ref[1]))
    t, z = np.array(out).T
    return t.real, z


def _command():
    """The position loop's tilt command for the 2 m error with psi = 0: the
    x error maps onto theta_d = kp_xy e / g (Eq. 31), kp_xy = 3 w_xy^2."""
    w = OuterLoopDesign().w_xy
    return -3 * w ** 2 * OFFSET / 9.81


def test_a_set_point_fixed_in_the_spinning_frame_decays_as_the_high_pass():
    w = OuterLoopDesign().ref_washout
    assert w == 0.1
    t, z = _tilt_refs(OuterLoopDesign(), lambda t: 0.0, 12.0)
    u = _command()
    assert z[0] == pytest.approx(1j * u, rel=1e-9)        # no step at the hand-over
    n = np.arange(len(t))
    # the backward-Euler recursion, and the continuous decay it approximates
    np.testing.assert_allclose(z.imag, u * (1.0 + w * H) ** -n, rtol=1e-9, atol=0)
    np.testing.assert_allclose(z.imag, u * np.exp(-w * t), rtol=1e-3, atol=0)
    assert np.all(np.abs(z.real) < 1e-12)
    assert abs(z[-1]) < 0.31 * abs(u)                      # exp(-1.2) = 0.30


def test_an_earth_fixed_set_point_turning_with_the_spin_passes():
    """The hover spin of the paper's vehicle (1.96 rad/s): the error fixed on
    Earth turns at -r in the yawed frame; after the washout's transient the
    set point's amplitude and phase are the discrete high-pass's at r."""
    w, r = OuterLoopDesign().ref_washout, -1.96
    t, z = _tilt_refs(OuterLoopDesign(), lambda t: r * t, 60.0, r=r)
    _, z0 = _tilt_refs(OuterLoopDesign(ref_washout=0.0), lambda t: r * t, 60.0, r=r)
    k = 1.0 / (1.0 + w * H)
    q = np.exp(-1j * r * H)    # one outer sample's turn of the yawed frame, as seen in it
    gain = k * (1 - 1 / q) / (1 - k / q)
    # the forced response, and the start's (no step: y_0 = u_0) decaying as k^n
    n = np.arange(len(t))
    expected = gain * z0 + (z0[0] - gain * z0[0]) * k ** n
    np.testing.assert_allclose(z, expected, rtol=1e-6, atol=1e-12)
    late = t > 40.0            # 4 corner time constants after the hand-over
    assert np.abs(z[late] - gain * z0[late]).max() < 2e-3 * abs(_command())
    assert abs(gain) == pytest.approx(abs(r) / math.hypot(r, w), rel=1e-3)   # 0.9987 passes
    assert abs(z0[late]).min() == pytest.approx(abs(_command()), rel=1e-9)


def test_off_the_set_point_is_held():
    t, z = _tilt_refs(OuterLoopDesign(ref_washout=0.0), lambda t: 0.0, 5.0)
    np.testing.assert_allclose(z.imag, _command(), rtol=1e-12)


def test_the_paper_designs_have_no_washout():
    assert OuterLoopDesign.fixed().ref_washout == 0.0
    assert OuterLoopDesign.legacy().ref_washout == 0.0


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True, "0.1", None, 1e50,
                                 math.pi / H])
def test_a_bad_corner_is_refused(bad):
    """A one-line ValueError naming the option: not a number, negative, or at
    or above the outer loop's Nyquist rate (pi / 10 ms; 1e50 would make the
    gain underflow in the float build)."""
    with pytest.raises(ValueError, match="ref_washout") as e:
        build_design(outer=OuterLoopDesign(ref_washout=bad))
    assert "\n" not in str(e.value)


def test_the_nyquist_rate_is_the_flown_outer_loop_s():
    """At 50 Hz the outer loop runs every sample (h = 20 ms): a corner just
    below pi / 10 ms is above that loop's Nyquist rate and refused."""
    with pytest.raises(ValueError, match="ref_washout"):
        build_design(rate_hz=50.0, outer=OuterLoopDesign(ref_washout=0.999 * math.pi / H))
    d = build_design(rate_hz=50.0, outer=OuterLoopDesign(ref_washout=0.999 * math.pi / 0.02))
    assert d.struct.outer_every == 1


def test_numpy_numbers_are_corners_too():
    assert build_design(outer=OuterLoopDesign(ref_washout=np.float32(0.1))).struct.wash_k == \
        pytest.approx(1.0 / (1.0 + 0.1 * H), rel=1e-7)
    assert build_design(outer=OuterLoopDesign(ref_washout=np.int64(0))).struct.ref_washout == 0.0


def test_a_corner_just_below_the_nyquist_rate_is_accepted():
    d = build_design(outer=OuterLoopDesign(ref_washout=0.999 * math.pi / H), precision="float")
    assert d.struct.wash_k == pytest.approx(1.0 / (1.0 + 0.999 * math.pi), rel=1e-6)
    OnboardController(d, position=(0, 0, 2), yaw=0.0)


@pytest.mark.parametrize("field, value", [("wash_k", 0.0), ("wash_k", 1.5), ("wash_k", float("nan")),
                                          ("ref_washout", -1.0), ("ref_washout", float("nan"))])
def test_init_refuses_a_bad_washout(field, value):
    d = build_design()
    setattr(d.struct, field, value)
    with pytest.raises(ControllerError):
        OnboardController(d, position=(0, 0, 2), yaw=0.0)
