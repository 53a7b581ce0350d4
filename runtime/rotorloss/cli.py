"""rotorloss command line: `rotorloss info|design|simulate ...`.

Bad input: one line on stderr, exit code 2, no traceback.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .vehicle import Vehicle, VehicleError


class UsageError(Exception):
    """Bad command-line input (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage too)
        raise UsageError(message)


def _rotor(text):
    try:
        j = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"failed rotor must be 1, 2, 3 or 4, got {text!r}") from None
    if j not in (1, 2, 3, 4):
        raise argparse.ArgumentTypeError(f"failed rotor must be 1, 2, 3 or 4, got {j}")
    return j


def load_vehicle(path):
    return Vehicle.from_toml(path) if path else Vehicle.paper()


def cmd_info(args):
    import control
    from .failure_case import FailureCase
    vehicle = load_vehicle(args.vehicle)
    case = FailureCase(args.failed_rotor, vehicle)
    A, B, C = case.linearization()
    np.set_printoptions(precision=5, suppress=True, linewidth=110)
    print(vehicle.describe())
    print(f"\nfailed rotor {case.rotor}: inputs u = ({', '.join(case.input_names)}), "
          f"backend {case.library.backend}")
    print(f"spinning hover: r_bar = {case.r_bar:+.6f} rad/s, u_eq = {case.u_eq}")
    print(f"hover thrusts f = {case.allocation(case.u_eq)} N")
    print(f"\nA_r (Eq. 26a) =\n{A}\nB_r (Eq. 26b) =\n{B}\nC_r =\n{C}")
    print(f"\neig(A_r) = {np.linalg.eigvals(A)}")
    rank = np.linalg.matrix_rank(control.ctrb(A, B))
    print(f"controllable: {rank == A.shape[0]} (rank {rank} of {A.shape[0]})")
    return 0


def _float_arg(name, ok=lambda v: True, requirement="finite"):
    """argparse type: a finite float satisfying ``ok`` (one-line errors)."""
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (np.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"{name} must be {requirement}, got {text}")
        return v
    return parse


def _positive(name):
    return _float_arg(name, lambda v: v > 0, "positive")


def _nonneg(name):
    return _float_arg(name, lambda v: v >= 0, "non-negative")


def _number(name):
    return _float_arg(name)


def vehicle_from_args(args):
    vehicle = load_vehicle(args.vehicle)
    overrides = {k: getattr(args, k) for k in ("f_min", "f_max", "rate_limit")
                 if getattr(args, k, None) is not None}
    return vehicle.replace(**overrides) if overrides else vehicle


def _print_report(rep):
    fmt = lambda xs: ", ".join("-" if x is None or not np.isfinite(x) else f"{x:.3g}" for x in xs)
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


def _prepare_out(path, default):
    out = Path(path or default)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    return out


def _print_parked_report(rep):
    print(f"failed rotor {rep['failed_rotor']}: parked-rotor inner loop (outer and failure scenarios)")
    print(f"  input directions S (columns; the opposite rotor stays at 0 N): {rep['input_directions_S']}")
    print(f"  gamma_min = {rep['gamma_min']:.4f}   gamma = {rep['gamma']:.4f}   "
          f"b(Gs, Ks) = {rep['b_shaped']:.4f}")
    print(f"  slowest closed-loop pole {rep['slowest_pole']:.3f} rad/s   controller order "
          f"{rep['controller_order']}   closed loop stable: {rep['closed_loop_stable']}")


def cmd_design(args):
    from . import outputs
    from .failure_case import FailureCase
    from .inner_design import design_inner_loop, design_parked_rotor_loop
    vehicle = vehicle_from_args(args)
    case = FailureCase(args.failed_rotor, vehicle)
    parked = args.loop == "parked"
    design = design_parked_rotor_loop(case) if parked else design_inner_loop(case, args.crossover)
    design.discretize(args.rate)  # rate check before writing anything
    rep = design.report()
    out = _prepare_out(args.out, f"out/design-rotor{case.rotor}" + ("-parked" if parked else ""))
    out.mkdir(parents=True, exist_ok=True)
    (_print_parked_report if parked else _print_report)(rep)
    outputs.write_json(rep, out / "design.json")
    outputs.plot_singular_values(design, out / "singular_values")
    print(f"wrote {out}/design.json, {out}/singular_values.png (.svg)")
    return 0


STATE_KEYS = ("phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz")


def parse_target(text):
    parts = text.split(",")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise UsageError(f"--target must be X,Y,Z in metres, got {text!r}") from None
    if len(vals) != 3 or not all(np.isfinite(vals)):
        raise UsageError(f"--target must be three finite numbers X,Y,Z, got {text!r}")
    if vals[2] < 0:
        raise UsageError(f"--target is below ground (z = {vals[2]:g} m)")
    return tuple(vals)


