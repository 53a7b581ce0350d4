"""rotorloss: flight control of a quadrotor after the loss of one rotor.

Lanzon, Freddi & Longhi, "Flight Control of a Quadrotor Vehicle Subsequent
to a Rotor Failure", JGCD 37(2), 2014.  The control laws are derived in
derive/ (SymPy), generated as C in generated/ (CasADi) and loaded here.
"""
from ._lazy import lazy_names

# imported when first asked for: ``import rotorloss`` itself stays light
_EXPORTS = {"Vehicle": "vehicle", "VehicleError": "vehicle", "PARAMETER_TABLE": "vehicle",
            "FailureCase": "failure_case", "plant": "failure_case"}

__all__ = list(_EXPORTS)
__version__ = "0.1.0"
__getattr__, __dir__ = lazy_names(__name__, _EXPORTS, globals())
