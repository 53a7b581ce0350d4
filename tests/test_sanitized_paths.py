"""The world and the controller under AddressSanitizer and UndefinedBehaviorSanitizer,
on the paths the failure flight of tests/test_controller.py does not take,
and the lanes that fly several flights side by side.

tests/c/fly_raw.c flies raw struct images written here: the inner-loop-only
flight (rl_set_attitude_reference, failed from the start, the three-input
loop), a healthy flight with waypoints, sensor noise, latency and the
detector running, and a failure the onboard detector must find.  Any
out-of-bounds access or undefined behaviour aborts the run (non-zero exit).
"""
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.simulator import Simulator
from sanitized_world import fly, world_config


def test_inner_loop_only_flight(fly_raw, tmp_path):
    case = FailureCase(2)
    sim = Simulator(case, inner="full")
    sim.onboard.struct.det_enable = 0
    W = world_config(sim, 2000, fail_rotor=2, t_fail=0.0, t_report=0.0, report=1, attitude_only=1,
                     att_ref=[0.01, -0.01, case.r_bar], hold=[0.0, 0.0, 50.0], check_ground=0,
                     seed_thrusts=1)
    assert fly(fly_raw, tmp_path, sim, W) == (2001, 0, 2)


def test_healthy_flight_with_waypoints_noise_and_latency(fly_raw, tmp_path):
    case = FailureCase(1)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 3000, fail_rotor=0, report=0, has_target=1, target=[0, 0, 2], hold=[0, 0, 2],
                     check_ground=1, n_waypoints=2, waypoint_t=[0.5, 1.5], waypoint=[1, 0, 2, 1, 1, 2.5],
                     noise_attitude=1e-3, noise_rate=2e-3, noise_position=1e-3, noise_velocity=1e-3,
                     latency_samples=3, seed=4, seed_thrusts=1, tau_motor=0.02)
    assert fly(fly_raw, tmp_path, sim, W) == (3001, 0, 0)


@pytest.mark.parametrize("rotor", [2, 3])
def test_failure_found_by_the_onboard_detector(fly_raw, tmp_path, rotor):
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 3000, fail_rotor=rotor, t_fail=1.0, report=0, has_target=1, target=[0, 0, 2],
                     hold=[0, 0, 2], check_ground=1, seed_thrusts=1)
    assert fly(fly_raw, tmp_path, sim, W) == (3001, 0, rotor)


def test_healthy_flight_with_a_ramp(fly_raw, tmp_path):
    case = FailureCase(4)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 2000, fail_rotor=0, report=0, has_target=1, target=[1, 0, 3], hold=[0, 0, 2],
                     check_ground=1, ramp_from=[0, 0, 2], ramp_rate=[0.5, 0, 0.5], ramp_until=1.5,
                     seed_thrusts=1)
    assert fly(fly_raw, tmp_path, sim, W) == (2001, 0, 0)


def test_lanes_with_noise_latency_and_the_detector(fly_raw, tmp_path):
    """Four copies of a noisy failure flight (each its own seed and length)
    side by side: every summary byte for byte the copy's own flight's."""
    case = FailureCase(3)
    sim = sc.outer_simulator(case)
    sim.onboard.struct.det_enable = 1
    W = world_config(sim, 1500, fail_rotor=3, t_fail=0.5, report=0, has_target=1, target=[0, 0, 2],
                     hold=[0, 0, 2], check_ground=1, seed_thrusts=1, noise_attitude=1e-3,
                     noise_rate=2e-3, noise_position=1e-3, noise_velocity=1e-3, latency_samples=2,
                     seed=9, tau_motor=0.015, dt=1e-3, steps_per_sample=1)
    lanes = sim._flight.lanes
    assert fly(fly_raw, tmp_path, sim, W, lanes=lanes) == (1501, 0, 3, lanes)
