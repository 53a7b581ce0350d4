"""rotorloss command line: `rotorloss info|design|simulate ...`.

Exit codes (docs/guarantees.md): 0 done; 3 the flight ended in lost_control
or crashed (what was flown is written); 2 bad input (one line on stderr, no
traceback, nothing written); 130 SIGINT, 143 SIGTERM (one line, nothing
left behind); 141 stdout closed early (a pipe into ``head``: quiet); 1 an
internal error (one line; ROTORLOSS_DEBUG=1 shows the traceback).

Every input is checked (type, finiteness, documented range, the work and
memory of the flight) before anything heavy runs; outputs go through
``outputs.staged_directory`` (all or nothing).
"""
from __future__ import annotations

if __name__ == "__main__":  # python -m rotorloss.cli: signals answered before the imports below
    from rotorloss._start import install as _install_early_handlers
    _install_early_handlers()

import argparse
from pathlib import Path
import contextlib
import math
import os
import signal
import sys
import threading
import time
import warnings

from .cliargs import (STATE_KEYS, Parser, UsageError, check_initial_altitude, join_negative_values, nonneg_arg,
                      rotor_or_all_arg,
                      number_arg, parse_initial, parse_target, positive_arg, rotor_arg, text_arg, whole_arg)
from .limits import LimitError, flight_budget
from .vehicle import Vehicle, VehicleError

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_FLIGHT_FAILED = 0, 1, 2, 3
EXIT_SIGPIPE, EXIT_SIGINT, EXIT_SIGTERM = 128 + 13, 128 + 2, 128 + 15


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like SIGINT's KeyboardInterrupt (so whatever stops on
    KeyboardInterrupt, such as the simulator's worker, stops on it too)."""


