"""The lost axis as the pitch (OuterLoopDesign.pitch_frame, csrc/rotorloss.c).

A loss of rotor 2 or 4 is flown by the loops of rotor 1 or 3 in the frame
reflected across the line y = -x.  The expected values here come from rotation
matrices in numpy (the reflection M R M, its ZYX angles by arctan2/arcsin),
never from the controller's own trigonometric formulas.
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.outer_design import OuterLoopDesign
from rotorloss.scenarios import run_failure

M = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # (x, y, z) -> (-y, -x, z)
SWAP = [1, 0, 3, 2]                                                  # rotors 1 <-> 2, 3 <-> 4


def rot(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi) as a product of the three elementary rotations."""
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def zyx(R):
    """(phi, theta, psi) of R = Rz(psi) Ry(theta) Rx(phi)."""
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0]), np.arctan2(R[1, 0], R[0, 0])])


def reflected(meas):
    """The measurement a vehicle in the reflected frame would give: attitude M R M,
    body rates -M w (a pseudovector under an improper map), positions and
    velocities M x."""
    m = np.asarray(meas, dtype=float)
    out = np.empty(12)
    out[0:3] = zyx(M @ rot(*m[0:3]) @ M)
    out[3:6] = -M @ m[3:6]
    out[6:9] = M @ m[6:9]
    out[9:12] = M @ m[9:12]
    return out


def measurements(n):
    """A spinning, tilting, drifting sequence with attitudes well past small angles."""
    k = np.arange(n)[:, None]
    m = np.zeros((n, 12))
    m[:, 0:1], m[:, 1:2] = 0.3 * np.sin(0.05 * k), -0.25 * np.cos(0.04 * k)
    m[:, 2:3] = 0.4 + 0.02 * k                 # the yaw turns
    m[:, 3:4], m[:, 4:5] = 0.3 * np.cos(0.07 * k), 0.2 * np.sin(0.09 * k)
    m[:, 5:6] = 19.0 + 0.5 * np.sin(0.03 * k)
    m[:, 6:9] = np.hstack([0.01 * k, -0.02 * k, 2.0 + 0.003 * k])
    m[:, 9:12] = np.hstack([0.1 + 0 * k, -0.2 + 0 * k, 0.05 + 0 * k])
    return m


@pytest.mark.parametrize("rotor", [2, 4])
def test_a_loss_of_rotor_2_or_4_is_flown_as_the_reflected_loss_of_1_or_3(rotor):
    """Every command of the rotor-2 (4) controller equals, rotors exchanged, the
    command the rotor-1 (3) controller gives on the reflected measurements and
    set point, over 150 samples (15 outer-loop samples, the yaw turning, tilts
    up to 0.3 rad, off-target), to 1e-11 N."""
    d = build_design()
    assert d.struct.pitch_frame == 1
    target = np.array([1.0, -2.5, 4.0])
    a = OnboardController(d, position=(0, 0, 2), yaw=0.4)
    b = OnboardController(d, position=M @ np.array([0.0, 0.0, 2.0]), yaw=-0.4)
    a.set_target(target)
    b.set_target(M @ target)
    a.report_failure(rotor)
    b.report_failure(rotor - 1)
    assert a.state.law_rotor == rotor - 1 and b.state.law_rotor == rotor - 1
    worst = 0.0
    for m in measurements(150):
        ca, fa = a.step(m)
        cb, fb = b.step(reflected(m))
        assert ca == cb == 1
        assert fa[rotor - 1] == 0.0
        worst = max(worst, np.max(np.abs(fa - fb[SWAP])))
    assert worst < 1e-11
    # and the references, mapped back to the vehicle's angles: the reflection of b's
    ra, rb = a.references, b.references
    R = M @ rot(rb[0], rb[1], 0.0) @ M
    np.testing.assert_allclose(ra[:2], zyx(R)[:2], atol=1e-12)
    assert ra[2] == pytest.approx(-rb[2], abs=1e-12)


