"""The hover trim started from the measured weight (csrc/rotorloss.c:
rl_report_failure; docs/robustness.md, "The weight's trim").

A vehicle lighter than the model hovers, after the failure, at a spin
rho r_bar with rho = (m d / k_r) over the model's; the healthy flight has
measured its weight W, so the factor W / (m g) of rho is known before the
spin-up.  The hand-over starts the hover trim at (W / (m g) - 1) g for such
a vehicle and at 0 for a heavier one.  The expected trims come from the
plant's own mass (a vertical-only plant written here, as in
tests/test_thrust_ceiling.py), never from the controller's output; the
closed-loop check flies the paper's vehicle made lighter in the ideal world.
"""
import dataclasses
import math

import numpy as np
import pytest

from rotorloss.controller import ControllerError, OnboardController
from rotorloss.design import build_design
from rotorloss.outer_design import DetectorDesign, OuterLoopDesign
from rotorloss.vehicle import Vehicle

V = Vehicle.paper()
TAU = 0.015     # s: the plant's motors
HOVER_Z = 2.0


def _design(precision="double", **outer):
    return build_design(outer=dataclasses.replace(OuterLoopDesign(), **outer),
                        detector=DetectorDesign(enable=False), precision=precision)


DESIGN = _design()


def hover_then_report(mass, healthy_s=2.0, ft_samples=0, design=DESIGN, rotor=1):
    """Hover healthy for ``healthy_s`` on a vertical plant of ``mass`` times
    the design's mass, report ``rotor`` and fly ``ft_samples`` fault-tolerant
    samples on it; returns the controller."""
    m_true = mass * V.m
    Ts = 1.0 / design.rate_hz
    ctl = OnboardController(design, position=(0.0, 0.0, HOVER_Z))
    lag = 1.0 - math.exp(-Ts / TAU)
    f = np.full(4, m_true * V.g / 4)
    z, vz = HOVER_Z, 0.0
    n = int(round(healthy_s / Ts))
    for k in range(n + ft_samples):
        if k == n:
            assert ctl.report_failure(rotor) == 0
        code, cmd = ctl.step([0.0] * 8 + [z, 0.0, 0.0, vz])
        assert code >= 0 and np.all(np.isfinite(cmd))
        f += lag * (np.asarray(cmd) - f)
        if k >= n:
            f[rotor - 1] = 0.0
        vz += (f.sum() / m_true - V.g - V.kt / m_true * vz) * Ts
        z += vz * Ts
    if ft_samples == 0:
        assert ctl.report_failure(rotor) == 0
    return ctl


def trim(ctl, design=DESIGN):
    """The hover trim of u~3 the altitude integrator holds (m/s^2)."""
    return design.struct.ki_z * ctl.state.oi[2]


@pytest.mark.parametrize("mass", [0.82, 0.9, 0.97])
@pytest.mark.parametrize("rotor", [1, 2])
def test_a_lighter_vehicle_starts_at_its_weights_trim(mass, rotor):
    """(m_true / m - 1) g: the plant's mass (the low-pass's start, the
    model's weight, has decayed to exp(-8) of the difference after 2 s)."""
    ctl = hover_then_report(mass, rotor=rotor)
    assert ctl.state.mode == 1
    assert trim(ctl) == pytest.approx((mass - 1.0) * V.g, abs=2e-3 * V.g)


def test_the_float_build_starts_at_the_same_trim():
    """The firmware's float controller: the same trim, to float's precision
    (the replay of docs/embedded.md flies the design vehicle, whose trim is 0)."""
    d = _design("float")
    ctl = hover_then_report(0.82, design=d)
    assert trim(ctl, d) == pytest.approx(-0.18 * V.g, abs=2e-3 * V.g)


def test_no_altitude_integral_no_trim():
    """A design without the altitude integral (k_i,z = 0, which rl_init_design
    accepts): nothing to preset, the integrator stays 0 and the commands finite."""
    d = _design()
    d.struct.ki_z = 0.0
    assert hover_then_report(0.82, design=d).state.oi[2] == 0.0
    hover_then_report(0.82, ft_samples=20, design=d)   # finite commands (asserted there)


