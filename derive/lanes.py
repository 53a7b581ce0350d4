"""Lane C from CasADi's output: one function body evaluated for several flights at once.

The campaign world integrates the plant of several flights side by side
(runtime/rotorloss/csrc/world_plant.c): each temporary of the generated
function becomes a vector of ``RL_LANES`` doubles (GCC's and Clang's
``vector_size`` types), one lane per flight.  Every lane performs exactly
the scalar function's IEEE operations in its order, so each lane's result
is the scalar function's, bit for bit (no contraction: the world is
compiled with ``-ffp-contract=off`` and without FMA).

Only the forms CasADi writes for a straight-line function are accepted;
anything else is refused, so a new construct in the generated code cannot
be translated silently wrong:

* ``aNN=arg[I]? arg[I][K] : 0;`` -> ``aNN=arg[I][K];`` (the world passes
  every argument);
* ``aNN=<literal>;`` -> ``aNN=RL_LANES_SPLAT(<literal>);``;
* ``aNN=(aXX op aYY);``, ``aNN=(<literal> op aYY);`` (op one of + - * /),
  ``aNN=(-aXX);`` and the calls ``sin cos sqrt casadi_fmax`` of temporaries,
  renamed to their lane versions (``rl_lanes_sin`` ...);
* ``if (res[I]!=0) res[I][K]=aNN;``.
"""
from __future__ import annotations

import re

LANE_CALLS = {"sin": "rl_lanes_sin", "cos": "rl_lanes_cos", "sqrt": "rl_lanes_sqrt",
              "casadi_fmax": "rl_lanes_fmax"}
_T = r"a\d+"
_LIT = r"(?:\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)"
_OPERAND = rf"(?:{_T}|{_LIT})"
_ARG = re.compile(rf"^(\s*)({_T})=arg\[(\d+)\]\? arg\[\3\]\[(\d+)\] : 0;$")
_CONST = re.compile(rf"^(\s*)({_T})=({_LIT});$")
_BINARY = re.compile(rf"^\s*{_T}=\({_OPERAND}[-+*/]{_T}\);$|^\s*{_T}=\({_T}[-+*/]{_OPERAND}\);$")
_NEG = re.compile(rf"^\s*{_T}=\(-{_T}\);$")
_CALL = re.compile(rf"^(\s*{_T}=)(\w+)\(({_T}(?:,{_T})?)\);$")
_STORE = re.compile(rf"^\s*if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]={_T};$")
_DECL = re.compile(rf"^\s*casadi_real {_T}(?:, {_T})*;$")


class LaneError(ValueError):
    """A line of the generated function that has no lane translation."""


def function_body(c_text: str, name: str) -> list[str]:
    """The statement lines of CasADi's ``static int <name>(...) { ... }``."""
    lines = c_text.splitlines()
    head = next((i for i, line in enumerate(lines)
                 if line.startswith(f"static int {name}(")), None)
    if head is None:
        raise LaneError(f"no function {name} in the generated code")
    end = next(i for i in range(head + 1, len(lines)) if lines[i] == "}")
    body = lines[head + 1:end]
    if not body or body[-1].strip() != "return 0;":
        raise LaneError(f"{name} does not end in 'return 0;'")
    return body[:-1]


def to_lanes(c_text: str, name: str = "casadi_f0") -> list[str]:
    """The lane statements of the generated function ``name`` (declarations as
    ``rl_lanes``, every other line translated or refused with LaneError)."""
    out = []
    for line in function_body(c_text, name):
        if _DECL.match(line):
            out.append(line.replace("casadi_real", "rl_lanes"))
        elif m := _ARG.match(line):
            out.append(f"{m[1]}{m[2]}=arg[{m[3]}][{m[4]}];")
        elif m := _CONST.match(line):
            out.append(f"{m[1]}{m[2]}=RL_LANES_SPLAT({m[3]});")
        elif _BINARY.match(line) or _NEG.match(line) or _STORE.match(line):
            out.append(line)
        elif (m := _CALL.match(line)) and m[2] in LANE_CALLS:
            out.append(f"{m[1]}{LANE_CALLS[m[2]]}({m[3]});")
        else:
            raise LaneError(f"no lane translation for the generated line {line.strip()!r}")
    return out
