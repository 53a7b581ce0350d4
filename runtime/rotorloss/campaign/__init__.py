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
from .._lazy import lazy_names

# imported when first asked for, so that ``python -m rotorloss.campaign``
# installs its signal handlers before numpy loads
_EXPORTS = {"dispersions": None, "CampaignError": "plan", "Plan": "plan", "replay": "runner",
            "run_campaign": "runner"}
__getattr__, __dir__ = lazy_names(__name__, _EXPORTS, globals())

__all__ = ["CampaignError", "Plan", "dispersions", "replay", "run_campaign"]
