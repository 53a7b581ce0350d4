"""rotorloss: flight control of a quadrotor after the loss of one rotor.

Lanzon, Freddi & Longhi, "Flight Control of a Quadrotor Vehicle Subsequent
to a Rotor Failure", JGCD 37(2), 2014.  The control laws are derived in
derive/ (SymPy), generated as C in generated/ (CasADi) and loaded here.
"""
from .vehicle import Vehicle, VehicleError, PARAMETER_TABLE
from .failure_case import FailureCase, plant

__all__ = ["Vehicle", "VehicleError", "PARAMETER_TABLE", "FailureCase", "plant"]
__version__ = "0.1.0"
