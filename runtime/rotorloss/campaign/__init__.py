"""Monte Carlo campaigns: how robust is the rotor-failure controller?

The controller is designed once, on the design vehicle; each flight draws
its own true vehicle, world (motors, sensors) and scenario from a dispersion
file (:mod:`.dispersions`), keyed by (seed, draw index) only (:mod:`.plan`).
Flights run on a local process pool or a dask.distributed cluster
(:mod:`.pool`), are stored one SQLite row each as they finish
(:mod:`.store`), and are reduced to success rates with Wilson intervals, a
ranking of the quantities by their information on the outcome, and figures
(:mod:`.analysis`, :mod:`.figures`, :mod:`.outputs`).

    from rotorloss.campaign import Plan, run_campaign, replay, dispersions
    plan = Plan(scenarios=["failure"], rotors=[2], n=100, seed=7, duration=60.0,
                dispersions=dispersions.load("tolerance10"))
    summary = run_campaign(plan, "out/campaign")
    spec, result = replay("out/campaign", 17)     # flight 17 again, full log
"""
import importlib

# imported when first asked for (PEP 562), so that ``python -m
# rotorloss.campaign`` installs its signal handlers before numpy loads
_EXPORTS = {"dispersions": None, "CampaignError": "plan", "Plan": "plan", "replay": "runner",
            "run_campaign": "runner"}


def __getattr__(name):
    if name in _EXPORTS:
        module = importlib.import_module(f".{_EXPORTS[name] or name}", __name__)
        value = module if _EXPORTS[name] is None else getattr(module, name)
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

__all__ = ["CampaignError", "Plan", "dispersions", "replay", "run_campaign"]
