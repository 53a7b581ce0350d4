"""The Hanus anti-windup judged by saturating manoeuvres, with and without it.

The anti-windup drives W1's state with the input the actuators will realize,
predicted by the controller's own actuator model (saturation, rate limit,
motor lag).  "Without" is the same controller whose actuator model can never
saturate: its limits are widened and its lag removed in the design struct, so
the predicted realized input is the command itself and W1 runs on its own
output (plain W1).  The world still saturates the thrusts as before, so the
two flights differ only in the anti-windup.

Each bound below was chosen between the two measured behaviours, and each test
also checks that the flight without the anti-windup breaks the bound, so the
test can tell the two apart.  Measured (double, ideal world):

* Sec. IV.A with the three-input loop (``inner='full'``, 30 rad/s): from
  Table 3 the spin, 0.74 rad/s above r_bar, is braked against the 50 N/s rate
  limit and the two healthy rotors hit f_min (Fig. 7).  Roll and pitch are
  within 1e-3 rad for good after 3.47, 3.59, 3.25, 6.35 s (rotors 1-4) with
  the anti-windup and 11.75, 11.20, 12.76, 14.24 s without it.  Bound: 8 s
  (margin 1.65 s to the worst case with it, 3.2 s to the best without it).
* The mid-flight failure (parked-rotor loop scheduled on the hover spin,
  spin band +-40 %, declared 6 ms after the failure as by the onboard
  detector, 30 s; the blades' moment designed at 1.3 times the model's, the
  1.3 rad/s altitude loop): largest distance from the target
  17.482-17.485 m with the anti-windup, 18.042-18.044 m without it; max
  tilt after the failure 0.321 rad with it, 0.314-0.315 rad without it.
  Bounds: 17.75 m (margin 0.27 m to the worst with it, 0.29 m below the
  best without it) and a tilt of 0.35 rad with it.  The tilt does not tell
  the two apart (the anti-windup lets the spin-up tilt 0.006-0.007 rad
  more), so only the distance is asserted of both.  (With the 1 rad/s
  altitude loop: 17.536-17.538 m with it, 18.174-18.177 m without; with
  the blades' moment at the model's as well: 15.95-16.10 m and
  0.395-0.406 rad with it, 16.65-16.83 m without; with one fixed design and
  the +-30 % band: 25.07-25.95 m and 0.312-0.325 rad with it, 28.73-29.67 m
  and 0.337-0.353 rad without.)

Not a claim: in the three-input loop the anti-windup does *not* bound the
overshoot of attitude steps (a 0.1 rad roll step for rotor 2 loses control
with it and flies without it; the peak tilt of the Table 3 flight for rotor 4
is 0.72 rad with it, 0.31 without), so no overshoot bound is asserted for
that loop.
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss import scenarios as sc
from rotorloss.simulator import Simulator


def without_anti_windup(sim):
    """The controller's actuator model made unable to saturate (see module docstring)."""
    D = sim.onboard.struct
    D.f_min, D.f_max, D.rate_limit, D.motor_lag = -1e6, 1e6, 1e9, 1.0
    return sim


def settled(t, err, band):
    """First time after which ``err`` stays <= band (inf if it leaves it at the end)."""
    out = np.flatnonzero(err > band)
    if out.size == 0:
        return t[0]
    return np.inf if out[-1] == t.size - 1 else t[out[-1] + 1]


def table3_attitude_settling(rotor, anti_windup):
    case = FailureCase(rotor)
    sim = Simulator(case, inner="full")
    if not anti_windup:
        without_anti_windup(sim)
    r, _ = sc.run_inner(case, duration=20.0, sim=sim)
    assert r.status == "ok"
    # the manoeuvre saturates: a healthy rotor on f_min and thrust changes at the rate limit
    healthy = [j for j in (1, 2, 3, 4) if j not in (rotor, (rotor + 1) % 4 + 1)]
    f = np.c_[[r[f"f{j}"] for j in healthy]].T
    assert np.any(f <= case.vehicle.f_min + 1e-9)
    rate = np.abs(np.diff(f, axis=0)).max() / np.diff(r.t).max()
    assert rate == pytest.approx(case.vehicle.rate_limit, rel=1e-6)
    return settled(r.t, np.maximum(np.abs(r["phi"]), np.abs(r["theta"])), 1e-3)


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_anti_windup_bounds_the_table3_recovery_of_the_three_input_loop(rotor):
    with_aw = table3_attitude_settling(rotor, True)
    without = table3_attitude_settling(rotor, False)
    assert with_aw <= 8.0, with_aw
    assert without > 8.0, without        # the bound tells the two apart


def failure_flight(rotor, anti_windup):
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case)
    if not anti_windup:
        without_anti_windup(sim)
    r, _ = sc.run_failure(case, duration=30.0, detect_delay=0.006, sim=sim)
    assert r.status == "ok"
    after = r.t >= 2.0
    tilt = np.maximum(np.abs(r["phi"]), np.abs(r["theta"]))[after].max()
    distance = np.linalg.norm(np.c_[r["x"], r["y"], r["z"] - 2.0], axis=1).max()
    return tilt, distance


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_anti_windup_bounds_the_excursion_after_a_failure(rotor):
    tilt, distance = failure_flight(rotor, True)
    assert tilt <= 0.35 and distance <= 17.75, (tilt, distance)
    _tilt0, distance0 = failure_flight(rotor, False)
    assert distance0 > 17.75, distance0