class _Parser(Parser):
    """Every command's parser: one-line errors, and each option it is given
    recorded in ``args.given`` (so that one given twice is refused, and
    `simulate --replay` can refuse the flight options)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        _record_given_options(self)

    def error(self, message):  # one line, exit 2 (argparse prints usage too)
        raise UsageError(message)


def _recording(action_class):
    """``action_class`` that also notes, in ``namespace.given``, each option the
    command line gives (in the order given): a default and a value given equal
    to it then look different, which `simulate --replay` needs to refuse every
    option that does not apply."""
    class Recording(action_class):
        def __call__(self, parser, namespace, values, option_string=None):
            given = dict(getattr(namespace, "given", None) or {})
            if self.dest in given:   # the last one would silently win
                raise UsageError(f"{option_string} is given twice" if option_string == given[self.dest]
                                 else f"{given[self.dest]} and {option_string} are the same option")
            super().__call__(parser, namespace, values, option_string)
            given[self.dest] = option_string
            namespace.given = given
    Recording.__name__ = f"Recording{action_class.__name__}"
    return Recording


def _record_given_options(parser):
    """Every option added to ``parser`` from now on records itself (``_recording``)."""
    for name in (None, "store", "store_true"):
        parser.register("action", name, _recording(parser._registry_get("action", name)))
    parser.set_defaults(given={})


# -- inputs ----------------------------------------------------------------------

def load_vehicle(path):
    return Vehicle.from_toml(path) if path else Vehicle.paper()


def _overrides(args):
    return {k: getattr(args, k) for k in ("f_min", "f_max", "rate_limit") if getattr(args, k, None) is not None}


def vehicle_from_args(args, path=None):
    """The vehicle of ``path`` (default --vehicle) with the actuator overrides."""
    vehicle = load_vehicle(path if path is not None else args.vehicle)
    ov = _overrides(args)
    return vehicle.replace(**ov) if ov else vehicle


def _apply(base, overrides):
    import numpy as np
    x = np.array(base, dtype=float)
    for k, v in overrides.items():
        x[STATE_KEYS.index(k)] = v
    return x


def _out_dir(args, default):
    from . import outputs
    return outputs.check_out(args.out if args.out is not None else default, args.force)


# -- commands --------------------------------------------------------------------

def controllability_matrix(A, B):
    """[B, A B, ..., A^(n-1) B] (numpy only: `info` does not import
    python-control and SciPy, which take about a second to load)."""
    import numpy as np
    blocks = [np.asarray(B, dtype=float)]
    for _ in range(np.shape(A)[0] - 1):
        blocks.append(np.asarray(A, dtype=float) @ blocks[-1])
    return np.hstack(blocks)


def cmd_info(args):
    import numpy as np
    from .failure_case import FailureCase
    vehicle = load_vehicle(args.vehicle)
    case = FailureCase(args.failed_rotor, vehicle)
    A, B, C = case.linearization()
    rank = np.linalg.matrix_rank(controllability_matrix(A, B))
    eig = np.linalg.eigvals(A)
    with np.printoptions(precision=5, suppress=True, linewidth=110):
        print(vehicle.describe())
        print(f"\nfailed rotor {case.rotor}: inputs u = ({', '.join(case.input_names)}), "
              f"backend {case.library.backend}")
        print(f"spinning hover: r_bar = {case.r_bar:+.6f} rad/s, u_eq = {case.u_eq}")
        print(f"hover thrusts f = {case.allocation(case.u_eq)} N")
        print(f"\nA_r (Eq. 26a) =\n{A}\nB_r (Eq. 26b) =\n{B}\nC_r =\n{C}")
        print(f"\neig(A_r) = {eig}")
        print(f"controllable: {rank == A.shape[0]} (rank {rank} of {A.shape[0]})")
    return EXIT_OK


def _print_report(rep):
    fmt = lambda xs: ", ".join("-" if x is None or not math.isfinite(x) else f"{x:.3g}" for x in xs)
    print(f"failed rotor {rep['failed_rotor']}: Glover-McFarlane inner loop, "
          f"crossover target {rep['crossover_target']:g} rad/s")
    print(f"  gamma_min = {rep['gamma_min']:.4f}   gamma = {rep['gamma']:.4f}   "
          f"emax = {1 / rep['gamma_min']:.4f}")
    print(f"  achieved crossover (phi, theta, r loops): {fmt(rep['crossover_achieved'])} rad/s")
    print(f"  gain margins  (loop at a time): {fmt(rep['gain_margin_db'])} dB")
    print(f"  phase margins (loop at a time): {fmt(rep['phase_margin_deg'])} deg")
    print(f"  b(Gs, Ks) = {rep['b_shaped']:.4f}   b(G, K) = {rep['b_plant']:.3g} (physical units)")
    print(f"  peak |S| = {rep['peak_S']:.3f}   peak |T| = {rep['peak_T']:.3f}  (scaled loop)")
    print(f"  cond W1(j wc), thrust units = {rep['cond_W1_thrust_units']:.2f}   "
          f"controller order {rep['controller_order']}   closed loop stable: {rep['closed_loop_stable']}")


def _print_parked_report(rep):
    print(f"failed rotor {rep['failed_rotor']}: parked-rotor inner loop (outer and failure scenarios), "
          f"scheduled on the hover spin at rho = {', '.join(f'{r:g}' for r in rep['schedule'])}")
    print(f"  moving between neighbours at rho = {', '.join(f'{b:g}' for b in rep['schedule_bounds'])} "
          f"(+- {rep['schedule_hysteresis']:g})")
    print(f"  input directions S (columns; the opposite rotor stays at 0 N): {rep['input_directions_S']}")
    for d in rep["scheduled"]:
        print(f"  rho {d['rho']:<5g} r_bar {d['r_bar']:+.4f} rad/s   gamma_min = {d['gamma_min']:.4f}   "
              f"gamma = {d['gamma']:.4f}   b(Gs, Ks) = {d['b_shaped']:.4f}   slowest pole "
              f"{d['slowest_pole']:.3f} rad/s   stable: {d['closed_loop_stable']}")
    print(f"  controller order {rep['controller_order']} per design; design.json's top level and "
          f"singular_values.png are of rho = {rep['rho']:g}")


def _scheduled_parked_designs(vehicle, rotor):
    """The parked-rotor designs the controller flies (the default schedule on
    the hover spin, design.scheduled_vehicle), and a report: the home design's,
    with every scheduled design's margins under ``scheduled``."""
    from .design import home_index, scheduled_vehicles
    from .failure_case import FailureCase
    from .inner_design import design_parked_rotor_loop
    from .outer_design import OuterLoopDesign
    o = OuterLoopDesign()
    scales = o.gyro_scales()
    designs = [(rho, g, design_parked_rotor_loop(FailureCase(rotor, v), gyroscopic=o.gyroscopic, gyro_scale=g))
               for rho, g, v in zip(o.schedule, scales, scheduled_vehicles(vehicle, o.schedule))]
    home_rho, _g, home = designs[home_index(o.schedule)]
    rep = dict(home.report(), rho=home_rho, schedule=list(o.schedule), gyroscopic=o.gyroscopic,
               gyro_scale=list(scales), schedule_bounds=list(o.schedule_thresholds()),
               schedule_hysteresis=o.schedule_hysteresis)
    rep["scheduled"] = [dict(d.report(), rho=rho, r_bar=d.case.r_bar, gyro_scale=g) for rho, g, d in designs]
    return home, rep


