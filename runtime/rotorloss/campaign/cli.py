"""``rotorloss campaign``: ``register(subparsers)`` adds the command, ``run(args)`` runs it.

Bad input raises :class:`CampaignError` / :class:`DispersionError` (both
ValueError: one line, exit 2 in ``rotorloss.cli.main``).  Also runnable on
its own: ``python -m rotorloss.campaign ...``.
"""
from __future__ import annotations

import sys

from ..cliargs import positive_arg, text_arg, whole_arg
from .dispersions import PRESET_DIR, load, parse_grid
from ..outer_design import CONTROLLERS
from .plan import ROTORS, SCENARIOS, CampaignError, Plan, vehicle_mapping

DEFAULTS = {"scenario": "failure", "failed_rotor": "all", "n": 1000, "dispersions": "tolerance10",
            "seed": 7, "duration": 60.0}


MAX_WORKERS = 256   # local worker processes: more would only exhaust the machine


def register(subparsers):
    """Add ``campaign`` to a ``rotorloss`` subparsers object."""
    p = subparsers.add_parser(
        "campaign", help="Monte Carlo campaign: many flights on dispersed vehicles and worlds",
        description="Fly N flights per failed rotor and scenario, each with its own draw of the true "
                    "vehicle, world and scenario; store them as they finish (DIR/campaign.sqlite) and "
                    "write DIR/flights.csv, DIR/summary.json and DIR/figures/.")
    p.add_argument("--scenario", metavar="S",
                   help=f"{'|'.join(SCENARIOS)}, or several comma-separated (default {DEFAULTS['scenario']})")
    p.add_argument("--failed-rotor", dest="failed_rotor", metavar="all|J",
                   help="all, one rotor 1..4, or several comma-separated (default all)")
    p.add_argument("--n", type=whole_arg("--n", 1), metavar="N",
                   help="flights per failed rotor and scenario (with --grid: per grid point; "
                        f"default {DEFAULTS['n']}, with --grid 1)")
    p.add_argument("--dispersions", metavar="FILE|PRESET", type=text_arg("--dispersions"),
                   help="dispersion TOML file or preset: "
                        f"{', '.join(sorted(f.stem for f in PRESET_DIR.glob('*.toml')))} "
                        f"(default {DEFAULTS['dispersions']})")
    p.add_argument("--grid", action="append", metavar="KEY=LO:HI:N",
                   help="fly a map over KEY instead of drawing it (repeatable)")
    p.add_argument("--seed", type=whole_arg("--seed", 0), metavar="S", help=f"default {DEFAULTS['seed']}")
    p.add_argument("--duration", type=positive_arg("--duration"), metavar="S",
                   help=f"seconds per flight (default {DEFAULTS['duration']:g})")
    p.add_argument("--vehicle", metavar="FILE", type=text_arg("--vehicle"),
                   help="design vehicle TOML (default: the paper's)")
    p.add_argument("--workers", type=whole_arg("--workers", 1, MAX_WORKERS), metavar="N",
                   help=f"local worker processes (default: all cores; at most {MAX_WORKERS})")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="fly on a dask.distributed cluster")
    p.add_argument("--time-limit", dest="time_limit", type=positive_arg("--time-limit"), default=300.0,
                   metavar="S", help="wall time after which a flight is recorded as an error (default 300)")
    p.add_argument("--detector", action="store_true",
                   help="failure scenario: the onboard detector decides the hand-over (the drawn "
                        "detect_delay is not used); default: the report after detect_delay")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="robust: the controller's defaults; fixed: one inner-loop design, before "
                        "the hover-spin scheduling; legacy: the design before the robustness "
                        "campaigns (docs/robustness.md)")
    p.add_argument("--resume", action="store_true", help="finish the campaign stored in --out")
    p.add_argument("--no-figures", dest="no_figures", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", metavar="DIR", required=True)
    p.set_defaults(func=run)
    return p


def _list(text, known, what):
    if text == "all":
        return list(known)
    out = []
    for part in text.split(","):
        part = part.strip()
        value = int(part) if part.isascii() and part.isdigit() else part   # (not "１", not "٢")
        if value not in known:
            raise CampaignError(f"{what} must be {', '.join(map(str, known))} or all, got {part!r}")
        if value not in out:
            out.append(value)
    return out


def _given(args):
    return {k: getattr(args, k) for k in ("scenario", "failed_rotor", "n", "dispersions", "seed",
                                         "duration") if getattr(args, k) is not None}


def resume_overrides(args):
    """On --resume: the Plan fields of the options given (only those are
    compared with the stored campaign; the others are the stored ones)."""
    g = _given(args)
    o = {}
    if "scenario" in g:
        o["scenarios"] = _list(g["scenario"], SCENARIOS, "--scenario")
    if "failed_rotor" in g:
        o["rotors"] = _list(str(g["failed_rotor"]), ROTORS, "--failed-rotor")
    for k in ("n", "seed"):
        if k in g:
            o[k] = g[k]
    if "duration" in g:
        o["duration"] = float(g["duration"])
    if "dispersions" in g:
        o["dispersions"] = load(g["dispersions"])
    if args.detector:
        o["detector"] = True   # the stored dispersions (or the given ones) with the detector's
    if args.grid:
        o["grid"] = [parse_grid(t) for t in args.grid]
    if args.vehicle:
        from ..vehicle import Vehicle
        o["design"] = vehicle_mapping(Vehicle.from_toml(args.vehicle))
    if args.controller:
        o["controller"] = args.controller
    return o


def plan_from_args(args):
    """The Plan the options describe (None on --resume: see ``resume_overrides``)."""
    if args.resume:
        return None
    given = _given(args)
    o = {**DEFAULTS, **given}
    if args.grid and "n" not in given:
        o["n"] = 1
    from ..vehicle import Vehicle
    design = Vehicle.from_toml(args.vehicle) if args.vehicle else Vehicle.paper()
    dispersions = load(o["dispersions"])
    if getattr(args, "detector", False):
        from .dispersions import Dispersion
        dispersions["detector"] = Dispersion("scenario", "detector", "constant", (1,))
    return Plan(scenarios=_list(o["scenario"], SCENARIOS, "--scenario"),
                rotors=_list(str(o["failed_rotor"]), ROTORS, "--failed-rotor"),
                n=o["n"], seed=o["seed"], duration=float(o["duration"]),
                dispersions=dispersions, controller=args.controller or "robust", grid=[parse_grid(g) for g in args.grid or []],
                design=vehicle_mapping(design))


def run(args):
    """Run ``rotorloss campaign`` (exit code 0; bad input raises ValueError subclasses)."""
    if args.scheduler is not None and not args.scheduler.strip():
        raise CampaignError("--scheduler needs an address, e.g. tcp://127.0.0.1:8786")
    plan = plan_from_args(args)
    overrides = resume_overrides(args) if args.resume else None
    if args.scheduler and args.workers:
        raise CampaignError("--workers is for the local pool; with --scheduler the cluster decides")
    from .runner import run_campaign
    summary = run_campaign(plan, args.out, workers=args.workers, scheduler=args.scheduler,
                           resume=args.resume, time_limit=args.time_limit, progress=not args.quiet,
                           figures=not args.no_figures, overrides=overrides)
    _print(summary, args.out)
    return 0


def _print(summary, out):
    c = summary["campaign"]
    print(f"{c['stored']} of {c['flights']} flights stored, {c['errors']} errors; results in {out}")
    for s, rotors in summary["success"].items():
        cells = []
        for j, e in rotors.items():
            rate = "-" if e["rate"] is None else f"{100 * e['rate']:.1f}%"
            lo, hi = e["wilson95"]
            cells.append(f"rotor {j}: {rate} of {e['n']} [{100 * lo:.1f}, {100 * hi:.1f}]")
        print(f"  {s:<8} " + "; ".join(cells))
        top = [e for e in summary["ranking"].get(s, [])[:3] if round(e["mutual_information_bits"], 3) > 0]
        if top:
            print("           matters most: " + ", ".join(
                f"{e['quantity']} ({e['mutual_information_bits']:.3f} bit)" for e in top))
        elif summary["ranking"].get(s):
            print("           matters most: nothing measurable (no drawn quantity tells the "
                  "unsuccessful flights apart)")


def main(argv=None):
    """``python -m rotorloss.campaign ...``: ``rotorloss campaign ...`` itself,
    through the same command line (its parser, one-line errors, exit codes
    and signal handling); a leading ``campaign`` is optional."""
    from .. import cli
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] != "campaign":
        args = ["campaign", *args]
    if argv is None:   # as the program: the CLI's own handling of SIGINT/SIGTERM
        sys.argv = [sys.argv[0], *args]
        return cli.main()
    return cli.main(args)
