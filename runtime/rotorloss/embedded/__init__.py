"""Helpers of the exported firmware bundle: C initializers of the baked
design (cinit), the ARM toolchain and QEMU (toolchain), recorded flights
for replays (replay)."""