def cmd_design(args):
    from .defaults import DEFAULT_CROSSOVER, PARKED_PREWARP, check_rate
    parked = args.loop == "parked"
    if parked and args.crossover is not None:
        raise UsageError("--crossover belongs to --loop full (the parked-rotor loop has its own design)")
    crossover = DEFAULT_CROSSOVER if args.crossover is None else args.crossover
    check_rate(args.rate, PARKED_PREWARP if parked else crossover)   # before the design work
    out = _out_dir(args, f"out/design-rotor{args.failed_rotor}" + ("-parked" if parked else ""))
    vehicle = vehicle_from_args(args)

    from . import outputs
    from .failure_case import FailureCase
    from .inner_design import design_inner_loop
    case = FailureCase(args.failed_rotor, vehicle)
    if parked:
        design, rep = _scheduled_parked_designs(vehicle, args.failed_rotor)
    else:
        design = design_inner_loop(case, crossover)
        rep = design.report()
    design.discretize(args.rate)  # rate check before writing anything
    # what it was designed for: the vehicle (with its actuator options) and the
    # rate its discretization was checked at (the loop itself is continuous)
    record = {"rate_hz": args.rate,
              "vehicle": {k: getattr(vehicle, k) for k in vehicle.__dataclass_fields__}}
    with outputs.staged_directory(out, force=args.force) as tmp:
        outputs.write_json(outputs.finite_or_none({**rep, **record}), tmp / "design.json")
        outputs.plot_singular_values(design, tmp / "singular_values")
    from .design import say_thrust_floor
    say_thrust_floor(design=vehicle)
    (_print_parked_report if parked else _print_report)(rep)
    print(f"wrote {out}/design.json, {out}/singular_values.png (.svg)")
    return EXIT_OK


def _check_simulate(args):
    """Every cheap check of `simulate`, before any import of the simulator."""
    scen = args.scenario
    if scen != "failure" and (args.fail_at is not None or args.detect_delay is not None):
        raise UsageError("--fail-at and --detect-delay belong to --scenario failure")
    if scen == "inner" and args.target is not None:
        raise UsageError("--target needs --scenario outer, failure or healthy (the inner loop holds "
                         "no position)")
    if scen != "inner" and args.loop != "parked":
        raise UsageError(f"--loop full belongs to --scenario inner (--scenario {scen} flies the "
                         "parked-rotor inner loop)")
    if args.crossover is not None and args.loop != "full":
        raise UsageError("--crossover belongs to --loop full (the parked-rotor loop, which flies "
                         "every scenario, has its own design)")
    target = parse_target(args.target) if args.target is not None else None
    overrides = parse_initial(args.initial) if args.initial is not None else {}
    check_initial_altitude(overrides, scen)
    fail_at = 2.0 if args.fail_at is None else args.fail_at
    delay = args.detect_delay          # None: the onboard detector decides
    if scen == "failure" and fail_at + (delay or 0.0) >= args.duration:
        raise UsageError(f"--fail-at {fail_at:g} s" + (f" + --detect-delay {delay:g} s" if delay else "")
                         + f" is not before the end of the flight (--duration {args.duration:g} s)")
    from .defaults import DEFAULT_CROSSOVER, PARKED_PREWARP, check_flight_rate
    if args.loop == "full" and args.crossover is None:
        args.crossover = DEFAULT_CROSSOVER
    check_flight_rate(args.rate, PARKED_PREWARP if args.loop == "parked" else args.crossover)
    if args.step is None:
        from .defaults import default_step
        args.step = default_step(args.rate)
    flight_budget(args.duration, args.rate, args.step).check(allow_large=args.allow_large)
    return target, overrides, fail_at, delay


def load_world(path):
    """The world TOML of `--world` (motors and sensors), checked key by key."""
    from .simulator import WORLD_KEYS
    from .tomlfile import load_toml
    data = load_toml(path, "world file", UsageError)
    known = [k for k in WORLD_KEYS if k != "fail_fraction"]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise UsageError(f"world file {path}: unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}")
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise UsageError(f"world file {path}: {k} must be a number, got {v!r}")
    return data


