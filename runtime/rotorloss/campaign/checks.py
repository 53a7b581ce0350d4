"""Every flight of a new campaign, checked before anything is written.

A campaign refuses what a single ``rotorloss simulate`` would refuse: each
flight's drawn true vehicle (``Vehicle``'s physical ranges), its world (the
simulator's ranges of the world keys) and its initial state (the ranges of
``--initial``, ``rotorloss.limits.STATE_RANGES``), and the scenario values
the flight takes (the failure and report times in ``--fail-at`` and
``--detect-delay``'s ranges, the detector 0 or 1).  The check runs on the
drawn values themselves, so a normal draw's tail that crosses a bound is
found as well as a uniform range beyond it.  The first flight that fails
is named in a one-line :class:`CampaignError`; nothing is flown or stored.
"""
from __future__ import annotations

import math

from ..cliargs import STATE_KEYS
from ..limits import RANGES, STATE_RANGES, STATE_UNITS
from .plan import CampaignError

def _where(spec):
    return f"flight {spec['flight']} ({spec['scenario']}, rotor {spec['rotor']}, draw {spec['draw']})"


def _check_scenario(spec):
    scen = spec["scenario_values"]
    for key, limit in (("t_fail", "fail_at"), ("detect_delay", "detect_delay")):
        if key in scen:
            lo, hi = RANGES[limit]
            v = scen[key]
            if not (math.isfinite(v) and lo <= v <= hi):
                raise CampaignError(f"{_where(spec)}: [scenario] {key} = {v:g} s is outside "
                                    f"[{lo:g}, {hi:g}] s")
    if "detector" in scen and scen["detector"] not in (0, 1):
        raise CampaignError(f"{_where(spec)}: [scenario] detector must be 0 or 1, got {scen['detector']!r}")


def _check_state(spec, x0):
    for name, v in zip(STATE_KEYS, x0):
        lo, hi = STATE_RANGES[name]
        if not (math.isfinite(v) and lo <= v <= hi):
            unit = STATE_UNITS[name]
            raise CampaignError(f"{_where(spec)}: the initial {name} = {v:.6g} {unit} is outside "
                                f"[{lo:g}, {hi:g}] {unit} (the drawn [scenario] offsets or speeds)")


def check_specs(specs):
    """Raise CampaignError for the first flight of ``specs`` no flight could take."""
    from ..failure_case import FailureCase
    from ..simulator import Simulator
    from ..vehicle import Vehicle
    from . import flight as fl
    cases = {}
    for spec in specs:
        try:
            Vehicle(**spec["true_vehicle"])
        except ValueError as e:
            raise CampaignError(f"{_where(spec)}: the drawn true vehicle: {e}") from None
        try:
            Simulator._check_world(spec["world"])
        except ValueError as e:
            raise CampaignError(f"{_where(spec)}: the drawn world: {e}") from None
        _check_scenario(spec)
        key = (spec["rotor"], tuple(sorted(spec["design_vehicle"].items())))
        if key not in cases:
            cases[key] = FailureCase(spec["rotor"], Vehicle(**spec["design_vehicle"]))
        try:
            x0 = fl.initial_state(spec, cases[key])
        except (ValueError, OverflowError, ZeroDivisionError) as e:
            raise CampaignError(f"{_where(spec)}: no initial state ({e})") from None
        _check_state(spec, x0)
