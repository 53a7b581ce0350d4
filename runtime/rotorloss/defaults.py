"""Defaults shared by the designs and the CLI (a light module: no heavy imports)."""
import math

DEFAULT_CROSSOVER = 30.0   # rad/s, inner loop; chosen by the crossover study (docs/inner_loop.md)
DEFAULT_RATE = 1000.0      # Hz, onboard controller rate
PARKED_PREWARP = 10.0      # rad/s: the parked-rotor loop's Tustin prewarp (its crossover region)
MAX_DEFAULT_STEP = 1e-3    # s: the default RK4 step is the controller period, at most this
                           # (the motors are exact in time: docs/world.md, the integration study)


def default_step(rate_hz):
    """The default RK4 step for a controller at ``rate_hz``: its period, cut
    into the fewest whole steps of at most MAX_DEFAULT_STEP (1 ms at 1 kHz)."""
    period = 1.0 / rate_hz
    return period / max(1, math.ceil(period / MAX_DEFAULT_STEP - 1e-9))
# the inner loops' names (Simulator(inner=...) -> the design's name)
INNER_LOOP_NAMES = {"full": "glover-mcfarlane", "parked": "parked-rotor"}


def check_rate(rate_hz, crossover):
    """Refuse a controller rate slower than ten times the inner loop's
    crossover (rad/s), the rule of its discretization (Tustin, prewarped
    there): cheap, so the command line says it before any design work."""
    if 2 * math.pi * rate_hz < 10 * crossover:
        need = math.ceil(10 * crossover / (2 * math.pi) * 10) / 10   # rounded up: the rate named passes
        raise ValueError(f"controller rate {rate_hz:g} Hz is slower than 10x the crossover "
                         f"({crossover:g} rad/s needs >= {need:g} Hz)")


def check_flight_rate(rate_hz, crossover=PARKED_PREWARP):
    """The rate rules of a flown controller, before any design work: the
    inner loop's (:func:`check_rate`; the parked-rotor loop's prewarp unless
    another crossover is flown) and the outer loop's weight estimate
    (``OuterLoopDesign.check_rate``)."""
    check_rate(rate_hz, crossover)
    from .outer_design import OuterLoopDesign
    OuterLoopDesign().check_rate(rate_hz)
