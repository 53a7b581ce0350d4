"""Parsing and checking of the command-line values (one-line errors).

Numbers are finite floats written as numbers (never booleans, never NaN/inf),
within the documented ranges of rotorloss.limits; strings are never empty.
A light module: no numpy, no simulator import.
"""
from __future__ import annotations

import argparse
import json
import math
import re

from .limits import RANGES, STATE_RANGES, STATE_UNITS, LimitError, check_range, shown

STATE_KEYS = ("phi", "theta", "psi", "p", "q", "r", "x", "y", "z", "vx", "vy", "vz")
MAX_VALUE_CHARS = 10_000  # longer option values are refused before parsing

# A value that starts with "-" but is a number or a coordinate list, not an option.
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class UsageError(ValueError):
    """Bad command-line input (exit 2)."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that names an unknown option before a missing one.

    argparse checks the required options before it looks at what is left
    over, so ``info --failed`` (an unknown option, no ``--failed-rotor``)
    would say that ``--failed-rotor`` is required and never mention the
    mistyped option.  Here the outermost parse first runs with nothing
    required anywhere in the tree of subcommands; anything left over is
    refused by name, then the real parse runs (and reports what is missing).
    The subcommands' own parses, inside the outer one, are plain.  Options are
    never abbreviated (``--wor 3`` is not ``--workers 3``).  ``error`` is left
    to subclasses.
    """

    _depth = 0   # parses of a Parser under way (a subcommand's runs inside its parent's)

    def __init__(self, *args, allow_abbrev=False, **kwargs):
        super().__init__(*args, allow_abbrev=allow_abbrev, **kwargs)

    def parse_known_args(self, args=None, namespace=None):
        import sys
        args = list(sys.argv[1:] if args is None else args)
        head = args[:args.index("--")] if "--" in args else args
        if Parser._depth or "-h" in head or "--help" in head:   # (help shows the real usage, and exits)
            return super().parse_known_args(args, namespace)
        Parser._depth += 1
        try:
            required = [a for a in _actions_of_tree(self) if a.required]
            for a in required:
                a.required = False
            try:
                _, extras = super().parse_known_args(list(args), None)
            finally:
                for a in required:
                    a.required = True
            if extras:
                self.error(f"unrecognized arguments: {' '.join(extras)}")
            return super().parse_known_args(args, namespace)
        finally:
            Parser._depth -= 1


def _actions_of_tree(parser, seen=None):
    """Every action of ``parser`` and of its subcommands' parsers, once."""
    seen = set() if seen is None else seen
    if id(parser) in seen:
        return []
    seen.add(id(parser))
    out = list(parser._actions)
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in a.choices.values():
                out += _actions_of_tree(sub, seen)
    return out


def join_negative_values(argv, value_options):
    """``--opt -1,0,1`` -> ``--opt=-1,0,1`` for options that take a value.

    argparse takes a token starting with "-" for an option unless it looks
    like a plain negative number, so coordinates (``--target -1,0,1``) and
    exponents (``--f-min -1e-3``) would be refused as "expected one argument".
    """
    out, i = [], 0
    argv = list(argv)
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        if tok in value_options and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _show(text, n=40):
    r = repr(text)
    return r if len(r) <= n else f"{r[:n - 14]}...' ({len(text)} chars)"


# a number as the docs write one: ASCII digits, an optional point and exponent
# (Python's float() would also take "1_000" and other scripts' digits, "１")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?", re.ASCII)
_NON_FINITE = {"inf", "infinity", "nan"}


def _float(text):
    """float(text) for a plain decimal number (or inf/nan, refused later as
    not finite); ValueError for anything else."""
    t = text.strip()
    if not _NUMBER.fullmatch(t) and t.lstrip("+-").lower() not in _NON_FINITE:
        raise ValueError(text)
    return float(t)


def parse_number(name, text):
    """A finite float from ``text`` (one-line UsageError otherwise)."""
    if len(text) > MAX_VALUE_CHARS:
        raise UsageError(f"{name} must be a number, got {len(text)} characters")
    try:
        v = _float(text)
    except ValueError:
        raise UsageError(f"{name} must be a number, got {_show(text)}") from None
    if not math.isfinite(v):
        raise UsageError(f"{name} must be a finite number, got {_show(text)}")
    return v


