"""Run a campaign into a directory, resume it, replay one of its flights."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from . import flight as fl
from .outputs import write_outputs
from .plan import WORLD_BEFORE, CampaignError, Plan, describe_world, world_json
from .pool import run_dask, run_local
from .store import DB_NAME, Store


def _differences(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


# the options that set each field of a stored plan (what a --resume names)
_OPTION_OF = {"scenarios": "--scenario", "rotors": "--failed-rotor", "n": "--n", "seed": "--seed",
              "duration": "--duration", "dispersions": "--dispersions", "grid": "--grid",
              "design": "--vehicle", "controller": "--controller"}


def _named_differences(paths, given, stored):
    """The differing plan fields as the options a user types: a number with
    its two values (``--seed (stored 7, given 8)``), a table with its keys
    (``--vehicle (kr, name)``); the detector's entry is ``--detector``."""
    out, nested = [], {}
    for path in paths:
        top, _, rest = path.partition(".")
        if top == "dispersions" and rest.split(".")[0] == "detector":
            out.append("--detector")
        elif rest:
            nested.setdefault(top, []).append(rest.split(".")[0])
        else:
            option = _OPTION_OF.get(top, top)
            a, b = stored.get(top), given.get(top)
            out.append(f"{option} (stored {a}, given {b})" if not isinstance(a, (dict, list)) else option)
    for top, keys in nested.items():
        out.append(f"{_OPTION_OF.get(top, top)} ({', '.join(dict.fromkeys(keys))})")
    return list(dict.fromkeys(out))


def _other_world(stored):
    """'another world (...) than this build's (...)' when the stored plan's
    world is not this build's (a plan without one: the world before), else None."""
    world = stored.get("world", WORLD_BEFORE)
    if world == world_json():
        return None
    return f"another world ({describe_world(world)}) than this build's ({describe_world(world_json())})"


def check_out(out):
    """``--out`` as a directory for a campaign (not empty, not a file)."""
    if not str(out).strip():
        raise CampaignError("--out must not be empty")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out} exists and is not a directory")
    return out


def _check_new_out(out):
    """A new campaign's --out: new or empty (an existing campaign: --resume)."""
    if (out / DB_NAME).exists():
        raise CampaignError(f"{out} already holds a campaign: pass --resume to finish it, or choose "
                            "another --out")
    if out.is_dir() and any(out.iterdir()):
        raise CampaignError(f"--out {out} is not empty and holds no campaign: choose a new or empty "
                            "directory")


def open_campaign(plan, out, resume=False, overrides=None):
    """The store and the plan of DIR: a new campaign, or the stored one on ``resume``.

    A new campaign goes into a new or empty directory only; the campaign is
    locked for this process until the store is closed.  On ``resume``,
    ``plan`` (when given) must equal the stored one; ``overrides`` (Plan
    fields, e.g. from the options a command line gave) must not change it."""
    out = check_out(out)
    if resume:
        if not (out / DB_NAME).exists():
            raise CampaignError(f"--resume: {out} holds no campaign ({DB_NAME} not found)")
        with Store(out, readonly=True, validate=Plan.from_json) as look:   # compared before any write
            stored = look.plan_json()
        plan = _resumed_plan(out, stored, plan, overrides)
        _check_writable(out)
        return Store(out, lock=True, validate=Plan.from_json), plan
    _check_new_out(out)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out, create=True, lock=True)
    store.save_plan(plan.to_json())
    return store, plan


def _say(line):
    import contextlib
    with contextlib.suppress(OSError, ValueError):   # (a closed stderr says nothing)
        print(f"rotorloss: {line}", file=sys.stderr, flush=True)


def _warn_thrust_floor(plan, specs):
    """Say once, before the first flight, that the design vehicle has a thrust
    floor (design.say_thrust_floor; the true vehicles keep its f_min),
    when any flight has a failed rotor."""
    if specs and any(s != "healthy" for s in plan.scenarios):
        from ..design import say_thrust_floor
        from ..vehicle import Vehicle
        say_thrust_floor(design=Vehicle(**plan.design))