@pytest.mark.parametrize("mass", [1.0, 1.05, 1.18])
def test_a_heavier_vehicle_starts_at_zero(mass):
    """Heavier (or the model's own weight, measured a hair either side): the
    spin-up's torque first, the trim at 0 as without the option."""
    ctl = hover_then_report(mass)
    assert trim(ctl) == 0.0 if mass > 1.0 else trim(ctl) <= 0.0
    assert abs(trim(ctl)) < 1e-3 * V.g


def test_the_trim_stops_at_its_band():
    """A vehicle at 0.15 of the model's mass: (0.15 - 1) g lies past the
    trim band's -0.8 g; the trim starts at the band."""
    ctl = hover_then_report(0.15, healthy_s=3.0)
    band = OuterLoopDesign().trim_band
    assert trim(ctl) == pytest.approx(-band * V.g, rel=1e-12)


def test_no_weight_no_trim():
    """Fault tolerant before the weight is trusted (0.3 s of healthy flight,
    0.5 s needed) and with the option off: the trim starts at 0."""
    assert trim(hover_then_report(0.85, healthy_s=0.3)) == 0.0
    off = _design(weight_trim=False)
    assert trim(hover_then_report(0.85, design=off), off) == 0.0


def test_the_schedule_follows_the_trim():
    """rho = 0.82 lies below the bound between the designs at 0.85 and 1
    (0.88 less the hysteresis, 0.86): the first outer samples leave the
    home design (rho = 1) for the one at 0.85; a heavier vehicle stays home."""
    sched = OuterLoopDesign().schedule
    light = hover_then_report(0.82, ft_samples=50)
    assert sched[light.state.sched] == 0.85
    heavy = hover_then_report(1.1, ft_samples=50)
    assert sched[heavy.state.sched] == 1.0


def _climb(mass, weight_trim, rotor=1, delay=0.1):
    from rotorloss import scenarios as sc
    from rotorloss.failure_case import FailureCase
    case = FailureCase(rotor)
    sim = sc.outer_simulator(case, true_vehicle=Vehicle.paper(m=mass * V.m, name="true"),
                             outer_design=dataclasses.replace(OuterLoopDesign(), weight_trim=weight_trim))
    r, _ = sc.run_failure(case, sim=sim, detect_delay=delay, duration=15.0)
    assert r.status == "ok"
    z, i = r["z"], np.searchsorted(r.t, 2.0)
    return z[i:].max() - z[i]


@pytest.mark.parametrize("delay", [0.1, None])
def test_a_light_vehicle_is_thrown_up_less(delay):
    """The paper's vehicle 16 % lighter, ideal world, rotor 1 fails at 2 s
    (report after 0.1 s, or the detector): without the trim the model's
    r_bar asks the pair for 19 % more thrust than the vehicle weighs and the
    spin-up throws it 25 m (report) / 31 m (detector) up (measured); with it,
    9.0 / 11.8 m.  A 10 % heavier one climbs the same either way."""
    assert _climb(0.84, True, delay=delay) < 0.5 * _climb(0.84, False, delay=delay)
    assert _climb(1.1, True, delay=delay) == _climb(1.1, False, delay=delay)


def test_bad_weight_trim_settings_refused():
    with pytest.raises(ValueError, match="weight_trim needs thrust_ceiling"):
        dataclasses.replace(OuterLoopDesign(), thrust_ceiling=False).ceiling(5.0, 1000.0, 10)
    with pytest.raises(ValueError, match="trim band"):
        dataclasses.replace(OuterLoopDesign(), trim_band=0.0).ceiling(5.0, 1000.0, 10)
    with pytest.raises(ValueError, match="True or False"):
        dataclasses.replace(OuterLoopDesign(), weight_trim=1).ceiling(5.0, 1000.0, 10)
    assert dataclasses.replace(OuterLoopDesign(), thrust_ceiling=False, weight_trim=False).ceiling(
        5.0, 1000.0, 10) == {"ceil_enable": 0, "weight_trim": 0}


@pytest.mark.parametrize("fields", [{"weight_trim": 2}, {"weight_trim": -1},
                                    {"weight_trim": 1, "ceil_enable": 0}])
def test_the_c_controller_refuses_a_bad_weight_trim(fields):
    """rl_init_design checks it itself: 0 or 1, and only on the ceiling's weight."""
    d = _design()
    for k, v in fields.items():
        setattr(d.struct, k, v)
    with pytest.raises(ControllerError, match="rl_init_design"):
        OnboardController(d)
