"""Single-precision C from CasADi's output (casadi_real = float).

CasADi's code generator honours ``casadi_real`` for the types but still
writes double literals (``2.5000000000000000e+00``, ``1.``) and double libm
calls (``sin``, ``sqrt``, ``fabs``), which on a single-precision FPU are slow
software routines and which ``-Wdouble-promotion`` rejects.  This module
rewrites both: every floating literal gets the ``f`` suffix (the decimal is
then rounded once, directly to float) and every libm call its ``f`` variant.
"""
from __future__ import annotations

import re

LIBM = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
        "exp", "log", "sqrt", "fabs", "pow", "fmin", "fmax", "floor", "ceil", "fmod",
        "erf", "log1p", "expm1", "hypot", "copysign")
_CALL = re.compile(r"(?<![\w.])(" + "|".join(LIBM) + r")\s*\(")
_LITERAL = re.compile(r"(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])")


def to_single_precision(c_text: str) -> str:
    """Rewrite double literals and libm calls of generated C to float ones."""
    out = []
    for line in c_text.splitlines(keepends=True):
        stripped = line.lstrip()
        if stripped.startswith(("/*", "*", "#", "//")):
            out.append(line)   # comments and preprocessor lines keep their text
            continue
        line = _LITERAL.sub(lambda m: m.group(1) + "f", line)
        line = _CALL.sub(lambda m: m.group(1) + "f(", line)
        out.append(line)
    return "".join(out)


def double_constructs(c_text: str):
    """Double literals and double libm calls left in code lines (for checks)."""
    found = []
    for line in c_text.splitlines():
        if line.lstrip().startswith(("/*", "*", "#", "//")):
            continue
        found += [m.group(0) for m in _LITERAL.finditer(line)]
        found += [m.group(0) for m in _CALL.finditer(line)]
    return found
