"""Defaults shared by the designs and the CLI (a light module: no heavy imports)."""

DEFAULT_CROSSOVER = 30.0   # rad/s, inner loop; chosen by the crossover study (docs/inner_loop.md)
DEFAULT_RATE = 1000.0      # Hz, onboard controller rate