def parse_initial(text):
    """Initial-state overrides {state: value}: a JSON list of all 12 states, a JSON
    object, or key=value pairs; applied over the scenario's default state."""
    import json
    overrides = {}
    text = text.strip()
    try:
        if text.startswith(("[", "{")):
            data = json.loads(text)
            if isinstance(data, list):
                if len(data) != 12:
                    raise UsageError(f"--initial list must have 12 states ({', '.join(STATE_KEYS)})")
                items = zip(STATE_KEYS, data)
            else:
                items = data.items()
        else:
            items = [kv.split("=", 1) for kv in text.split(",") if kv.strip()]
            if any(len(kv) != 2 for kv in items):
                raise UsageError(f"--initial must be key=value pairs or JSON, got {text!r}")
        for k, v in items:
            k = str(k).strip()
            if k not in STATE_KEYS:
                raise UsageError(f"--initial: unknown state {k!r} (known: {', '.join(STATE_KEYS)})")
            val = float(v)
            if not np.isfinite(val):
                raise UsageError(f"--initial: {k} must be finite")
            overrides[k] = val
    except json.JSONDecodeError as e:
        raise UsageError(f"--initial is not valid JSON: {e}") from None
    except (TypeError, ValueError):
        raise UsageError(f"--initial values must be numbers, got {text!r}") from None
    if overrides.get("z", 0.0) < 0:
        raise UsageError(f"--initial starts below ground (z = {overrides['z']:g} m)")
    return overrides


def _apply(base, overrides):
    x = np.array(base, dtype=float)
    for k, v in overrides.items():
        x[STATE_KEYS.index(k)] = v
    return x


def cmd_simulate(args):
    # all input checks first: bad input fails fast, before the heavy imports
    scen = args.scenario
    if scen != "failure" and (args.fail_at is not None or args.detect_delay is not None):
        raise UsageError("--fail-at and --detect-delay belong to --scenario failure")
    if scen == "inner" and args.target is not None:
        raise UsageError("--target needs --scenario outer or failure (the inner loop holds no position)")
    target = parse_target(args.target) if args.target else None
    overrides = parse_initial(args.initial) if args.initial else {}
    fail_at = 2.0 if args.fail_at is None else args.fail_at
    delay = 0.1 if args.detect_delay is None else args.detect_delay
    if scen == "failure" and fail_at + delay >= args.duration:
        raise UsageError(f"--fail-at {fail_at:g} s + --detect-delay {delay:g} s is not before the "
                         f"end of the flight (--duration {args.duration:g} s)")
    vehicle = vehicle_from_args(args)

    from . import outputs
    from . import scenarios as sc
    from .failure_case import FailureCase
    from .simulator import Simulator
    case = FailureCase(args.failed_rotor, vehicle)
    target = target or (sc.OUTER_TARGET if scen == "outer" else sc.FAILURE_TARGET)
    base = sc.failure_initial_state() if scen == "failure" else sc.inner_initial_state(case)
    x0 = _apply(base, overrides)
    if scen == "inner":
        sim = Simulator(case, crossover=args.crossover, rate_hz=args.rate, dt=args.step)
    else:
        sim = sc.outer_simulator(case, rate_hz=args.rate, dt=args.step)
    out = _prepare_out(args.out, f"out/{scen}-rotor{case.rotor}")
    if scen == "inner":
        result, _ = sc.run_inner(case, duration=args.duration, sim=sim, x0=x0)
        summary = sc.summarize(result)
    elif scen == "outer":
        result, _ = sc.run_outer(case, duration=args.duration, target=target, x0=x0, sim=sim)
        summary = sc.summarize_flight(result)
    else:
        result, _ = sc.run_failure(case, duration=args.duration, fail_at=fail_at, detect_delay=delay,
                                   target=target, x0=x0, sim=sim)
        summary = sc.summarize_flight(result)
    summary["scenario"] = scen
    out.mkdir(parents=True, exist_ok=True)
    outputs.write_csv(result, out / "trajectory.csv")
    outputs.write_json(summary, out / "summary.json")
    if not args.no_plots:
        outputs.plot_angular(result, out / "angular_dynamics")
        outputs.plot_thrusts(result, out / "rotor_thrusts")
        if scen != "inner":
            outputs.plot_path_3d(result, out / "path_3d")
            outputs.plot_cyclic_references(result, out / "cyclic_references")
            outputs.plot_overview(result, summary, out / "overview")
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
        print(f"  settling to 0.05 m: {summary['settling_time_0.05m_s']} s; max tilt "
              f"{summary['max_tilt']:.3f} rad; largest distance "
              f"{summary['largest_distance_from_target_m']:.2f} m; lowest z {summary['min_altitude_m']:.2f} m")
        if scen == "failure":
            print(f"  failure at {fail_at:g} s, detected after {delay:g} s: max tilt "
                  f"{summary['max_tilt_after_failure_rad']:.3f} rad, altitude lost "
                  f"{summary['altitude_lost_m']:.2f} m, recovered after {summary['time_to_recover_s']} s")
    for j in range(1, 5):
        sj = summary["saturation_s"][f"f{j}"]
        tag = " (failed)" if sj.get("failed_rotor") else ""
        print(f"  f{j}{tag}: {sj['at_f_min_s']:.2f} s at f_min, {sj['at_f_max_s']:.2f} s at f_max")
    print(f"wrote {out}/trajectory.csv, summary.json" + ("" if args.no_plots else ", figures"))
    return 0 if result.status == "ok" else 3