@pytest.mark.parametrize("rotor", [2, 4])
def test_without_the_pitch_frame_rotor_2_or_4_flies_its_own_law(rotor):
    """pitch_frame 0 (the fixed and legacy controllers): the failed rotor's own
    loops, whose commands on the same sequence are not the reflected rotor-1 ones."""
    d = build_design(outer=OuterLoopDesign.fixed())
    assert d.struct.pitch_frame == 0
    a = OnboardController(d, position=(0, 0, 2), yaw=0.4)
    b = OnboardController(d, position=M @ np.array([0.0, 0.0, 2.0]), yaw=-0.4)
    a.report_failure(rotor)
    b.report_failure(rotor - 1)
    assert a.state.law_rotor == rotor
    diff = 0.0
    for m in measurements(100):
        _, fa = a.step(m)
        _, fb = b.step(reflected(m))
        diff = max(diff, np.max(np.abs(fa - fb[SWAP])))
    assert diff > 1e-3


def test_attitude_only_flight_keeps_the_vehicles_own_law():
    """References given in the vehicle's angles (paper Sec. IV.A): no reflection."""
    d = build_design()
    c = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    c.set_attitude_reference((0.05, -0.02, 19.0))
    c.report_failure(2)
    assert c.state.law_rotor == 2
    c.step(measurements(1)[0])
    np.testing.assert_array_equal(c.references, [0.05, -0.02, 19.0])


@pytest.mark.parametrize("psi", [0.0, 0.9, 2.5, -2.0])
def test_reflected_outer_loop_gives_the_commanded_acceleration(psi):
    """The rotor-2 controller's outer loop works in the reflected frame: its own
    references (ctl.state.ref) and the reflected yaw psi' (numpy, from M R M)
    give back, through Eqs. 28d-e and 29b, the reflected Earth-frame
    acceleration M a, at a tilted attitude (psi' is then not simply -psi)."""
    case, law = FailureCase(2), FailureCase(1)
    v = case.vehicle
    d = build_design(v)
    D = d.struct
    D.kd_xy, D.pv_xy, D.ki_xy, D.kd_z, D.pv_z, D.ki_z = 1.0, 1.0, 0.0, 1.0, 1.0, 0.0
    D.v_max_xy = D.v_max_z = 0.0
    D.tilt_ref_max, D.spin_band, D.spin_slew = 1.0, 0.9, 0.0
    x = np.zeros(12)
    x[0], x[1], x[2], x[5], x[6:9] = 0.2, -0.3, psi, case.r_bar, (1.0, -2.0, 3.0)
    a = np.array([0.4, -0.7, 1.1])
    ctl = OnboardController(d, position=x[6:9], yaw=psi)
    ctl.set_target(x[6:9] + a)
    ctl.report_failure(2)
    assert ctl.step(x)[0] == 1
    phi_d, theta_d, r_d = ctl.state.ref[:3]
    psi_r = zyx(M @ rot(*x[0:3]) @ M)[2]
    ar, ut3 = M @ a, a[2] + v.g
    np.testing.assert_allclose([(theta_d * np.cos(psi_r) + phi_d * np.sin(psi_r)) * ut3,
                                (theta_d * np.sin(psi_r) - phi_d * np.cos(psi_r)) * ut3], ar[:2],
                               atol=1e-12)
    # the spin set point with the law's (rotor 1's) spin direction, Eq. 29b
    assert np.sign(r_d) == np.sign(law.r_bar) == -np.sign(case.r_bar)
    assert abs(r_d) == pytest.approx(ut3 * v.d * v.m / v.kr, rel=1e-12)


def _mirror_gap(outer):
    """Largest attitude (deg) and position (m) difference over a 60 s ideal-world
    failure flight between the rotor-2 flight and the reflection of the rotor-1 one."""
    logs = []
    for rotor in (1, 2):
        r, _ = run_failure(FailureCase(rotor), outer_design=outer)
        logs.append(r)
    a, b = logs
    gap_att = gap_pos = 0.0
    for k in range(0, len(a["t"]), 20):
        Ra = M @ rot(a["phi"][k], a["theta"][k], a["psi"][k]) @ M
        Rb = rot(b["phi"][k], b["theta"][k], b["psi"][k])
        c = np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)
        gap_att = max(gap_att, np.degrees(np.arccos(c)))
        pa = M @ np.array([a["x"][k], a["y"][k], a["z"][k]])
        gap_pos = max(gap_pos, np.linalg.norm(pa - np.array([b["x"][k], b["y"][k], b["z"][k]])))
    return gap_att, gap_pos


