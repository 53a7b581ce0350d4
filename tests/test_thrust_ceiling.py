"""The working pair's thrust ceiling learned in flight (csrc/rotorloss.c:
ceiling_update; docs/robustness.md, "A thrust ceiling learned in flight").

The onboard controller is driven sample by sample against a vertical-only
plant written here (Eq. 3's vertical line, m z'' = T cos(phi) cos(theta) - m g
with the attitude held level): first-order motors that clip at a true
ceiling F of the test's choosing.  The expected ceiling is that F, the
plant's own number, never the controller's output; a vehicle whose motors
reach past the model's f_max, a fault-tolerant flight without a healthy
one before it (no weight measured), and the option off must leave the
model's f_max untouched.
"""
import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from rotorloss.controller import OnboardController
from rotorloss.design import build_design
from rotorloss.outer_design import DetectorDesign, OuterLoopDesign
from rotorloss.vehicle import Vehicle

PAPER_VEHICLE = Vehicle.paper()   # the design's default vehicle

TAU = 0.015     # s: the test's motors (the controller's own motor model is 15 ms too)
HOVER_Z = 2.0


@lru_cache(maxsize=None)
def design(ceiling=True, pitch_frame=True):
    outer = replace(OuterLoopDesign(), thrust_ceiling=ceiling, weight_trim=ceiling, pitch_frame=pitch_frame)
    return build_design(outer=outer, detector=DetectorDesign(enable=False))


def fly(F, healthy_s=1.0, ft_s=1.0, ceiling=True, rotor=1, mass=1.0, tilt=0.0, vz0=0.0,
        pitch_frame=True, refuse=()):
    """Hover healthy for healthy_s, report ``rotor``, then ask for a climb of
    10 m for ft_s; the plant's motors clip at F, its mass is ``mass`` times
    the design's and, once fault tolerant, its roll angle ``tilt`` (held:
    the thrust's vertical part is cos(tilt)).  At the fault-tolerant samples
    in ``refuse`` the controller is handed a NaN measurement (it refuses
    the sample; the plant flies on with the last command).  Returns
    (controller, the ceiling after each fault-tolerant sample)."""
    d = design(ceiling, pitch_frame)
    v = PAPER_VEHICLE
    m_true = mass * v.m
    Ts = 1.0 / d.rate_hz
    ctl = OnboardController(d, position=(0.0, 0.0, HOVER_Z))
    lag = 1.0 - math.exp(-Ts / TAU)
    f = np.full(4, m_true * v.g / 4)
    z, vz = HOVER_Z, vz0
    ceilings, pair_cmds = [], []
    n_healthy = int(round(healthy_s / Ts))
    for k in range(n_healthy + int(round(ft_s / Ts))):
        if k == n_healthy:
            ctl.report_failure(rotor)
            ctl.set_target((0.0, 0.0, HOVER_Z + 10.0))
        phi = tilt if k >= n_healthy else 0.0
        if k - n_healthy in refuse:
            code, cmd = ctl.step([phi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, z, 0.0, 0.0, math.nan])
            assert code < 0 and ctl.state.ceil_started == 0
        else:
            code, cmd = ctl.step([phi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, z, 0.0, 0.0, vz])
            assert code >= 0
        f += lag * (np.clip(cmd, 0.0, F) - f)
        if k >= n_healthy:
            f[rotor - 1] = 0.0
            ceilings.append(ctl.state.ceil_f)
            pair_cmds.append(np.delete(cmd, [rotor - 1, (rotor + 1) % 4]))
        a = f.sum() * math.cos(phi) / m_true - v.g - v.kt / m_true * vz
        vz += a * Ts
        z += vz * Ts
    fly.pair_cmds = np.array(pair_cmds)
    return ctl, np.array(ceilings)


@pytest.mark.parametrize("F", [4.0, 4.2, 4.6])
def test_a_weaker_motor_is_learned_to_its_true_ceiling(F):
    _, ceil = fly(F)
    f_max = PAPER_VEHICLE.f_max
    assert ceil[0] == f_max                       # the model's f_max at the hand-over
    # within 0.3 s (three windows) the ceiling sits within 0.1 N of the plant's clip
    assert abs(ceil[300] - F) < 0.1, ceil[::100]
    assert abs(ceil[-1] - F) < 0.1, ceil[::100]
    assert ceil.min() >= 0.7 * f_max              # never below the floor