def cmd_simulate(args):
    if args.replay is not None or args.flight is not None:
        return cmd_replay(args)
    # all input checks first: bad input fails fast, before the heavy imports
    scen = args.scenario
    if args.failed_rotor is None:
        if scen != "healthy":
            raise UsageError("--failed-rotor J is required (1, 2, 3, 4 or all)")
        args.failed_rotor = 1
    target, overrides, fail_at, delay = _check_simulate(args)
    world_values = load_world(args.world) if args.world else {}
    rotors = (1, 2, 3, 4) if args.failed_rotor == "all" else (args.failed_rotor,)
    out = _out_dir(args, f"out/{scen}-rotor{args.failed_rotor}")
    vehicle = vehicle_from_args(args)
    true_vehicle = vehicle_from_args(args, args.true_vehicle) if args.true_vehicle else vehicle
    flights = _fly_rotors(args, rotors, vehicle, true_vehicle, world_values, target, overrides,
                          fail_at, delay)
    from . import outputs
    if len(rotors) == 1:
        case, result, summary = flights[0]
        _write_flight(args, out, result, summary, scen)
    else:
        with outputs.staged_directory(out, force=args.force) as tmp:
            for case, result, summary in flights:
                _write_flight_files(args, tmp / f"rotor{case.rotor}", result, summary, scen)
            combined = {"scenario": scen, "rotors": {str(c.rotor): s for c, _r, s in flights}}
            outputs.write_json(combined, tmp / "summary.json")
            if not args.no_plots:
                outputs.plot_comparison([r for _c, r, _s in flights], tmp / "comparison")
    if scen != "healthy":
        from .design import say_thrust_floor
        say_thrust_floor(design=vehicle, true=true_vehicle if args.true_vehicle else None)
    for case, result, summary in flights:
        _print_flight(summary, case, scen, fail_at, delay)
    if len(rotors) > 1:
        _print_table(flights, scen)
    print(f"  controller designed on vehicle {vehicle.name!r}, plant flies {true_vehicle.name!r}, "
          f"onboard controller in {args.precision}")
    what = "rotor1..4/, summary.json" + ("" if args.no_plots else ", comparison.png") if len(rotors) > 1 \
        else "trajectory.csv, summary.json" + ("" if args.no_plots else ", figures")
    print(f"wrote {out}/{what}")
    return EXIT_OK if all(r.status == "ok" for _c, r, _s in flights) else EXIT_FLIGHT_FAILED


def _fly_rotors(args, rotors, vehicle, true_vehicle, world_values, target, overrides, fail_at, delay):
    """Fly one scenario for each rotor (in threads: the C world releases the GIL)."""
    from concurrent.futures import ThreadPoolExecutor
    from . import scenarios as sc
    from .failure_case import FailureCase
    from .simulator import ConfigError, Simulator
    scen = args.scenario

    def fly(rotor):
        case = FailureCase(rotor, vehicle)
        base = sc.inner_initial_state(case) if scen in ("inner", "outer") else sc.failure_initial_state()
        x0 = _apply(base, overrides)
        kw = {"true_vehicle": true_vehicle, "precision": args.precision, "world": world_values}
        try:
            if scen == "inner":
                crossover = args.crossover if args.loop == "full" else None
                sim = Simulator(case, crossover=crossover, inner=args.loop, rate_hz=args.rate,
                                dt=args.step, **kw)
            else:
                sim = sc.outer_simulator(case, rate_hz=args.rate, dt=args.step, **kw)
        except ConfigError as e:
            raise UsageError(str(e)) from None
        result = sc.run_scenario(scen, case, sim, duration=args.duration, x0=x0, target=target,
                                 fail_at=fail_at, detect_delay=delay)
        summary = sc.summarize_scenario(scen, result)
        summary["scenario"] = scen
        summary["design_vehicle"] = {"name": vehicle.name, "file": args.vehicle}
        summary["true_vehicle"] = {"name": true_vehicle.name, "file": args.true_vehicle or args.vehicle}
        summary["precision"] = args.precision
        return case, result, summary

    if len(rotors) == 1:
        return [fly(rotors[0])]
    fly(rotors[0])  # builds and caches the design and the libraries once, then the rest in parallel
    with ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1)) as pool:
        return list(pool.map(fly, rotors))