def _vehicle_args(p):
    p.add_argument("--vehicle", metavar="FILE", help="vehicle TOML file (default: the paper's)")
    p.add_argument("--f-min", dest="f_min", type=_number("--f-min"), metavar="N")
    p.add_argument("--f-max", dest="f_max", type=_positive("--f-max"), metavar="N")
    p.add_argument("--rate-limit", dest="rate_limit", type=_positive("--rate-limit"), metavar="N/S")


def build_parser():
    p = _Parser(prog="rotorloss", description="Quadrotor flight control after the loss of one rotor "
                                              "(Lanzon, Freddi & Longhi, JGCD 2014).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    info = sub.add_parser("info", help="the failure case: equilibrium, A_r, B_r, C_r")
    info.add_argument("--failed-rotor", type=_rotor, required=True, metavar="J")
    info.add_argument("--vehicle", metavar="FILE", help="vehicle TOML file (default: the paper's)")
    info.set_defaults(func=cmd_info)

    from .defaults import DEFAULT_CROSSOVER, DEFAULT_RATE
    design = sub.add_parser("design", help="inner-loop H-infinity loop-shaping design (Fig. 4)")
    design.add_argument("--failed-rotor", type=_rotor, required=True, metavar="J")
    design.add_argument("--crossover", type=_positive("--crossover"), default=DEFAULT_CROSSOVER,
                        metavar="W", help=f"rad/s (default {DEFAULT_CROSSOVER:g})")
    design.add_argument("--rate", type=_positive("--rate"), default=DEFAULT_RATE, metavar="HZ",
                        help=f"controller rate (default {DEFAULT_RATE:g} Hz)")
    design.add_argument("--loop", choices=("full", "parked"), default="full",
                        help="full: the inner scenario's 3-input design (default); parked: the "
                             "outer/failure scenarios' design that keeps the opposite rotor at 0 N")
    design.add_argument("--out", metavar="DIR")
    _vehicle_args(design)
    design.set_defaults(func=cmd_design)

    sim = sub.add_parser("simulate", help="fly a scenario on the verification model")
    sim.add_argument("--failed-rotor", type=_rotor, required=True, metavar="J")
    sim.add_argument("--scenario", choices=("inner", "outer", "failure"), default="inner")
    sim.add_argument("--target", metavar="X,Y,Z", help="hover target (m); outer and failure scenarios")
    sim.add_argument("--initial", metavar="STATE",
                     help="initial state: JSON list/object or key=value pairs, e.g. 'x=1,z=3,r=2'")
    sim.add_argument("--fail-at", dest="fail_at", type=_nonneg("--fail-at"), metavar="T",
                     help="failure scenario: rotor failure time (default 2 s)")
    sim.add_argument("--detect-delay", dest="detect_delay", type=_nonneg("--detect-delay"), metavar="S",
                     help="failure scenario: detection delay (default 0.1 s)")
    sim.add_argument("--duration", type=_positive("--duration"), default=60.0, metavar="S")
    sim.add_argument("--crossover", type=_positive("--crossover"), default=DEFAULT_CROSSOVER, metavar="W")
    sim.add_argument("--rate", type=_positive("--rate"), default=DEFAULT_RATE, metavar="HZ")
    sim.add_argument("--step", type=_positive("--step"), default=5e-4, metavar="S",
                     help="RK4 integration step (default 0.5 ms)")
    sim.add_argument("--out", metavar="DIR")
    sim.add_argument("--no-plots", action="store_true")
    _vehicle_args(sim)
    sim.set_defaults(func=cmd_simulate)
    return p


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (UsageError, VehicleError, ValueError, OSError) as e:
        print(f"rotorloss: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