def test_the_pair_is_commanded_below_a_learned_ceiling():
    """Once lowered, the ceiling bounds the working pair's commands (the pair
    shifts below it, keeping its difference), not the model's f_max."""
    _, ceil = fly(4.2)
    cmds = fly.pair_cmds
    lowered = ceil < PAPER_VEHICLE.f_max
    assert lowered.sum() > 500
    assert np.all(cmds[lowered].max(axis=1) <= ceil[lowered] + 1e-9)
    assert cmds[~lowered].max() == PAPER_VEHICLE.f_max   # before: up to the model's f_max


def test_the_ceiling_stops_at_its_floor():
    _, ceil = fly(3.0)
    assert ceil.min() == pytest.approx(0.7 * PAPER_VEHICLE.f_max, abs=1e-12)


def test_motors_past_the_model_leave_f_max():
    _, ceil = fly(6.0)
    assert np.all(ceil == PAPER_VEHICLE.f_max)


def test_no_weight_measured_no_ceiling():
    """Fault tolerant from the start (the outer scenario): no healthy flight
    measured the weight, so the model's f_max stays, even for a weak motor."""
    ctl, ceil = fly(4.2, healthy_s=0.0)
    assert ctl.state.ceil_g_w == 0.0
    assert np.all(ceil == PAPER_VEHICLE.f_max)


def test_option_off_keeps_f_max():
    _, ceil = fly(4.2, ceiling=False)
    assert np.all(ceil == PAPER_VEHICLE.f_max)


def test_reflected_rotor_learns_the_same_ceiling():
    """Rotor 2's loops fly the reflected frame (its pair is rotors 1 and 3)."""
    _, ceil = fly(4.2, rotor=2)
    assert abs(ceil[-1] - 4.2) < 0.1, ceil[::100]


@pytest.mark.parametrize("rotor", [2, 4])
def test_rotor_2_or_4_own_loops_learn_their_pair_ceiling(rotor):
    """Without the reflected frame rotor 2 or 4's own loops fly, and their
    working pair is rotors 1 and 3: its ceiling is learned alike."""
    _, ceil = fly(4.2, rotor=rotor, pitch_frame=False)
    assert abs(ceil[-1] - 4.2) < 0.1, ceil[::100]


def test_a_refused_sample_breaks_the_window():
    """A refused measurement (NaN) starts the ceiling's window afresh: the
    samples it skipped are no part of a window's prediction, and a run of
    refused samples right at a window's start still learns the true
    ceiling (motors past the model: none)."""
    refuse = tuple(range(104, 140))
    _, ceil = fly(4.2, refuse=refuse)
    assert abs(ceil[-1] - 4.2) < 0.1, ceil[::100]
    _, ceil = fly(6.0, refuse=refuse)
    assert np.all(ceil == PAPER_VEHICLE.f_max), ceil.min()


@pytest.mark.parametrize("healthy_s", [1.0, 3.0])
@pytest.mark.parametrize("mass", [0.85, 1.0, 1.15])
def test_the_weight_is_the_true_weight(mass, healthy_s):
    """What the hand-over takes as the weight is the true m g, whatever the
    design's mass, also while the healthy altitude loop still accelerates
    the vehicle towards its trim (the thrust's low-pass alone is off by
    2 % at 3 s for a mass 15 % off)."""
    ctl, _ = fly(6.0, healthy_s=healthy_s, ft_s=0.001, mass=mass)
    v = PAPER_VEHICLE
    # the low-pass starts from the design's weight: that start decays as
    # exp(-t / weight_time), plus 0.1 % for the rest
    start = math.exp(-healthy_s / OuterLoopDesign().weight_time) * abs(1.0 / mass - 1.0)
    assert v.g / ctl.state.ceil_g_w == pytest.approx(mass * v.m * v.g, rel=1e-3 + start)


def test_the_weight_of_a_vehicle_braking_a_climb():
    """Started climbing at 1 m/s, the healthy altitude loop brakes it: the
    weight is still m g (the speed's low-pass starts at the first
    measurement, not at rest)."""
    ctl, _ = fly(6.0, healthy_s=1.0, ft_s=0.001, vz0=1.0)
    v = PAPER_VEHICLE
    assert v.g / ctl.state.ceil_g_w == pytest.approx(v.m * v.g, rel=1e-3)