def number_arg(name, key=None, unit="", sign=None):
    """argparse type: a finite float (positive or non-negative if ``sign`` says
    so) within RANGES[key] if ``key`` is given."""
    def parse(text):
        try:
            v = parse_number(name, text)
            if sign == "positive" and not v > 0:
                raise UsageError(f"{name} must be positive, got {_show(text)}")
            if sign == "non-negative" and v < 0:
                raise UsageError(f"{name} must be non-negative, got {_show(text)}")
            return check_range(name, v, key, unit) if key else v
        except (UsageError, LimitError) as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


_WHOLE = re.compile(r"[+-]?\d+", re.ASCII)   # (a sign, so that "-1" meets the range check)


def whole_arg(name, minimum, maximum=None):
    """argparse type: a whole number written in ASCII digits (not ``1_0``, not
    ``１``, not ``1.0``) within [minimum, maximum]."""
    def parse(text):
        t = text.strip()
        if len(text) > MAX_VALUE_CHARS or not _WHOLE.fullmatch(t):
            raise argparse.ArgumentTypeError(f"{name} must be a whole number, got {_show(text)}")
        if len(t) > 40:   # (int() of thousands of digits is refused by Python itself)
            raise argparse.ArgumentTypeError(f"{name} must be a whole number of at most 40 digits, "
                                             f"got {len(t)} characters")
        v = int(t)
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{name} must be >= {minimum}, got {v}")
        if maximum is not None and v > maximum:
            raise argparse.ArgumentTypeError(f"{name} must be <= {maximum}, got {v}")
        return v
    return parse


def positive_arg(name, key=None, unit=""):
    return number_arg(name, key, unit, sign="positive")


def nonneg_arg(name, key=None, unit=""):
    return number_arg(name, key, unit, sign="non-negative")


def text_arg(name):
    """argparse type: a non-empty string (an empty one never means "default")."""
    def parse(text):
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{name} must not be empty")
        if len(text) > MAX_VALUE_CHARS:
            raise argparse.ArgumentTypeError(f"{name} is {len(text)} characters long")
        return text
    return parse


def rotor_or_all_arg(text):
    """`simulate --failed-rotor`: 1..4, or "all" for the four failure cases side by side."""
    if text.strip() == "all":
        return "all"
    return rotor_arg(text)


def rotor_arg(text):
    if text.strip() not in ("1", "2", "3", "4"):
        raise argparse.ArgumentTypeError(f"failed rotor must be 1, 2, 3 or 4, got {_show(text)}")
    return int(text)


def _check_position(option, name, value):
    lo, hi = STATE_RANGES[name]
    if name == "z" and value <= 0:
        where = "below ground" if value < 0 else "on the ground (a hover target needs z > 0)"
        raise UsageError(f"{option} is {where} (z = {shown(value)} m)")
    if not lo <= value <= hi:
        raise UsageError(f"{option}: {name} = {shown(value)} m is outside its range [{lo:g}, {hi:g}] m")


def parse_target(text):
    """--target X,Y,Z in metres: three finite numbers, z > 0, within RANGES."""
    if not text.strip():
        raise UsageError("--target must not be empty")
    parts = text.split(",")
    if len(parts) != 3:
        raise UsageError(f"--target must be three numbers X,Y,Z in metres, got {_show(text)}")
    vals = []
    for name, part in zip("xyz", parts):
        try:
            v = _float(part) if len(part) <= 100 else float("nan")
        except ValueError:
            raise UsageError(f"--target must be X,Y,Z in metres, got {_show(text)}") from None
        if not math.isfinite(v):
            raise UsageError(f"--target must be three finite numbers X,Y,Z, got {_show(text)}")
        _check_position("--target", name, v)
        vals.append(v + 0.0)   # -0 is 0 (not -0.0 in the summary)
    return tuple(vals)


