"""The profile-guided flight library (native.build_profiled_flight_library):
its training run, and when a campaign builds it.

``python -m rotorloss.campaign.training`` flies the training flights with the
flight library that ``$ROTORLOSS_FLIGHT_LIBRARY`` names (the instrumented
build); its exit writes the profile.  They are short campaign flights of the
kinds campaigns fly, in the lanes: the failure scenario with the report and
with the detector, and the outer scenario, every failed rotor, the
tolerance10 preset; then two of them alone (metrics only) and one with the
full log, as ``simulate`` flies.  The profile decides only how the code is laid out,
never what it computes.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# a campaign of at least this much flight (s, over its flights) builds the
# profile-guided library when the cache has none: ~10 s once per machine,
# against a few per cent of the flights' time (docs/world.md); a smaller
# campaign flies the plain build (the same bits)
BUILD_FROM_FLOWN_S = 20000.0
TRAINING_TIMEOUT_S = 600.0
TRAINING_DURATION_S = 20.0


def training_specs():
    """The training flights (campaign specs)."""
    from . import dispersions as dsp
    from .dispersions import Dispersion
    from .plan import Plan
    specs = []
    for scenario, detector in (("failure", False), ("failure", True), ("outer", False)):
        disp = dsp.load("tolerance10")
        if detector:
            disp = {**disp, "detector": Dispersion("scenario", "detector", "constant", (1,))}
        plan = Plan(scenarios=[scenario], rotors=[1, 2, 3, 4], n=1, seed=7, duration=TRAINING_DURATION_S,
                    dispersions=disp)
        specs += [plan.spec(k) for k in range(plan.n_flights)]
    return specs


def train(library):
    """Fly the training flights with ``library`` in a process of their own
    (the profile is written at its exit): True when they flew."""
    from .. import native
    from .pool import WORKER_THREADS
    env = {**os.environ, **{k: v for k, v in WORKER_THREADS.items() if k not in os.environ},
           native.FLIGHT_LIBRARY_ENV: str(library),
           "PYTHONPATH": os.pathsep.join([str(native.PACKAGE_DIR.parent),
                                          *filter(None, [os.environ.get("PYTHONPATH")])])}
    try:   # (in the build's directory: nothing lands in the campaign's, nothing there shadows the package)
        proc = native.run_group([sys.executable, "-m", __name__], env=env, timeout=TRAINING_TIMEOUT_S,
                                stdin=subprocess.DEVNULL, cwd=str(Path(library).parent))
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0


def prepare(specs, say=None):
    """Before a local campaign flies ``specs``: build the profile-guided flight
    library when they are long enough to pay for it and the cache has none
    (``say(line)`` is told first).  Its workers then load it
    (native.build_flight_library takes it from the cache).  Returns its path,
    or None (the plain build flies)."""
    from .. import native
    flown = sum(float(s.get("duration", 0.0)) for s in specs)
    try:
        path = native.profiled_flight_library_path("double")
    except Exception:   # (no generated code: the flights say so themselves)
        return None
    if path is None:
        return None
    if native.profiled_ready(path):
        return path
    if flown < BUILD_FROM_FLOWN_S or native.profile_failed_path(path).exists() \
            or not native.is_gcc(native.find_compiler()):
        return None
    if say:
        say("building the profile-guided flight library (once per machine, about 10 s)")
    try:
        return native.build_profiled_flight_library(train, "double")
    except Exception:   # (an unwritable cache, say): the plain build flies, the same bits
        return None


def main():
    from .. import native
    from .flight import fly, fly_batch, simulate
    if not os.environ.get(native.FLIGHT_LIBRARY_ENV):
        print(f"rotorloss: error: set {native.FLIGHT_LIBRARY_ENV} to the flight library to train",
              file=sys.stderr)
        return 2
    specs = training_specs()
    lanes = native.flight_library("double").lanes
    for j in range(0, len(specs), lanes):
        for flight, kind, payload in fly_batch(specs[j:j + lanes]):
            if kind != "ok":
                print(f"rotorloss: error: training flight {flight}: {payload}", file=sys.stderr)
                return 1
    # and alone (a campaign's lanes of one, ``simulate``): metrics only, then the full log
    for spec in (specs[0], specs[len(specs) // 3]):
        fly(spec)
    simulate(specs[0], log=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
