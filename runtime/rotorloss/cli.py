"""rotorloss command line: `rotorloss info|design|simulate ...`.

Bad input: one line on stderr, exit code 2, no traceback.
"""
from __future__ import annotations

import argparse
import sys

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


def build_parser():
    p = _Parser(prog="rotorloss", description="Quadrotor flight control after the loss of one rotor "
                                              "(Lanzon, Freddi & Longhi, JGCD 2014).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    info = sub.add_parser("info", help="the failure case: equilibrium, A_r, B_r, C_r")
    info.add_argument("--failed-rotor", type=_rotor, required=True, metavar="J")
    info.add_argument("--vehicle", metavar="FILE", help="vehicle TOML file (default: the paper's)")
    info.set_defaults(func=cmd_info)
    return p


def main(argv=None):
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except (UsageError, VehicleError, ValueError) as e:
        print(f"rotorloss: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