def test_the_rotor_2_flight_is_the_mirror_image_of_the_rotor_1_flight():
    """The plant is mirror-symmetric (the reflection maps rotor 1's loss onto
    rotor 2's, spins included): with the pitch frame the two ideal-world failure
    flights stay mirror images (0.026 deg, 10.2 mm measured over 18 m of
    excursion: the healthy law's own ZYX angles before the failure; 0.045 deg
    and 16.2 mm when the flight still moved four times through the lightest
    design, before its bound at 0.88); flown by their own laws they part by
    0.56 deg and 0.42 m (measured)."""
    att, pos = _mirror_gap(OuterLoopDesign())
    assert att < 0.04 and pos < 0.016
    att0, pos0 = _mirror_gap(OuterLoopDesign(pitch_frame=False))
    assert att0 > 0.5 and pos0 > 0.2


@pytest.fixture(scope="module")
def kernels(cc, tmp_path_factory):
    """tests/c/math_kernels.c: the float build's sin_cos and atan_ratio, compiled strictly."""
    import ctypes
    import subprocess
    from conftest import GCC_STRICT, REPO
    out = tmp_path_factory.mktemp("kernels") / "kernels.so"
    subprocess.run([cc, *GCC_STRICT, "-Wdouble-promotion", "-O2", "-fPIC", "-shared", "-DRL_FLOAT",
                    f"-I{REPO / 'runtime/rotorloss/csrc'}", f"-I{REPO / 'generated/onboard/float'}",
                    str(REPO / "tests/c/math_kernels.c"), str(REPO / "generated/onboard/float/rl_laws.c"),
                    "-o", str(out), "-lm"], check=True)
    lib = ctypes.CDLL(str(out))
    lib.rl_test_atan_ratio.restype = ctypes.c_float
    lib.rl_test_atan_ratio.argtypes = [ctypes.c_float, ctypes.c_float]
    lib.rl_test_sin_cos.argtypes = [ctypes.c_float, ctypes.POINTER(ctypes.c_float),
                                    ctypes.POINTER(ctypes.c_float)]
    return lib


def test_the_float_sine_and_cosine_are_within_their_bound(kernels):
    """sin_cos over [-4, 4] (wrapped yaws and tilts up to tilt_max_law), every
    quadrant and its edges, against numpy's double sine and cosine of the
    same float argument: within 2.5e-7 (two float ulps of 1)."""
    import ctypes
    xs = np.concatenate([np.linspace(-4.0, 4.0, 20001),
                         np.array([k * np.pi / 4 for k in range(-5, 6)])]).astype(np.float32)
    s, c = ctypes.c_float(), ctypes.c_float()
    worst = 0.0
    for x in xs:
        kernels.rl_test_sin_cos(float(x), ctypes.byref(s), ctypes.byref(c))
        xd = float(x)
        worst = max(worst, abs(s.value - np.sin(xd)), abs(c.value - np.cos(xd)))
    assert worst < 2.5e-7


def test_the_float_arctangent_is_within_its_bound(kernels):
    """atan_ratio(y, x), x > 0, for ratios from 1e-6 to 1e6 of either sign and
    across the reductions' edges (2 - sqrt 3, 1), against numpy's arctan2 of
    the same float arguments: within 2.5e-7."""
    t = np.concatenate([np.geomspace(1e-6, 1e6, 4001), [2 - np.sqrt(3), 1.0, 1 / (2 - np.sqrt(3))]])
    worst = 0.0
    for x in (1.0, 0.37, 2.5):
        for y in np.concatenate([t, -t]) * x:
            yf, xf = np.float32(y), np.float32(x)
            got = kernels.rl_test_atan_ratio(float(yf), float(xf))
            worst = max(worst, abs(got - np.arctan2(float(yf), float(xf))))
    assert worst < 2.5e-7


def test_the_reflected_tilt_is_guarded_like_the_measured_one():
    """Within the measured box |phi|, |theta| <= tilt_max_law (1.45 rad) the
    reflected phi' = atan2(sin theta, cos theta cos phi) reaches 1.556 rad; the
    law would fly near its singularity there.  rl_step refuses it
    (RL_ERR_SINGULAR, the last command) and moves nothing; a reflected tilt
    inside the limit flies."""
    d = build_design()
    c = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    c.report_failure(2)
    m = np.zeros(12)
    m[5], m[8] = 19.0, 2.0
    m[0] = m[1] = 1.45
    assert abs(zyx(M @ rot(1.45, 1.45, 0.0) @ M)[0]) > 1.5     # the reflected phi'
    before = (list(c.state.f_est), c.state.samples_ft, list(c.state.ks_x))
    code, f = c.step(m)
    assert code == -2
    assert (list(c.state.f_est), c.state.samples_ft, list(c.state.ks_x)) == before
    np.testing.assert_array_equal(f, list(c.state.f_cmd))
    assert f[1] == 0.0                              # the safe command leaves the stopped rotor at 0
    m[0], m[1] = 0.3, 0.2
    assert c.step(m)[0] == 1


