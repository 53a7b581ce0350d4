"""The onboard controller (csrc/rotorloss.c) apart from the world (csrc/world.c).

What the split must guarantee: the controller compiles strictly in both
precisions and knows nothing of the plant; its commands depend only on its
design and the measurements it is handed (replayed call by call, they are
reproduced exactly); its public API refuses what it must; a true vehicle
that differs from the design changes the flight but not the controller.
"""
import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.native import CSRC_DIR, generated_dir
from rotorloss.simulator import Simulator
from rotorloss.vehicle import Vehicle
from sanitized_world import fly, world_config

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wno-unused-parameter"]
GEN = generated_dir()


def _cc():
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    return cc


@pytest.mark.parametrize("vector", [False, True], ids=["plain", "vector"])
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("source", ["rotorloss.c", "world.c", "world_plant.c"])
def test_controller_and_world_compile_strictly(tmp_path, precision, source, vector):
    """Strictly, and with the flight library's vector flags (the lanes' vector code)."""
    from rotorloss.native import VECTOR_FLAGS, vector_build_supported
    if vector and not vector_build_supported(_cc()):
        pytest.skip("no AVX2 here: the flight library is built without the vector flags")
    flags = STRICT + (["-DRL_FLOAT", "-Wdouble-promotion"] if precision == "float" else [])
    flags += list(VECTOR_FLAGS) if vector else []
    if source != "rotorloss.c" and precision == "float":
        flags.remove("-Wdouble-promotion")  # the world integrates in double by design
    subprocess.run([_cc(), *flags, f"-I{GEN / 'onboard' / precision}", f"-I{GEN}", f"-I{CSRC_DIR}",
                    "-c", str(CSRC_DIR / source), "-o", str(tmp_path / "o.o")],
                   check=True, capture_output=True, text=True)


def test_the_controller_source_knows_no_plant():
    """The onboard module includes only its own header and the generated laws."""
    text = (CSRC_DIR / "rotorloss.c").read_text() + (CSRC_DIR / "rotorloss.h").read_text()
    includes = {line.split()[1] for line in text.splitlines() if line.startswith("#include")}
    assert includes == {"<math.h>", "<string.h>", '"rotorloss.h"', '"rl_laws_api.h"'}
    assert "plant" not in text.replace("plant's", "").replace("the plant", "")


