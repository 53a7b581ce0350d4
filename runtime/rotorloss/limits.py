"""The documented ranges of the command-line inputs and the work a flight takes.

Everything here is checked before anything heavy runs (no design, no
compilation, no allocation): a value outside its range, or a flight whose
estimated work or log exceeds a cap, is refused with a one-line error naming
the limit.  docs/guarantees.md documents the same numbers.

A light module: no numpy, no simulator import.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

# Loss-of-control limit on |phi| and |theta| of the simulator (rad): a flight
# that starts beyond it is over before it begins (the simulator's default
# ``tilt_limit``; tests/test_cli_robustness.py checks they agree).
TILT_LIMIT = 1.2

# (low, high) inclusive unless noted, SI units.
RANGES = {
    "duration": (0.0, 86400.0),       # s, low exclusive; at least one controller sample
    "step": (1e-7, 0.01),             # s, RK4 step
    "rate": (1.0, 1e5),               # Hz, controller rate
    "crossover": (1.0, 1000.0),       # rad/s, inner-loop crossover target (the study's 1-100 and up)
    "fail_at": (0.0, 86400.0),        # s
    "detect_delay": (0.0, 60.0),      # s
    "position": (-1e4, 1e4),          # m, x and y of --target and --initial
    "altitude": (0.0, 1e4),           # m, z of --target and --initial
}
# --initial, by state: (low, high); phi and theta strictly inside the tilt limit.
STATE_RANGES = {
    "phi": (-TILT_LIMIT, TILT_LIMIT), "theta": (-TILT_LIMIT, TILT_LIMIT),
    "psi": (-100.0, 100.0),
    "p": (-50.0, 50.0), "q": (-50.0, 50.0), "r": (-100.0, 100.0),
    "x": RANGES["position"], "y": RANGES["position"], "z": RANGES["altitude"],
    "vx": (-100.0, 100.0), "vy": (-100.0, 100.0), "vz": (-100.0, 100.0),
}
STATE_UNITS = {"phi": "rad", "theta": "rad", "psi": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s",
               "x": "m", "y": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s"}

# Caps on the work of one flight; --allow-large lifts them (not the hard limits).
MAX_LOG_BYTES = 2 << 30          # in-memory log, 2 GiB
MAX_RK4_STEPS = 2_000_000_000    # about 40 min of CPU at ~1.2 us a step
LOG_COLUMNS_BOUND = 40           # columns of the log (31 today), a bound for the estimate
BYTES_PER_VALUE = 8              # float64
CSV_BYTES_PER_VALUE = 25         # fixed point (csvlog): <= 19 with sign, point, comma; the 17-digit fallback 25
# Hard limit (no option lifts it), the simulator's own: RK4 steps per controller
# sample.  Beyond the caps above, --allow-large meets the simulator's hard limits
# (rotorloss.simulator.MAX_LOG_BYTES on the actual log, MAX_RK4_STEPS).
MAX_STEPS_PER_SAMPLE = 1_000_000


class LimitError(ValueError):
    """An input outside its documented range or a flight over a cap (one line)."""


@dataclass(frozen=True)
class FlightBudget:
    """What a flight will take, estimated before it runs."""

    samples: int            # controller samples (log rows - 1)
    steps_per_sample: int   # RK4 steps per controller period
    rk4_steps: int
    log_bytes: int          # the in-memory log
    csv_bytes: int          # trajectory.csv, at most

    def check(self, allow_large=False, physical_memory=None):
        """Refuse a flight over a cap (unless ``allow_large``) or over a hard limit."""
        if self.steps_per_sample > MAX_STEPS_PER_SAMPLE:
            raise LimitError(f"{self.steps_per_sample} RK4 steps per controller sample exceed the "
                             f"limit {MAX_STEPS_PER_SAMPLE} (a longer --step or a higher --rate)")
        if not allow_large:
            if self.log_bytes > MAX_LOG_BYTES:
                raise LimitError(f"the flight log would take {_size(self.log_bytes)} "
                                 f"({self.samples + 1} samples), over the {_size(MAX_LOG_BYTES)} cap: "
                                 "shorten --duration, lower --rate, or pass --allow-large")
            if self.rk4_steps > MAX_RK4_STEPS:
                raise LimitError(f"the flight would take {self.rk4_steps:.3g} RK4 steps, over the "
                                 f"{MAX_RK4_STEPS:.0e} cap: shorten --duration, lengthen --step, "
                                 "or pass --allow-large")
        memory = physical_memory if physical_memory is not None else _physical_memory()
        if memory and self.log_bytes > memory // 2:
            raise LimitError(f"the flight log would take {_size(self.log_bytes)}, more than half of "
                             f"this machine's memory ({_size(memory)}): shorten --duration or lower --rate")


def flight_budget(duration, rate_hz, step):
    """Estimate a flight's samples, RK4 steps and log size (no allocation).

    Also checks that the controller period is a whole number of RK4 steps
    (the simulator's rule) and that the flight has at least one sample.
    """
    period = 1.0 / rate_hz
    ratio = period / step
    if ratio < 1 - 1e-9:
        raise LimitError(f"--step {shown(step)} s is longer than the controller period {period:g} s (--rate)")
    steps_per_sample = round(ratio)
    if abs(ratio - steps_per_sample) > 1e-6:  # the simulator's rule, in steps
        raise LimitError(f"the controller period {period:g} s (--rate) is not a whole number of "
                         f"--step {step:.12g} s steps ({ratio:.12g} per period)")
    samples = whole_periods(duration, rate_hz)
    rows = samples + 1
    return FlightBudget(samples=samples, steps_per_sample=steps_per_sample,
                        rk4_steps=samples * steps_per_sample,
                        log_bytes=rows * LOG_COLUMNS_BOUND * BYTES_PER_VALUE,
                        csv_bytes=rows * LOG_COLUMNS_BOUND * CSV_BYTES_PER_VALUE)


def whole_periods(duration, rate_hz, option="--duration"):
    """The controller samples of a flight of ``duration`` s at ``rate_hz``.

    The world flies whole controller periods: a duration that is not a
    whole number of them (within float rounding) is refused rather than
    rounded, since every time checked against it (a failure before the end,
    say) would be checked against a flight that is not the one flown."""
    period = 1.0 / rate_hz
    periods = duration * rate_hz
    samples = round(periods)
    if samples < 1:
        raise LimitError(f"{option} {shown(duration)} s is shorter than one controller period ({period:g} s)")
    if abs(periods - samples) > 1e-6 + 1e-12 * periods:
        near = sorted({max(1, math.floor(periods)), math.ceil(periods)})
        raise LimitError(f"{option} {shown(duration)} s is {periods:.12g} controller periods of {period:g} s; "
                         f"it must be a whole number of them, e.g. "
                         + " or ".join(shown(n / rate_hz) for n in near) + " s")
    return samples


def shown(value):
    """``value`` as a message shows it: ``:g`` unless that rounds it (10000.001
    is not "10000"), then every digit."""
    text = format(value, "g")
    return text if float(text) == value else repr(float(value))


def check_range(option, value, key=None, unit=""):
    """Refuse ``value`` of ``option`` outside RANGES[key or option]."""
    lo, hi = RANGES[key or option.lstrip("-").replace("-", "_")]
    low_open = (key or option.lstrip("-").replace("-", "_")) == "duration"
    if not (math.isfinite(value) and (lo < value if low_open else lo <= value) and value <= hi):
        bracket = "(" if low_open else "["
        raise LimitError(f"{option} must be within {bracket}{lo:g}, {hi:g}]{' ' + unit if unit else ''}, "
                         f"got {shown(value)}")
    return value


def _size(n):
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if n < 1024 or unit == "EiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{n} B"
        n /= 1024


def _physical_memory():
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
