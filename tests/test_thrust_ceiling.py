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
def design(ceiling=True):
    outer = replace(OuterLoopDesign(), thrust_ceiling=ceiling)
    return build_design(outer=outer, detector=DetectorDesign(enable=False))


def fly(F, healthy_s=1.0, ft_s=1.0, ceiling=True, rotor=1):
    """Hover healthy for healthy_s, report ``rotor``, then ask for a climb of
    10 m for ft_s; the plant's motors clip at F.  Returns (controller, the
    ceiling after each fault-tolerant sample)."""
    d = design(ceiling)
    v = PAPER_VEHICLE
    Ts = 1.0 / d.rate_hz
    ctl = OnboardController(d, position=(0.0, 0.0, HOVER_Z))
    lag = 1.0 - math.exp(-Ts / TAU)
    f = np.full(4, v.m * v.g / 4)
    z, vz = HOVER_Z, 0.0
    ceilings, pair_cmds = [], []
    n_healthy = int(round(healthy_s / Ts))
    for k in range(n_healthy + int(round(ft_s / Ts))):
        if k == n_healthy:
            ctl.report_failure(rotor)
            ctl.set_target((0.0, 0.0, HOVER_Z + 10.0))
        code, cmd = ctl.step([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, z, 0.0, 0.0, vz])
        assert code >= 0
        f += lag * (np.clip(cmd, 0.0, F) - f)
        if k >= n_healthy:
            f[rotor - 1] = 0.0
            ceilings.append(ctl.state.ceil_f)
            pair_cmds.append(np.delete(cmd, [rotor - 1, (rotor + 1) % 4]))
        a = f.sum() / v.m - v.g - v.kt / v.m * vz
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


def test_the_weight_is_the_hover_thrust():
    """The healthy flight's low-passed thrust model is the weight m g."""
    ctl, _ = fly(6.0, ft_s=0.0)
    v = PAPER_VEHICLE
    assert ctl.state.ceil_w == pytest.approx(v.m * v.g, rel=1e-3)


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
    ({"ceiling_shortfall": float("nan")}, "ceiling_shortfall"),
    ({"weight_time": -1.0}, "weight_time"),
])
def test_bad_ceiling_settings_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        replace(OuterLoopDesign(), **kw).ceiling(5.0, 1000.0, 10)


def test_the_window_is_whole_outer_periods_and_ends_off_them():
    c = OuterLoopDesign().ceiling(5.0, 1000.0, 10)
    assert c["ceil_block"] % 10 == 0 and c["ceil_start"] % 10 != 0
    assert OuterLoopDesign.fixed().ceiling(5.0, 1000.0, 10) == {"ceil_enable": 0}
    assert OuterLoopDesign.legacy().ceiling(5.0, 1000.0, 10) == {"ceil_enable": 0}