def _print_table(flights, scen):
    """The four failure cases side by side."""
    first = "max |phi| last 5 s" if scen == "inner" else "final err m"
    rows = [("rotor", "status", first, "max tilt rad", "alt lost m", "largest dist m", "declared")]
    for case, r, s in flights:
        rows.append((str(case.rotor), s["status"],
                     f"{s['max_abs_last_5s']['phi']:.2e}" if scen == "inner"
                     else f"{s['final_position_error_m']:.4f}",
                     f"{s['max_tilt']:.3f}", _num(s.get("altitude_lost_m"), ".2f"),
                     _num(s.get("largest_distance_from_target_m"), ".1f"),   # (none in the inner scenario)
                     "-" if not s.get("declared_rotor") else f"{s['declared_rotor']} @ {s['declared_at_s']:.3f} s"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  " + "  ".join(c.rjust(w) for c, w in zip(r, widths)))


def _write_flight(args, out, result, summary, scen):
    from . import outputs
    with outputs.staged_directory(out, force=args.force) as tmp:
        _write_flight_files(args, tmp, result, summary, scen)


def _write_flight_files(args, tmp, result, summary, scen):
    from . import outputs
    tmp.mkdir(parents=True, exist_ok=True)
    outputs.write_csv(result, tmp / "trajectory.csv")
    outputs.write_json(summary, tmp / "summary.json")
    if not args.no_plots:
        outputs.plot_angular(result, tmp / "angular_dynamics")
        outputs.plot_thrusts(result, tmp / "rotor_thrusts")
        if scen != "inner":
            outputs.plot_path_3d(result, tmp / "path_3d")
            outputs.plot_cyclic_references(result, tmp / "cyclic_references")
            outputs.plot_overview(result, summary, tmp / "overview")
    if getattr(args, "animate", False):
        outputs.animate(result, tmp / "flight.gif")


# What `simulate --replay DIR --flight K` takes: which flight, and its outputs.
# Every other option of `simulate` (the flight's scenario, rotor, vehicle,
# world, state, timing, build, --allow-large) is refused: the replay flies
# the stored flight, and the campaign's own checks, as they were.
REPLAY_OPTIONS = frozenset({"replay", "flight", "out", "force", "no_plots", "animate"})


def cmd_replay(args):
    """`simulate --replay DIR --flight K`: one campaign flight again, with its full log."""
    if args.replay is None or args.flight is None:
        raise UsageError("--replay DIR and --flight K go together")
    refused = [option for dest, option in getattr(args, "given", {}).items() if dest not in REPLAY_OPTIONS]
    if refused:
        raise UsageError(f"--replay flies the stored flight as it was: {', '.join(refused)} "
                         + ("does" if len(refused) == 1 else "do") + " not apply")
    from . import scenarios as sc
    from .campaign import replay
    out = _out_dir(args, f"out/replay-{Path(args.replay).name}-{args.flight}")
    campaign_dir = Path(args.replay).resolve()
    if out.resolve() == campaign_dir or out.resolve() in campaign_dir.parents:
        raise UsageError(f"--out {out} is or holds the campaign it replays ({args.replay}); "
                         "choose another --out")
    spec, result = replay(args.replay, args.flight)
    summary = sc.summarize_scenario(spec["scenario"], result)
    summary["scenario"] = spec["scenario"]
    summary["campaign"] = {"dir": str(args.replay), "flight": args.flight, "spec": spec}
    _write_flight(args, out, result, summary, spec["scenario"])
    print(f"campaign {args.replay} flight {args.flight}: {spec['scenario']}, rotor {spec['rotor']}: "
          f"{result.status}; wrote {out}")
    return EXIT_OK if result.status == "ok" else EXIT_FLIGHT_FAILED


def _num(v, spec):
    """``v`` formatted by ``spec``, or "-" for a value the flight did not reach (None)."""
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def _print_flight(summary, case, scen, fail_at, delay):
    if scen == "healthy":   # no rotor fails: the build is the one for rotor J's loss
        print(f"healthy scenario (the controller built for rotor {case.rotor}'s loss): "
              f"{summary['status']} after {summary['duration_flown_s']:.2f} s")
    else:
        print(f"rotor {case.rotor} failed, {scen} scenario: {summary['status']} after "
              f"{summary['duration_flown_s']:.2f} s (r_bar = {case.r_bar:+.3f} rad/s)")
    if scen == "inner":
        st = summary["settling_time_s"]
        last = summary["max_abs_last_5s"]
        print("  settling (|phi|,|theta| < 1e-3 rad; |r - r_bar| < 1e-2): "
              + ", ".join("never" if v is None else f"{v:.3g}" for v in st.values()) + " s")
        print(f"  last 5 s: max |phi| {last['phi']:.2e}, |theta| {last['theta']:.2e}, "
              f"|r - r_bar| {last['r_minus_r_bar']:.2e}")
    else:
        print(f"  target {summary['target']}: final error {summary['final_position_error_m']:.4f} m, "
              f"last 10 s max error {summary['max_position_error_last_10s_m']:.4f} m, "
              f"max speed {summary['max_speed_last_10s_mps']:.4f} m/s")
        settle = summary["settling_time_0.05m_s"]
        settle = "never" if settle is None else f"{settle:.3g} s"
        print(f"  settling to 0.05 m: {settle}; max tilt "
              f"{summary['max_tilt']:.3f} rad; largest distance "
              f"{summary['largest_distance_from_target_m']:.2f} m; lowest z {summary['min_altitude_m']:.2f} m")
        if scen in ("failure", "healthy"):
            declared = summary.get("declared_rotor")
            how = (f"reported after {delay:g} s (oracle)" if delay is not None else
                   f"declared by the onboard detector: rotor {declared} at {summary['declared_at_s']:.3f} s"
                   if declared else "never declared")
            if scen == "healthy":
                print(f"  healthy flight with position steps: {how}")
            else:
                if summary.get("failure_time_s") is None:
                    print(f"  the flight ended before the failure at {fail_at:g} s")
                else:
                    rec = summary['time_to_recover_s']
                    rec = "not recovered" if rec is None else f"recovered after {rec:.3f} s"
                    print(f"  failure at {fail_at:g} s, {how}: max tilt "
                          f"{_num(summary['max_tilt_after_failure_rad'], '.3f')} rad, altitude lost "
                          f"{_num(summary['altitude_lost_m'], '.2f')} m, {rec}")
    for j in range(1, 5):
        sj = summary["saturation_s"][f"f{j}"]
        tag = " (failed)" if sj.get("failed_rotor") else ""
        print(f"  f{j}{tag}: {sj['at_f_min_s']:.2f} s at f_min, {sj['at_f_max_s']:.2f} s at f_max")


# -- the parser ------------------------------------------------------------------

def _vehicle_args(p, actuators=True):
    p.add_argument("--vehicle", metavar="FILE", type=text_arg("--vehicle"),
                   help="vehicle TOML file (default: the paper's)")
    if actuators:
        p.add_argument("--f-min", dest="f_min", type=number_arg("--f-min"), metavar="N")
        p.add_argument("--f-max", dest="f_max", type=positive_arg("--f-max"), metavar="N")
        p.add_argument("--rate-limit", dest="rate_limit", type=positive_arg("--rate-limit"), metavar="N/S")


def _out_args(p):
    p.add_argument("--out", metavar="DIR", type=text_arg("--out"),
                   help="output directory, written all or nothing")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty --out whole")


def build_parser():
    from .defaults import DEFAULT_CROSSOVER, DEFAULT_RATE
    p = _Parser(prog="rotorloss",
                description="Quadrotor flight control after the loss of one rotor "
                            "(Lanzon, Freddi & Longhi, JGCD 2014).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    info = sub.add_parser("info", help="the failure case: equilibrium, A_r, B_r, C_r")
    info.add_argument("--failed-rotor", type=rotor_arg, required=True, metavar="J")
    _vehicle_args(info, actuators=False)
    info.set_defaults(func=cmd_info)

    design = sub.add_parser("design", help="inner-loop H-infinity loop-shaping design (Fig. 4)")
    design.add_argument("--failed-rotor", type=rotor_arg, required=True, metavar="J")
    design.add_argument("--crossover", type=positive_arg("--crossover", "crossover", "rad/s"),
                        metavar="W", help=f"rad/s, --loop full only (default {DEFAULT_CROSSOVER:g})")
    design.add_argument("--rate", type=positive_arg("--rate", "rate", "Hz"), default=DEFAULT_RATE,
                        metavar="HZ", help=f"controller rate (default {DEFAULT_RATE:g} Hz)")
    design.add_argument("--loop", choices=("full", "parked"), default="full",
                        help="full: the inner scenario's 3-input design (default); parked: the "
                             "outer/failure scenarios' design that keeps the opposite rotor at 0 N")
    _out_args(design)
    _vehicle_args(design)
    design.set_defaults(func=cmd_design)

    sim = sub.add_parser("simulate", help="fly a scenario on the verification model")
    sim.add_argument("--failed-rotor", type=rotor_or_all_arg, metavar="J|all",
                     help="the rotor that fails, or all: the four cases side by side "
                          "(healthy: the controller build's label)")
    sim.add_argument("--scenario", choices=("inner", "outer", "failure", "healthy"), default="inner",
                     help="inner: Sec. IV.A; outer: Sec. IV.B; failure: a rotor stops mid-flight; "
                          "healthy: no failure, position steps (false alarms)")
    sim.add_argument("--loop", choices=("parked", "full"), default="parked",
                     help="inner loop: parked (flies every scenario, default) or full (the "
                          "crossover-study loop, inner scenario only)")
    sim.add_argument("--world", metavar="FILE", type=text_arg("--world"),
                     help="motors and sensors (TOML: tau_motor, noise_attitude, noise_rate, "
                          "noise_position, noise_velocity, gyro_bias, latency_samples, seed); "
                          "default: ideal")
    sim.add_argument("--replay", metavar="DIR", type=text_arg("--replay"),
                     help="fly flight --flight K of the campaign in DIR again, with its full log")
    sim.add_argument("--flight", type=whole_arg("--flight", 0), metavar="K", help="campaign flight index (with --replay)")
    sim.add_argument("--target", metavar="X,Y,Z", help="hover target (m); outer and failure scenarios")
    sim.add_argument("--initial", metavar="STATE",
                     help="initial state: JSON list/object or key=value pairs, e.g. 'x=1,z=3,r=2'")
    sim.add_argument("--fail-at", dest="fail_at", type=nonneg_arg("--fail-at", "fail_at", "s"), metavar="T",
                     help="failure scenario: rotor failure time (default 2 s)")
    sim.add_argument("--detect-delay", dest="detect_delay",
                     type=nonneg_arg("--detect-delay", "detect_delay", "s"), metavar="S",
                     help="failure scenario: an oracle reports the failure after S seconds "
                          "(default: none, the onboard detector decides)")
    sim.add_argument("--duration", type=positive_arg("--duration", "duration", "s"), default=60.0,
                     metavar="S")
    sim.add_argument("--crossover", type=positive_arg("--crossover", "crossover", "rad/s"), metavar="W",
                     help=f"--loop full only (default {DEFAULT_CROSSOVER:g} rad/s)")
    sim.add_argument("--rate", type=positive_arg("--rate", "rate", "Hz"), default=DEFAULT_RATE, metavar="HZ")
    sim.add_argument("--step", type=positive_arg("--step", "step", "s"), metavar="S",
                     help="RK4 integration step (default: the controller period, in whole "
                          "steps of at most 1 ms; the motors are exact in time)")
    sim.add_argument("--true-vehicle", dest="true_vehicle", metavar="FILE", type=text_arg("--true-vehicle"),
                     help="vehicle TOML the plant flies (default: --vehicle); the controller is "
                          "designed on --vehicle")
    sim.add_argument("--precision", choices=("float", "double"), default="double",
                     help="build of the onboard controller that flies (default double)")
    sim.add_argument("--allow-large", dest="allow_large", action="store_true",
                     help="lift the caps on the flight's log size and RK4 steps")
    _out_args(sim)
    sim.add_argument("--no-plots", action="store_true")
    sim.add_argument("--animate", action="store_true",
                     help="also write flight.gif: the airframe and its path, real speed around the "
                          "failure, 8x elsewhere (about 20 s to render for 60 s of flight)")
    _vehicle_args(sim)
    sim.set_defaults(func=cmd_simulate)

    from . import export
    from .campaign import cli as campaign_cli
    export.register(sub)          # `rotorloss export`: its bundle moves into place whole (export.py)
    campaign_cli.register(sub)    # `rotorloss campaign`: stores flights as they finish, resumable
    return p


def _value_options(parser):
    """Option strings that take a value, over all subcommands."""
    names = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings and action.nargs is None:
                names.update(action.option_strings)
    return names


# -- main: errors, signals, pipes --------------------------------------------------

def _one_line(message, limit=400):
    text = "; ".join(line.strip() for line in str(message).splitlines() if line.strip())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _say(message):
    with contextlib.suppress(OSError, ValueError):
        print(f"rotorloss: {_one_line(message)}", file=sys.stderr, flush=True)


class _SignalState:
    """What the signal handler knows: the first signal's exit code, whether
    its line was printed, and whether an emergency exit may be armed."""

    code = None
    reported = False
    program = False   # main() runs as the program (may os._exit)


GRACE_S = 0.35  # after a signal, the main thread has this long to clean up and exit
POLL_S = 0.05   # how often the watchdog looks for a signal


def _on_signal(signum, frame):
    """SIGINT -> KeyboardInterrupt, SIGTERM -> Terminated.  As the program, also
    arm an emergency exit: an exception raised inside a finalizer is swallowed
    by Python, and a long C call cannot see it, so if the main thread has not
    exited within GRACE_S the watchdog thread removes the staged output, prints
    the line and exits."""
    if _SignalState.code is None:   # no locks here: the watchdog thread polls this
        _SignalState.code = EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _report_signal(code):
    if not _SignalState.reported:
        _SignalState.reported = True
        _say("terminated (SIGTERM)" if code == EXIT_SIGTERM else "interrupted (SIGINT)")


def _watchdog():
    while _SignalState.code is None:
        time.sleep(POLL_S)
    time.sleep(GRACE_S)
    _emergency_exit(_SignalState.code)


def _emergency_exit(code):
    from . import outputs
    with contextlib.suppress(Exception):
        outputs.abandon_staged()
    _report_signal(code)
    _hard_exit(code)


def _hard_exit(code):
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _unraisable(hook):
    def handle(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return  # a signal landed in a finalizer: not a traceback for the user
        hook(unraisable)
    return handle


@contextlib.contextmanager
def _signals():
    """SIGINT and SIGTERM raise (KeyboardInterrupt, Terminated) while a command runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old_term = signal.signal(signal.SIGTERM, _on_signal)
    old_int = signal.getsignal(signal.SIGINT)
    if old_int is not signal.SIG_IGN:  # a job started with SIGINT ignored keeps it so
        signal.signal(signal.SIGINT, _on_signal)
    old_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(old_hook)
    try:
        yield
    finally:
        if _SignalState.program:
            # the program's command is over (its outputs complete or removed): a
            # signal during the interpreter's teardown must not turn a finished
            # command into a death by signal
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        else:
            signal.signal(signal.SIGTERM, old_term)
            signal.signal(signal.SIGINT, old_int)
        sys.unraisablehook = old_hook


def _show_warning(message, category, filename, lineno, file=None, line=None):
    _say(f"warning: {message}")


def _silence_stdout():
    """stdout's reader went away: send what is left to /dev/null so the
    interpreter's final flush does not complain."""
    with contextlib.suppress(Exception):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)


def _generated_code_error():
    try:
        from .native import GeneratedCodeError
        return GeneratedCodeError
    except Exception:  # pragma: no cover - native not importable: nothing to catch
        return ()


def main(argv=None):
    """Run one command; returns its exit code (see the module docstring).

    As the program (``argv`` None), an interrupted command exits at once after
    its cleanup: the interpreter's teardown of the loaded libraries (~0.5 s
    here) is skipped so that SIGINT/SIGTERM stop it within 0.5 s.
    """
    _SignalState.code, _SignalState.reported = None, False
    if argv is None:
        _SignalState.program = True
        threading.Thread(target=_watchdog, name="rotorloss-signal-watchdog", daemon=True).start()
        code = _main(sys.argv[1:])
        if _SignalState.code is not None:   # a signal came, even if the command then finished
            _report_signal(_SignalState.code)
            _hard_exit(_SignalState.code)
        return code
    _SignalState.program = False
    return _main(list(argv))


def _main(argv):
    bad_input = (UsageError, VehicleError, LimitError, ValueError, OSError, MemoryError,
                 RecursionError, _generated_code_error())
    old_showwarning = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        with _signals():
            try:
                parser = build_parser()
                args = parser.parse_args(join_negative_values(argv, _value_options(parser)))
                return args.func(args)
            except Terminated:
                _report_signal(EXIT_SIGTERM)
                return EXIT_SIGTERM
            except KeyboardInterrupt:
                _report_signal(EXIT_SIGINT)
                return EXIT_SIGINT
            except BrokenPipeError:
                _silence_stdout()
                return EXIT_SIGPIPE
            except MemoryError:
                _say("error: out of memory (shorten --duration or lower --rate)")
                return EXIT_USAGE
            except Exception as e:
                if _SignalState.code is not None:
                    # raised because the signal's exception landed inside a library
                    # that turned it into its own (matplotlib's "Invalid bounding
                    # box" from an interrupted draw): the signal is the story
                    _report_signal(_SignalState.code)
                    return _SignalState.code
                if isinstance(e, bad_input):
                    _say(f"error: {e}")
                    return EXIT_USAGE
                # a bug, not bad input: one line, the traceback on request
                if os.environ.get("ROTORLOSS_DEBUG"):
                    raise
                _say(f"internal error: {type(e).__name__}: {e} (ROTORLOSS_DEBUG=1 shows the traceback)")
                return EXIT_INTERNAL
    finally:
        warnings.showwarning = old_showwarning


if __name__ == "__main__":
    sys.exit(main())
