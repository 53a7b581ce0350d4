"""The onboard failure detector, in the loop (csrc/rotorloss.c, docs/fault_detection.md).

Expected values are physical facts of the scenario (which rotor the world
stopped, when), never the detector's own output: the world injects the
failure, the controller must find it by itself.
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.vehicle import Vehicle

NOISY = {"tau_motor": 0.02, "noise_attitude": 2e-3, "noise_rate": 2e-3, "noise_position": 0.01,
         "noise_velocity": 0.02, "gyro_bias": 8.7e-3, "latency_samples": 1}


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_each_failure_is_detected_and_isolated(rotor, precision):
    """Noise, bias, latency, motor lag and a vehicle 8 % heavier with 8 % less
    arm than the design: the stopped rotor is declared, within 50 ms, and the
    flight recovers."""
    case = FailureCase(rotor)
    true = Vehicle.paper(m=0.54, l=0.235, name="off-design")
    sim = sc.outer_simulator(case, true_vehicle=true, precision=precision,
                             world={**NOISY, "seed": 10 + rotor})
    r, _ = sc.run_failure(case, sim=sim, fail_at=2.5, detect_delay=None, log=False)
    s = r.summary
    assert s["declared_rotor"] == rotor
    assert 2.5 <= s["declared_at"] <= 2.5 + 0.05
    assert r.status == "ok" and s["final_error"] < 0.1


def test_the_detector_never_fires_before_the_failure():
    """A failure late in a noisy flight: nothing is declared before it."""
    case = FailureCase(4)
    sim = sc.outer_simulator(case, world={**NOISY, "seed": 3})
    r, _ = sc.run_failure(case, sim=sim, fail_at=20.0, detect_delay=None, log=False, duration=25.0)
    assert r.summary["declared_rotor"] == 4 and r.summary["declared_at"] >= 20.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_healthy_noisy_flights_with_position_steps_raise_no_alarm(seed):
    rng = np.random.default_rng(seed)
    base = Vehicle.paper()
    kw = {k: getattr(base, k) * (1 + rng.uniform(-0.1, 0.1)) for k in ("m", "Ixx", "l", "d", "kr", "kt")}
    kw["Izz"] = min(base.Izz * kw["Ixx"] / base.Ixx, 2 * kw["Ixx"])
    case = FailureCase(1 + seed % 4)
    sim = sc.outer_simulator(case, true_vehicle=Vehicle.paper(**kw, name="drawn"),
                             world={**NOISY, "tau_motor": 0.03, "seed": seed})
    r, _ = sc.run_healthy(case, sim=sim, log=False)
    assert r.status == "ok"
    assert r.summary["declared_rotor"] == 0 and r.summary["declared_at"] < 0
    assert r.summary["max_error"] > 1.0          # it did fly the steps


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_a_hand_over_at_the_instant_of_the_failure_recovers(rotor):
    """A decision 0 s after the failure (an oracle at once): the hand-over
    works for any detection time the detector can produce."""
    case = FailureCase(rotor)
    r, _ = sc.run_failure(case, sim=sc.outer_simulator(case), detect_delay=0.0, log=False)
    assert r.status == "ok" and r.summary["final_error"] < 0.1
    assert r.summary["declared_at"] == pytest.approx(2.0)


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
@pytest.mark.parametrize("rotor", [1, 2])
def test_a_partial_failure_is_never_blamed_on_another_rotor(rotor, fraction):
    """A rotor that keeps part of its thrust: declared as itself, or not at all."""
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case, world={**NOISY, "seed": 5})
    r, _ = sc.run_failure(case, sim=sim, detect_delay=None, fail_fraction=fraction, log=False,
                          duration=20.0)
    assert r.summary["declared_rotor"] in (0, rotor)


def test_detection_is_reported_in_the_summary(tmp_path):
    case = FailureCase(3)
    r, _ = sc.run_failure(case, sim=sc.outer_simulator(case), detect_delay=None, duration=10.0)
    s = sc.summarize_flight(r)
    assert s["failure_time_s"] == 2.0 and s["declared_rotor"] == 3 and s["declared_by"] == "detector"
    assert 2.0 < s["declared_at_s"] < 2.05
    # the fault-tolerant loop flies from the sample after the declaration (the
    # declaring call still sends the healthy command), not from the failure
    switch = r.t[np.argmax(r["mode"] == 1)]
    assert switch == pytest.approx(s["declared_at_s"] + 1.0 / sc.outer_simulator(case).rate_hz)
    healthy, _ = sc.run_healthy(case, sim=sc.outer_simulator(case), duration=12.0)
    sh = sc.summarize_flight(healthy)
    assert sh["failure_time_s"] is None and sh["declared_rotor"] is None and sh["failed_rotor"] is None