def _state_value(key, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise UsageError(f"--initial: {key} must be a number, got {_show(json.dumps(v))}")
    if isinstance(v, str):
        text = v.strip()
        try:
            v = _float(text) if len(text) <= 100 else float("nan")
        except ValueError:
            raise UsageError(f"--initial values must be numbers, got {key}={_show(text)}") from None
    else:
        try:
            v = float(v)
        except OverflowError:
            digits = int(abs(v).bit_length() * 0.30103) + 1
            raise UsageError(f"--initial: {key} is out of range (an integer of about {digits} digits)") from None
    if not math.isfinite(v):
        raise UsageError(f"--initial: {key} must be a finite number")
    lo, hi = STATE_RANGES[key]
    strict = key in ("phi", "theta")
    if not ((lo < v < hi) if strict else (lo <= v <= hi)):
        unit = STATE_UNITS[key]
        if strict:
            raise UsageError(f"--initial: |{key}| = {abs(v):g} rad is not below the loss-of-control "
                             f"tilt limit {hi:g} rad")
        if key == "z" and v < lo:
            raise UsageError(f"--initial starts below ground (z = {shown(v)} m)")
        raise UsageError(f"--initial: {key} = {shown(v)} {unit} is outside its range [{lo:g}, {hi:g}] {unit}")
    return v


def check_initial_altitude(overrides, scenario):
    """The outer and failure scenarios model the ground: a flight that starts
    on it (z = 0) would end at once as a ground impact."""
    if scenario != "inner" and overrides.get("z", 1.0) <= 0:
        raise UsageError(f"--initial starts on the ground (z = 0 m); --scenario {scenario} ends at "
                         "ground contact: start above it")


class _JSONObject(dict):
    """A JSON object that keeps its pairs as written (``json.loads`` keeps only
    the last value of a repeated key), so that `--initial '{"x": 1, "x": 2}'`
    is refused like `x=1,x=2`."""

    def __init__(self, pairs):
        super().__init__(pairs)
        self.pairs = list(pairs)


def parse_initial(text):
    """Initial-state overrides {state: value}: a JSON list of all 12 states, a
    JSON object, or key=value pairs; applied over the scenario's default state.

    JSON values must be JSON numbers (not booleans, not strings); each state
    at most once; every value within limits.STATE_RANGES.
    """
    if not text.strip():
        raise UsageError("--initial must not be empty")
    if len(text) > MAX_VALUE_CHARS:
        raise UsageError(f"--initial is {len(text)} characters long")
    text = text.strip()
    if text.startswith(("[", "{")):
        try:
            data = json.loads(text, object_pairs_hook=_JSONObject)
        except json.JSONDecodeError as e:
            raise UsageError(f"--initial is not valid JSON: {e}") from None
        except (RecursionError, ValueError):
            raise UsageError("--initial is not valid JSON (nested too deeply or a number too long)") from None
        if isinstance(data, list):
            if len(data) != 12:
                raise UsageError(f"--initial list must have 12 states ({', '.join(STATE_KEYS)})")
            items = list(zip(STATE_KEYS, data))
        elif isinstance(data, dict):
            items = data.pairs      # every pair as written: a repeated key is refused below
        else:
            raise UsageError("--initial JSON must be a list of 12 numbers or an object")
        for _, v in items:
            if isinstance(v, str):
                raise UsageError(f"--initial JSON values must be numbers, got {_show(v)}")
    else:
        pairs = [kv.split("=", 1) for kv in text.split(",")]
        if any(len(kv) != 2 for kv in pairs):
            raise UsageError(f"--initial must be key=value pairs or JSON, got {_show(text)}")
        items = [(k, v) for k, v in pairs]
    overrides = {}
    for k, v in items:
        k = str(k).strip()
        if k not in STATE_KEYS:
            raise UsageError(f"--initial: unknown state {_show(k)} (known: {', '.join(STATE_KEYS)})")
        if k in overrides:
            raise UsageError(f"--initial: {k} is given twice")
        overrides[k] = _state_value(k, v)
    if len(overrides) == 0:
        raise UsageError("--initial names no state")
    return overrides


def scenario_ranges_text():
    """The documented ranges, for --help."""
    return "; ".join(f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in RANGES.items())
