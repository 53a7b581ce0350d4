"""Defaults shared by the designs and the CLI (a light module: no heavy imports)."""

DEFAULT_CROSSOVER = 30.0   # rad/s, inner loop; chosen by the crossover study (docs/inner_loop.md)
DEFAULT_RATE = 1000.0      # Hz, onboard controller rate
# the inner loops' names (Simulator(inner=...) -> the design's name)
INNER_LOOP_NAMES = {"full": "glover-mcfarlane", "parked": "parked-rotor"}