@pytest.mark.parametrize("mass", [0.85, 1.15])
def test_a_mass_error_is_no_ceiling(mass):
    """The weight measured, not the model's: a vehicle 15 % off the design's
    mass with motors past f_max keeps f_max, and a weak one's ceiling is its own."""
    _, ceil = fly(6.0, healthy_s=3.0, mass=mass)
    assert np.all(ceil == PAPER_VEHICLE.f_max), ceil.min()
    _, ceil = fly(4.4, healthy_s=3.0, mass=mass)
    assert abs(ceil[-1] - 4.4) < 0.1, ceil[::100]


@pytest.mark.parametrize("F", [4.2, 6.0])
def test_a_tilted_vehicle_counts_only_the_thrust_that_lifts(F):
    """Tilted by 0.4 rad, cos(phi) cos(theta) of the thrust lifts (Eq. 3): no
    ceiling past f_max, the true one below it."""
    _, ceil = fly(F, tilt=0.4)
    if F > PAPER_VEHICLE.f_max:
        assert np.all(ceil == PAPER_VEHICLE.f_max), ceil.min()
    else:
        assert abs(ceil[-1] - F) < 0.1, ceil[::100]


def test_the_weight_holds_while_the_boost_is_engaged():
    """A departing attitude (the boost engaged: a stopped rotor before the
    report) is no level flight: the weight's low-pass holds."""
    ctl, _ = fly(6.0, ft_s=0.0)
    w = ctl.state.ceil_w
    for _ in range(30):
        code, _cmd = ctl.step([0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, HOVER_Z, 0.0, 0.0, 0.0])
        assert code == 0
    assert ctl.state.att_boost == 1
    assert ctl.state.ceil_w == w


@pytest.mark.parametrize("kw, match", [
    ({"ceiling_floor": 0.8, "ceiling_check": 0.75}, "floor"),
    ({"ceiling_window": 0.0}, "ceiling_window"),
    ({"ceiling_window": 11.0}, "ceiling_window must be at most 10 s"),
    ({"ceiling_shortfall": float("nan")}, "ceiling_shortfall"),
    ({"weight_time": -1.0}, "weight_time"),
    ({"weight_time": 1e-4}, "at least half a sample"),
    ({"weight_time": 61.0}, "weight_time must be at most 60 s"),
])
def test_bad_ceiling_settings_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        replace(OuterLoopDesign(), **kw).ceiling(5.0, 1000.0, 10)


def test_a_floor_below_f_min_refused():
    """0.7 f_max = 3.5 N below a vehicle's f_min of 4 N: the ceiling could
    clip the thrust model below what the motors always give."""
    with pytest.raises(ValueError, match="must not lie below f_min"):
        OuterLoopDesign().ceiling(5.0, 1000.0, 10, f_min=4.0)
    assert OuterLoopDesign().ceiling(5.0, 1000.0, 10, f_min=3.5)["ceil_floor"] == 3.5


@pytest.mark.parametrize("field, value", [("ceil_block", 0), ("ceil_start", 100), ("ceil_floor", 6.0),
                                          ("ceil_leak", -0.01), ("ceil_w_alpha", 0.0),
                                          ("ceil_w_samples", 0), ("ceil_span", float("nan"))])
def test_the_c_controller_refuses_a_bad_ceiling(field, value):
    """rl_init_design checks the ceil_* fields itself (a design built
    elsewhere than build_design)."""
    from rotorloss.controller import ControllerError
    d = build_design(outer=OuterLoopDesign(), detector=DetectorDesign(enable=False))
    setattr(d.struct, field, value)
    with pytest.raises(ControllerError, match="rl_init_design"):
        OnboardController(d)


def test_the_window_is_whole_outer_periods_and_ends_off_them():
    c = OuterLoopDesign().ceiling(5.0, 1000.0, 10)
    assert c["ceil_block"] % 10 == 0 and c["ceil_start"] % 10 != 0
    assert OuterLoopDesign.fixed().ceiling(5.0, 1000.0, 10) == {"ceil_enable": 0, "weight_trim": 0}
    assert OuterLoopDesign.legacy().ceiling(5.0, 1000.0, 10) == {"ceil_enable": 0, "weight_trim": 0}
