"""Defaults shared by the designs and the CLI (a light module: no heavy imports)."""
import math

DEFAULT_CROSSOVER = 30.0   # rad/s, inner loop; chosen by the crossover study (docs/inner_loop.md)
DEFAULT_RATE = 1000.0      # Hz, onboard controller rate
MAX_DEFAULT_STEP = 1e-3    # s: the default RK4 step is the controller period, at most this
                           # (the motors are exact in time: docs/world.md, the integration study)


def default_step(rate_hz):
    """The default RK4 step for a controller at ``rate_hz``: its period, cut
    into the fewest whole steps of at most MAX_DEFAULT_STEP (1 ms at 1 kHz)."""
    period = 1.0 / rate_hz
    return period / max(1, math.ceil(period / MAX_DEFAULT_STEP - 1e-9))
# the inner loops' names (Simulator(inner=...) -> the design's name)
INNER_LOOP_NAMES = {"full": "glover-mcfarlane", "parked": "parked-rotor"}
