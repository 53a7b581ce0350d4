"""The world and the controller under AddressSanitizer and UndefinedBehaviorSanitizer,
on the paths the failure flight of tests/test_controller.py does not take.

tests/c/fly_raw.c flies raw struct images written here: the inner-loop-only
flight (rl_set_attitude_reference, failed from the start, the three-input
loop), a healthy flight with waypoints, sensor noise, latency and the
detector running, and a failure the onboard detector must find.  Any
out-of-bounds access or undefined behaviour aborts the run (non-zero exit).
"""
import shutil
import subprocess

import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.native import CSRC_DIR, generated_dir
from rotorloss.simulator import Simulator

GEN = generated_dir()
HARNESS = CSRC_DIR.parent.parent.parent / "tests" / "c" / "fly_raw.c"


@pytest.fixture(scope="module")
def fly_raw(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("asan") / "fly"
    proc = subprocess.run([cc, "-std=c99", "-g", "-O1", "-fsanitize=address,undefined",
                           "-fno-sanitize-recover=all", f"-I{GEN / 'onboard' / 'double'}", f"-I{GEN}",
                           f"-I{CSRC_DIR}", str(HARNESS), str(CSRC_DIR / "rotorloss.c"),
                           str(CSRC_DIR / "world.c"), str(CSRC_DIR / "world_plant.c"), str(GEN / "plant.c"),
                           str(GEN / "onboard" / "double" / "rl_laws.c"), "-o", str(exe), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0 and "asan" in proc.stderr.lower():
        pytest.skip("no sanitizer runtime: " + proc.stderr.splitlines()[0])
    assert proc.returncode == 0, proc.stderr
    return exe


def world_config(sim, n_samples, **fields):
    v = sim.true_vehicle
    W = sim._flight.structs["rl_world_config"]()
    W.params[:] = list(v.params)
    W.f_min, W.f_max, W.rate_limit, W.dt, W.steps_per_sample = v.f_min, v.f_max, v.rate_limit, 5e-4, 2
    W.n_samples, W.tilt_limit, W.window = n_samples, 1.2, 1.0
    for k, val in fields.items():
        if isinstance(val, (list, tuple)):
            getattr(W, k)[:len(val)] = list(val)
        else:
            setattr(W, k, val)
    return W


def run(fly_raw, tmp_path, sim, W):
    (tmp_path / "design.bin").write_bytes(bytes(sim.onboard.struct))
    (tmp_path / "world.bin").write_bytes(bytes(W))
    proc = subprocess.run([str(fly_raw), str(tmp_path / "design.bin"), str(tmp_path / "world.bin")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return tuple(int(v) for v in proc.stdout.split()[:3])


def test_inner_loop_only_flight(fly_raw, tmp_path):
    case = FailureCase(2)
    sim = Simulator(case, inner="full")
    sim.onboard.struct.det_enable = 0
    W = world_config(sim, 2000, fail_rotor=2, t_fail=0.0, t_report=0.0, report=1, attitude_only=1,
                     att_ref=[0.01, -0.01, case.r_bar], hold=[0.0, 0.0, 50.0], check_ground=0,
                     seed_thrusts=1)
    assert run(fly_raw, tmp_path, sim, W) == (2001, 0, 2)


def test_healthy_flight_with_waypoints_noise_and_latency(fly_raw, tmp_path):
    case = FailureCase(1)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 3000, fail_rotor=0, report=0, has_target=1, target=[0, 0, 2], hold=[0, 0, 2],
                     check_ground=1, n_waypoints=2, waypoint_t=[0.5, 1.5], waypoint=[1, 0, 2, 1, 1, 2.5],
                     noise_attitude=1e-3, noise_rate=2e-3, noise_position=1e-3, noise_velocity=1e-3,
                     latency_samples=3, seed=4, seed_thrusts=1, tau_motor=0.02)
    assert run(fly_raw, tmp_path, sim, W) == (3001, 0, 0)


@pytest.mark.parametrize("rotor", [2, 3])
def test_failure_found_by_the_onboard_detector(fly_raw, tmp_path, rotor):
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 3000, fail_rotor=rotor, t_fail=1.0, report=0, has_target=1, target=[0, 0, 2],
                     hold=[0, 0, 2], check_ground=1, seed_thrusts=1)
    assert run(fly_raw, tmp_path, sim, W) == (3001, 0, rotor)


def test_healthy_flight_with_a_ramp(fly_raw, tmp_path):
    case = FailureCase(4)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 2000, fail_rotor=0, report=0, has_target=1, target=[1, 0, 3], hold=[0, 0, 2],
                     check_ground=1, ramp_from=[0, 0, 2], ramp_rate=[0.5, 0, 0.5], ramp_until=1.5,
                     seed_thrusts=1)
    assert run(fly_raw, tmp_path, sim, W) == (2001, 0, 0)