def test_the_references_are_the_vehicles_right_after_the_hand_over():
    """Between the hand-over and the first fault-tolerant sample rl_references
    still gives the healthy law's references (here a 0.15 rad pitch toward
    the feedforward), not their reflection."""
    d = build_design()
    c = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    c.set_feedforward(accel=(9.81 * 0.15, 0.0, 0.0))
    m = np.zeros(12)
    m[8] = 2.0
    assert c.step(m)[0] == 0
    healthy = c.references
    assert healthy[1] == pytest.approx(0.15, abs=1e-12) and healthy[0] == pytest.approx(0.0, abs=1e-12)
    c.report_failure(2)
    np.testing.assert_allclose(c.references, healthy, atol=1e-15)


def test_an_attitude_reference_is_refused_once_the_reflected_loops_fly():
    """The loops' states live in the reflected frame after a rotor-2 hand-over:
    references in the vehicle's angles would switch the law mid-flight."""
    from rotorloss.controller import ControllerError
    d = build_design()
    c = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    c.report_failure(2)
    with pytest.raises(ControllerError, match="rl_set_attitude_reference"):
        c.set_attitude_reference((0.0, 0.0, 19.0))
    assert c.state.law_rotor == 1 and c.state.attitude_only == 0
    c3 = OnboardController(d, position=(0, 0, 2), yaw=0.0)
    c3.report_failure(3)                            # its own law: allowed
    c3.set_attitude_reference((0.0, 0.0, 19.0))


def test_the_float_build_flies_the_reflection_to_its_own_precision():
    """The float controller: rotor 2 against rotor 1 on the reflected
    measurements (both rounded to float), to 1e-5 N over 150 samples."""
    d = build_design(precision="float")
    a = OnboardController(d, position=(0, 0, 2), yaw=0.4)
    b = OnboardController(d, position=(0, 0, 2), yaw=-0.4)
    a.report_failure(2)
    b.report_failure(1)
    worst = 0.0
    for m in measurements(150):
        mf = m.astype(np.float32).astype(float)
        _, fa = a.step(mf)
        _, fb = b.step(reflected(mf).astype(np.float32).astype(float))
        worst = max(worst, np.max(np.abs(fa - fb[SWAP])))
    assert 0.0 < worst < 1e-5


@pytest.mark.parametrize("precision", ["double", "float"])
def test_every_non_finite_measurement_is_refused(precision):
    """NaN, +inf and -inf at each of the 12 measurement slots, healthy and
    fault tolerant: RL_ERR_NONFINITE and the last command."""
    d = build_design(precision=precision)
    for failed in (None, 2):
        c = OnboardController(d, position=(0, 0, 2), yaw=0.0)
        if failed:
            c.report_failure(failed)
        good = np.zeros(12)
        good[8], good[5] = 2.0, (19.0 if failed else 0.0)
        _, last = c.step(good)
        for i in range(12):
            for bad in (np.nan, np.inf, -np.inf):
                m = good.copy()
                m[i] = bad
                code, f = c.step(m)
                assert code == -1, (failed, i, bad)
                np.testing.assert_array_equal(f, last)


def test_the_actuator_models_preconditions_are_checked():
    """rl_init_design refuses a motor model its actuator model cannot keep
    within [f_min, f_max]: motor_lag outside (0, 1], f_min > f_max, a negative
    rate limit; and tilt limits the reflected frame's arctangents cannot take:
    the law's limit at or beyond 1.5 rad, a set-point limit at or beyond the law's."""
    from rotorloss.controller import ControllerError
    for field, value in (("motor_lag", 0.0), ("motor_lag", 1.5), ("f_min", 10.0), ("rate_limit", -1.0),
                         ("tilt_max_law", 1.55), ("tilt_ref_max", 1.45), ("tilt_ref_max_healthy", 1.5)):
        d = build_design()
        setattr(d.struct, field, value)
        with pytest.raises(ControllerError, match="rl_init_design"):
            OnboardController(d, position=(0, 0, 2), yaw=0.0)
