"""rotorloss: flight control of a quadrotor after the loss of one rotor.

Lanzon, Freddi & Longhi, "Flight Control of a Quadrotor Vehicle Subsequent
to a Rotor Failure", JGCD 37(2), 2014.  The control laws are derived in
derive/ (SymPy), generated as C in generated/ (CasADi) and loaded here.
"""
import importlib

# imported when first asked for (PEP 562): ``import rotorloss`` itself stays
# light, so that the command line can install its signal handlers before
# numpy loads (rotorloss._start)
_EXPORTS = {"Vehicle": "vehicle", "VehicleError": "vehicle", "PARAMETER_TABLE": "vehicle",
            "FailureCase": "failure_case", "plant": "failure_case"}

__all__ = list(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:   # a submodule, as an eager import would have left it (rotorloss.vehicle, ...)
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
