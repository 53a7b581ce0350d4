"""The C structs Python and C share, read from their C headers.

The headers (csrc/rotorloss.h, csrc/world.h, the generated rl_laws_api.h) are
the single source of truth for the layouts: this module parses their
``#define`` constants and ``typedef struct { ... } name;`` blocks (one field
per line, types int, long, double, rl_real, pointers or structs defined
before) into ``ctypes.Structure`` classes.  The compiled library reports
``sizeof`` of each struct (``rl_layout_sizeof``), and
:func:`check_layout` refuses a library whose layout differs.
"""
from __future__ import annotations

import ctypes
import re
from pathlib import Path

_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_DEFINE = re.compile(r"^\s*#\s*define\s+(RL_\w+)\s+\(?\s*(-?\d+)\s*\)?\s*$", re.M)
_STRUCT = re.compile(r"typedef\s+struct\s*\{(.*?)\}\s*(\w+)\s*;", re.S)
_FIELD = re.compile(r"^(const\s+)?(\w+)\s*(\*?)\s*(\w+)\s*((?:\[[^\]]+\])*)$")


class LayoutError(RuntimeError):
    """A header the parser does not understand, or a library of another layout."""


def defines(text, overrides=None):
    """Integer ``#define RL_*`` constants of a header (first definition wins,
    as with ``#ifndef`` guards; ``overrides`` win over both)."""
    out = {}
    for name, value in _DEFINE.findall(_COMMENT.sub("", text)):
        out.setdefault(name, int(value))
    out.update(overrides or {})
    return out


def _dim(expr, consts):
    """Value of an array size: integers and RL_* constants joined by * and +
    (products first)."""
    total, term = 0, 1
    for tok in re.findall(r"\w+|\S", expr):
        if tok == "*":
            continue
        if tok == "+":
            total, term = total + term, 1
        elif tok.isdigit():
            term *= int(tok)
        elif tok in consts:
            term *= consts[tok]
        else:
            raise LayoutError(f"array size {expr!r}: unknown constant {tok!r}")
    return total + term


def parse_structs(text, consts, real, known=None):
    """ctypes classes for every struct typedef in ``text``.

    real : ctypes type of ``rl_real`` (c_double or c_float).
    known : struct classes already parsed (from an included header).
    """
    types = {"int": ctypes.c_int, "long": ctypes.c_long, "double": ctypes.c_double,
             "rl_real": real}
    structs = dict(known or {})
    for body, name in _STRUCT.findall(_COMMENT.sub("", text)):
        fields = []
        for line in (ln.strip() for ln in body.split(";")):
            if not line:
                continue
            m = _FIELD.match(" ".join(line.split()))
            if not m:
                raise LayoutError(f"struct {name}: cannot read field {line!r}")
            _const, tname, pointer, fname, dims = m.groups()
            if pointer:
                ctype = ctypes.c_void_p
            elif tname in types:
                ctype = types[tname]
            elif tname in structs:
                ctype = structs[tname]
            else:
                raise LayoutError(f"struct {name}: unknown type {tname!r}")
            for d in reversed(re.findall(r"\[([^\]]+)\]", dims)):
                ctype = ctype * _dim(d, consts)
            fields.append((fname, ctype))
        structs[name] = type(name, (ctypes.Structure,), {"_fields_": fields})
    return structs


def load_layout(headers, real, overrides=None):
    """Parse ``headers`` (paths, in include order) into {name: ctypes class},
    with their constants in ``["#defines"]``."""
    texts = [Path(h).read_text() for h in headers]
    consts = {}
    for t in texts:
        for k, v in defines(t).items():
            consts.setdefault(k, v)
    consts.update(overrides or {})
    structs = {}
    for t in texts:
        structs = parse_structs(t, consts, real, structs)
    structs["#defines"] = consts
    return structs


LAYOUT_ORDER = ("rl_design", "rl_inner_design", "rl_controller", "rl_world_config",
                "rl_world_summary")


def check_layout(lib, structs):
    """Refuse a compiled library whose struct sizes differ from the parsed ones."""
    fn = lib.rl_layout_sizeof
    fn.restype = ctypes.c_long
    fn.argtypes = [ctypes.c_int]
    for i, name in enumerate(LAYOUT_ORDER):
        c_size, py_size = fn(i), ctypes.sizeof(structs[name])
        if c_size != py_size:
            raise LayoutError(f"struct {name}: {c_size} bytes in C, {py_size} parsed from the header")


def to_dict(obj):
    """A ctypes struct (or array) as plain Python data (JSON-ready)."""
    if isinstance(obj, ctypes.Structure):
        return {name: to_dict(getattr(obj, name)) for name, _t in obj._fields_}
    if isinstance(obj, ctypes.Array):
        return [to_dict(v) for v in obj]
    return obj


def from_dict(cls, data):
    """The inverse of :func:`to_dict` for class ``cls``."""
    obj = cls()
    for name, ctype in cls._fields_:
        if name in data:
            _assign(obj, name, ctype, data[name])
    return obj


def _assign(obj, name, ctype, value):
    if isinstance(ctype, type) and issubclass(ctype, ctypes.Structure):
        setattr(obj, name, from_dict(ctype, value))
    elif isinstance(ctype, type) and issubclass(ctype, ctypes.Array):
        arr = getattr(obj, name)
        elem = ctype._type_
        if isinstance(elem, type) and issubclass(elem, ctypes.Structure):
            for i, item in enumerate(value):
                arr[i] = from_dict(elem, item)
        else:
            if len(value) > len(arr):
                raise LayoutError(f"field {name}: {len(value)} values for {len(arr)} slots")
            arr[:len(value)] = list(value)
    else:
        setattr(obj, name, value)