def _check_writable(out):
    """A campaign to resume stores its flights, and writes its outputs, in
    ``out``: refused before any flight when that cannot be done (a
    directory or database others own, or mounted read-only)."""
    import tempfile
    db = out / DB_NAME
    try:
        fd, probe = tempfile.mkstemp(prefix=".rotorloss-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
        with open(db, "r+b"):
            pass
    except OSError as e:
        raise CampaignError(f"--resume: cannot write in {out} ({e.strerror or e}): its flights and "
                            "outputs are stored there") from None


def _resumed_plan(out, stored, plan, overrides):
    """The stored plan of a campaign to resume, or a CampaignError when the
    given ``plan`` or ``overrides`` differ from it, or when this build flies
    another controller or world than the one that began it."""
    if stored is None:
        raise CampaignError(f"--resume: {out / DB_NAME} holds no campaign plan")
    candidate = plan
    if candidate is None and overrides:
        from dataclasses import replace
        fields = dict(overrides)
        base = Plan.from_json(stored)
        if fields.pop("detector", False):  # --detector: the detector's constant added
            from .dispersions import Dispersion
            fields["dispersions"] = {**fields.get("dispersions", base.dispersions),
                                     "detector": Dispersion("scenario", "detector", "constant", (1,))}
        elif "dispersions" in fields and "detector" in base.dispersions:
            # --dispersions without --detector: the stored campaign's detector is not compared
            fields["dispersions"] = {**fields["dispersions"], "detector": base.dispersions["detector"]}
        candidate = replace(base, **fields)
    if candidate is not None:
        skip = {"world": None, "controller_designs": None}  # (checked below, with their own message)
        given = candidate.to_json()
        diff = _differences({**given, **skip}, {**stored, **skip})
        if diff:
            raise CampaignError(f"--resume: the options differ from the stored campaign in "
                                f"{', '.join(_named_differences(diff, given, stored))}")
    plan = Plan.from_json(stored)
    diff = _differences(plan.to_json()["controller_designs"], stored.get("controller_designs"))
    if diff:
        what = (", ".join(diff) if stored.get("controller_designs") is not None
                else "not recorded by the build that began it")
        raise CampaignError(f"--resume: the campaign was flown with another '{plan.controller}' "
                            f"controller than this build's ({what}); finish it with the build "
                            "that began it")
    other = _other_world(stored)
    if other:
        raise CampaignError(f"--resume: the campaign was flown in {other}; finish it with the "
                            "build that began it")
    return plan


def _check_flyable(specs):
    """Refuse up front what this simulator cannot fly (rather than N error rows)."""
    if fl.world_support():
        return
    for spec in specs:
        if not fl.is_ideal(spec):
            raise CampaignError("this build's simulator takes no true vehicle or world yet "
                                "(true_vehicle=/world=): only [scenario] dispersions can be flown")


def _missing_dirs(out):
    """``out`` and its ancestors that do not exist yet (shallowest first, as
    ``outputs._make_parents`` lists what it made)."""
    missing = []
    p = Path(out)
    while not p.exists() and p.parent != p:
        missing.append(p)
        p = p.parent
    return missing[::-1]


def _discard_new(store, out, created_dirs):
    """Remove a new campaign that stored no flight (an error or an interrupt
    before the first one): its database, and the directories the campaign
    made, so that nothing half-written is left.  The files go while the
    campaign's lock is still held."""
    try:
        empty = not store.done()
    except Exception:
        empty = False
    if empty:
        for suffix in ("", "-wal", "-shm", "-journal"):
            (out / (DB_NAME + suffix)).unlink(missing_ok=True)
    store.close()
    if empty:
        from ..outputs import _remove_dirs
        _remove_dirs(created_dirs)   # deepest first, each only if still empty


def run_campaign(plan, out, workers=None, scheduler=None, resume=False, time_limit=300.0,
                 progress=True, figures=True, overrides=None):
    """Fly ``plan`` (or, with ``resume``, the campaign stored in ``out``) and write
    ``out/flights.csv``, ``out/summary.json`` and ``out/figures/``.

    Every flight of a new campaign is checked before anything is written
    (``checks.check_specs``: what a single ``simulate`` would refuse, the
    campaign refuses).  Returns the summary dict.  Flights already stored are
    not flown again.
    """
    from .checks import check_specs
    out = check_out(out)
    specs = None
    if not resume:
        _check_new_out(out)   # the directory first: a bad --out is refused before any planning
        plan.refuse_idle_options()
        specs = [plan.spec(k) for k in range(plan.n_flights)]
        _check_flyable(specs)
        check_specs(specs)
    created_dirs = _missing_dirs(out)
    store, plan = open_campaign(plan, out, resume, overrides=overrides)
    new_store = not resume
    try:
        done = store.done()
        if specs is None:
            specs = [plan.spec(k) for k in range(plan.n_flights) if k not in done]
            _check_flyable(specs)
        _warn_thrust_floor(plan, specs)
        if not scheduler:   # (a cluster's workers build their own, plain)
            from .training import prepare
            prepare(specs, say=_say if progress else None)
        flown = (run_dask(specs, scheduler, time_limit) if scheduler
                 else run_local(specs, workers, time_limit))
        _progress_loop(store, flown, plan.n_flights, len(done), progress)
        new_store = False
        summary = write_outputs(out, plan, store.flights(), figures=figures)
    except BaseException:
        if new_store:
            _discard_new(store, out, created_dirs)
        raise
    finally:
        store.close()
    return summary


def _progress_loop(store, flown, total, already, progress):
    from tqdm import tqdm
    ok = sum(1 for r in store.flights() if r["success"]) if already else 0
    flights = already
    errors = 0
    with tqdm(total=total, initial=already, disable=not progress, unit="flight",
              dynamic_ncols=True, desc="campaign") as bar:
        for spec, row, error, elapsed in flown:
            store.record(spec, row=row, error=error, elapsed=elapsed)
            flights += 1
            if row is not None:
                ok += bool(row["success"])
            else:
                errors += 1
            bar.update(1)
            bar.set_postfix_str(f"success {100 * ok / max(flights, 1):.1f}%" +
                                (f", {errors} errors" if errors else ""), refresh=False)


def replay(directory, k):
    """Fly flight ``k`` of the campaign in ``directory`` again with the full log.

    Returns (spec, SimulationResult); ``flight.outcome(spec, result)`` equals
    the campaign's row (status, success, metrics).
    """
    path = Path(directory) / DB_NAME
    if not path.exists():
        raise CampaignError(f"--replay: {directory} holds no campaign ({DB_NAME} not found)")
    with Store(directory, readonly=True, validate=Plan.from_json) as store:   # a replay writes nothing
        stored = store.plan_json()
        plan = Plan.from_json(stored)
        if not (isinstance(k, int) and 0 <= k < plan.n_flights):
            raise CampaignError(f"--flight {k} is not in this campaign (flights 0..{plan.n_flights - 1})")
        row = store.flight(k)
    spec = row["spec"] if row else plan.spec(k)
    if _differences(plan.to_json()["controller_designs"], stored.get("controller_designs")):
        import sys
        print(f"rotorloss: note: this build's '{plan.controller}' controller is not the one the "
              "campaign was flown with; the replay may differ from its row", file=sys.stderr)
    other = _other_world(stored)
    if other:
        import sys
        print(f"rotorloss: note: the campaign was flown in {other}; the replay may differ from its row",
              file=sys.stderr)
    return spec, fl.simulate(spec, log=True)