@pytest.mark.parametrize("mass", [0.52, 0.45], ids=["heavier", "lighter"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_commands_depend_only_on_design_and_measurements(precision, mass):
    """Replay a failure flight's measurements (noisy, with motor lag and a
    different true vehicle; the onboard detector decides the hand-over) into a
    fresh controller built from the design alone, one rl_step at a time:
    every thrust command and mode the world logged is reproduced bit for
    bit."""
    case = FailureCase(3)
    # (a lighter vehicle's hand-over starts the hover trim from the weight the
    # controller measured while healthy: a thrust model seeded from the true
    # vehicle would show there)
    true = Vehicle.paper(m=mass, kr=6.2e-3, name="true")
    sim = sc.outer_simulator(case, precision=precision, true_vehicle=true,
                             world={"tau_motor": 0.02, "noise_attitude": 1e-3, "noise_rate": 5e-3,
                                    "noise_position": 5e-3, "noise_velocity": 5e-3,
                                    "gyro_bias": 0.005, "latency_samples": 1, "seed": 11})
    r, _ = sc.run_failure(case, duration=4.0, fail_at=1.0, detect_delay=None, sim=sim,
                          measurements=True)
    assert r.summary["declared_rotor"] == 3
    assert r.status == "ok" and r.measurements.shape == (r.log.shape[0], 12)
    x0 = sc.failure_initial_state()
    ctl = OnboardController(sim.onboard, position=x0[6:9], yaw=x0[2])
    ctl.set_target(sc.FAILURE_TARGET)
    # (nothing of the true vehicle: not even its hover thrust, which the
    # world's motors start at; the controller starts at its design's)
    t, cmds = r.t, np.c_[r["f1_cmd"], r["f2_cmd"], r["f3_cmd"], r["f4_cmd"]]
    for k in range(len(t)):
        mode, f = ctl.step(r.measurements[k])
        assert mode == r["mode"][k]
        np.testing.assert_array_equal(f, cmds[k])
    # and the measurements are not the states: noise, bias and latency were applied
    states = r.log[:, 1:13]
    assert np.abs(r.measurements[1:, 3] - states[:-1, 3]).max() > 1e-3


@pytest.mark.parametrize("f_max", [5.0, 2.3])
def test_an_outer_flight_s_controller_starts_from_its_design_alone(f_max):
    """An outer flight (fault tolerant from the start) seeds the controller's
    thrust model with the design's allocation, as it is: a true vehicle
    whose f_max lies below it (2.3 N against 2.4525 N) changes the motors'
    start, not the controller's (the seed was clipped to the true f_max)."""
    case = FailureCase(1)
    true = Vehicle.paper(f_max=f_max, m=0.45, name="true")
    sim = sc.outer_simulator(case, true_vehicle=true, world={"noise_position": 1e-3, "seed": 3})
    x0 = sc.inner_initial_state(case)
    r = sim.run(3.0, x0=x0, outer={"target": tuple(sc.OUTER_TARGET)}, measurements=True)
    ctl = OnboardController(sim.onboard, position=x0[6:9], yaw=x0[2])
    ctl.set_target(sc.OUTER_TARGET)
    ctl.report_failure(case.rotor)
    ctl.set_thrust_estimate(case.allocation(case.u_eq))   # the design's own, unclipped
    cmds = np.c_[r["f1_cmd"], r["f2_cmd"], r["f3_cmd"], r["f4_cmd"]]
    for k in range(len(r.t)):
        mode, f = ctl.step(r.measurements[k])
        np.testing.assert_array_equal(f, cmds[k], err_msg=f"sample {k}")


def test_true_vehicle_changes_the_flight_not_the_controller():
    case = FailureCase(2)
    heavy = Vehicle.paper(m=0.55, name="heavy")
    a = sc.outer_simulator(case)
    b = sc.outer_simulator(case, true_vehicle=heavy)
    assert bytes(a.onboard.struct) == bytes(b.onboard.struct)
    ra, _ = sc.run_failure(case, duration=5.0, sim=a)
    rb, _ = sc.run_failure(case, duration=5.0, sim=b)
    assert rb.settings["true_vehicle"] == "heavy" and rb.settings["design_vehicle"] == "paper"
    assert np.abs(ra["z"] - rb["z"]).max() > 1e-3
    # the controller believes 0.5 kg: the heavier plant sags below the design's hover
    hover = rb.t < 1.9
    assert rb["z"][hover].min() < ra["z"][hover].min() - 1e-3


def _fresh(design, rotor=None):
    ctl = OnboardController(design, position=(0, 0, 2), yaw=0.0)
    if rotor:
        ctl.report_failure(rotor)
    return ctl


def test_api_refuses_what_it_must():
    d = build_design()
    ctl = _fresh(d)
    hover = np.zeros(12)
    hover[8] = 2.0
    code, f = ctl.step(hover)
    assert code == 0 and np.all(f >= d.vehicle.f_min) and np.all(f <= d.vehicle.f_max)
    # a non-finite measurement: error code and the last (finite) command again
    bad = hover.copy()
    bad[4] = np.nan
    code2, f2 = ctl.step(bad)
    assert code2 == -1 and np.array_equal(f2, f)
    bad[4] = np.inf
    assert ctl.step(bad)[0] == -1
    # near the singular attitude of the law: flagged, not 1e16
    tilted = hover.copy()
    tilted[0] = 1.5
    code3, f3 = ctl.step(tilted)
    assert code3 == -2 and np.array_equal(f3, f)
    # rotor indices
    lib = ctl._lib
    for rotor in (0, 5, -1):
        assert lib.rl_report_failure(ctypes.byref(ctl.state), ctypes.c_int(rotor)) == -3
    assert ctl.report_failure(4) == 0
    assert lib.rl_report_failure(ctypes.byref(ctl.state), ctypes.c_int(2)) == -3  # no second rotor
    assert ctl.report_failure(4) == 0                                              # idempotent
    code4, f4 = ctl.step(hover)
    assert code4 == 1 and f4[3] == 0.0 and np.all(f4 >= 0.0) and np.all(f4 <= d.vehicle.f_max)
    # a NaN target is refused and leaves the set point alone
    assert lib.rl_set_target(ctypes.byref(ctl.state), (ctl._real * 3)(np.nan, 0, 0)) == -1
    assert list(ctl.state.hold) == [0.0, 0.0, 2.0]


def test_anti_windup_uses_the_controllers_actuator_model():
    """The Hanus update reads only the controller's f_est, which follows its
    own commands through its own rate limit: after one fault-tolerant step
    from a seeded estimate, f_est moved toward the command by at most
    rate_limit * Ts, whatever the vehicle did."""
    d = build_design()
    ctl = _fresh(d)
    ctl.set_thrust_estimate([1.0, 1.0, 1.0, 1.0])
    ctl.report_failure(2)
    x = np.zeros(12)
    x[5], x[8] = FailureCase(2).r_bar, 2.0
    _code, f = ctl.step(x)
    est = np.array(ctl.state.f_est[:])
    step = d.vehicle.rate_limit / d.rate_hz
    expect = np.clip(1.0 + np.clip(f - 1.0, -step, step), d.vehicle.f_min, d.vehicle.f_max)
    expect[1] = 0.0
    np.testing.assert_allclose(est, expect, rtol=0, atol=1e-15)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_float_controller_flies_outer_and_failure(rotor):
    """The same flights with the float build meet the same criteria."""
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case, precision="float")
    r, _ = sc.run_outer(case, sim=sim)
    s = sc.summarize_flight(r)
    assert r.status == "ok" and s["max_position_error_last_10s_m"] < 0.05
    assert s["max_speed_last_10s_mps"] < 0.05
    r2, _ = sc.run_failure(case, sim=sim)
    s2 = sc.summarize_flight(r2)
    assert r2.status == "ok" and s2["final_position_error_m"] < 0.1


def test_float_and_double_controllers_agree_closely():
    case = FailureCase(2)
    rd, _ = sc.run_failure(case, duration=10.0, sim=sc.outer_simulator(case))
    rf, _ = sc.run_failure(case, duration=10.0, sim=sc.outer_simulator(case, precision="float"))
    pos = lambda r: np.c_[r["x"], r["y"], r["z"]]
    assert np.abs(pos(rd) - pos(rf)).max() < 1e-2   # measured ~1e-4 m


def test_sanitized_flight(fly_raw, tmp_path):
    """The world and the controller built with -fsanitize=address,undefined and
    flown once (healthy, failure, hand-over) from raw structs written by Python."""
    case = FailureCase(1)
    sim = sc.outer_simulator(case)
    W = world_config(sim, 3000, check_ground=1, fail_rotor=1, t_fail=1.0, report=1, t_report=1.05,
                     hold=[0, 0, 2], has_target=1, target=[0, 0, 2], noise_attitude=1e-3,
                     noise_rate=1e-3, latency_samples=2, seed=3, seed_thrusts=1)
    assert fly(fly_raw, tmp_path, sim, W) == (3001, 0, 1)


def test_python_law_refuses_bad_shapes_and_the_singular_attitude():
    case = FailureCase(2)
    xh = np.array([0.1, -0.05, 0.0, 0.0, 0.0])
    u = case.robust_linearizing_law(xh, [0.1, 0.0, 0.0])
    assert u.shape == (3,)
    with pytest.raises(ValueError, match="vector of 3"):
        case.robust_linearizing_law(xh, np.zeros((3, 1)))
    with pytest.raises(ValueError, match="finite"):
        case.robust_linearizing_law(xh, [np.nan, 0, 0])
    with pytest.raises(ValueError, match="singularity"):
        case.robust_linearizing_law([np.pi / 2, 0, 0, 0, 0], [0, 0, 0])


def test_inner_state_takes_the_right_states_by_name():
    """x_hat = (phi, theta, p, q, r - r_bar), picked by name from the world's state order."""
    from rotorloss.simulator import STATE_NAMES
    case = FailureCase(3)
    x = np.arange(1.0, 13.0) * 0.1
    named = dict(zip(STATE_NAMES, x))
    expect = [named["phi"], named["theta"], named["p"], named["q"], named["r"] - case.r_bar]
    np.testing.assert_array_equal(case.inner_state(x), expect)
