"""Symbolic derivation of the rotor-failure control laws (SymPy).

Lanzon, Freddi & Longhi, "Flight Control of a Quadrotor Vehicle Subsequent to
a Rotor Failure", JGCD 37(2), 2014.  Nothing in here is transcribed from the
paper's printed law: the model (Eq. 3, with the errata of
docs/derivation.md) and the allocation (Eq. 4) are the only inputs, and
everything else is computed for a failed rotor j in {1, 2, 3, 4}.

Data path: model -> failure -> linearization -> casadi_bridge -> codegen.
"""
