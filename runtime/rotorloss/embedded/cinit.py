"""C99 designated initializers from a ctypes structure (the baked design).

The walk is generic over ``type(struct)._fields_``: scalars (int, long,
float, double), nested structures and arrays of either, so the bundle follows
whatever layout rotorloss.h declares.  Reals are printed so that they read
back to the same value: ``%.17g`` for double, ``%.9g`` with an ``f`` suffix
for float.
"""
from __future__ import annotations

import ctypes
import math

_INTS = (ctypes.c_int, ctypes.c_long, ctypes.c_short, ctypes.c_longlong,
         ctypes.c_uint, ctypes.c_ulong, ctypes.c_ushort, ctypes.c_ulonglong)
_REAL_TYPES = {"double": ctypes.c_double, "float": ctypes.c_float}
_PER_LINE = 4


class InitializerError(ValueError):
    """A value that cannot be baked (non-finite, wrong precision, unknown type)."""


def c_real(value: float, precision: str) -> str:
    """One real as a C literal that reads back to the same ``precision`` value.

    >>> c_real(1.0, "float"), c_real(0.1, "double"), c_real(1e-5, "float")
    ('1.0f', '0.10000000000000001', '9.99999975e-06f')
    """
    if not math.isfinite(value):
        raise InitializerError(f"non-finite value {value!r} cannot be baked into C")
    text = ("%.17g" if precision == "double" else "%.9g") % value
    if not any(ch in text for ch in ".eE"):
        text += ".0"
    return text + ("f" if precision == "float" else "")


def _is_int(ctype) -> bool:
    return any(ctype is t for t in _INTS)


def _scalar(value, ctype, precision, path):
    if _is_int(ctype):
        return str(int(value))
    if ctype is _REAL_TYPES[precision]:
        try:
            return c_real(float(value), precision)
        except InitializerError as e:
            raise InitializerError(f"{path}: {e}") from None
    raise InitializerError(f"{path}: field type {ctype.__name__} does not match a {precision} "
                           "build (or is not int/long/real)")


def _render(value, ctype, precision, path, indent):
    pad = "  " * (indent + 1)
    if isinstance(ctype, type) and issubclass(ctype, ctypes.Structure):
        lines = []
        for name, ftype in ctype._fields_:
            lines.append(f"{pad}.{name} = "
                         f"{_render(getattr(value, name), ftype, precision, f'{path}.{name}', indent + 1)},")
        return "{\n" + "\n".join(lines) + "\n" + "  " * indent + "}"
    if isinstance(ctype, type) and issubclass(ctype, ctypes.Array):
        etype, n = ctype._type_, ctype._length_
        if isinstance(etype, type) and issubclass(etype, (ctypes.Structure, ctypes.Array)):
            items = [f"{pad}[{i}] = {_render(value[i], etype, precision, f'{path}[{i}]', indent + 1)},"
                     for i in range(n)]
            return "{\n" + "\n".join(items) + "\n" + "  " * indent + "}"
        items = [_scalar(value[i], etype, precision, f"{path}[{i}]") for i in range(n)]
        if n <= _PER_LINE:
            return "{" + ", ".join(items) + "}"
        rows = [", ".join(items[i:i + _PER_LINE]) for i in range(0, n, _PER_LINE)]
        return "{\n" + ",\n".join(pad + r for r in rows) + "\n" + "  " * indent + "}"
    return _scalar(value, ctype, precision, path)


def repack(src: ctypes.Structure, cls: type) -> ctypes.Structure:
    """Copy ``src`` into a structure of layout ``cls`` with smaller array capacities.

    Matrices in the design are packed from the start of their arrays, so a
    tight layout keeps the leading entries; any non-zero entry that does not
    fit is an error (the capacities are too small for the design).
    """
    dst = cls()
    _repack_into(dst, src, cls, cls.__name__)
    return dst


def _repack_into(dst, src, cls, path):
    src_fields = dict(type(src)._fields_)
    for name, ftype in cls._fields_:
        if name not in src_fields:
            raise InitializerError(f"{path}.{name}: not in the design")
        value = getattr(src, name)
        if isinstance(ftype, type) and issubclass(ftype, ctypes.Structure):
            _repack_into(getattr(dst, name), value, ftype, f"{path}.{name}")
        elif isinstance(ftype, type) and issubclass(ftype, ctypes.Array):
            _repack_array(getattr(dst, name), value, ftype, f"{path}.{name}")
        else:
            setattr(dst, name, value)


def _repack_array(dst, src, ftype, path):
    etype, n = ftype._type_, ftype._length_
    if len(src) < n:
        raise InitializerError(f"{path}: {len(src)} entries in the design, {n} in the layout")
    if isinstance(etype, type) and issubclass(etype, ctypes.Structure):
        for i in range(n):
            _repack_into(dst[i], src[i], etype, f"{path}[{i}]")
        return
    for i in range(len(src)):
        if i < n:
            dst[i] = src[i]
        elif src[i] != 0:
            raise InitializerError(f"{path}[{i}] = {src[i]!r} does not fit the tight capacity {n}")


def designated_initializer(struct: ctypes.Structure, precision: str) -> str:
    """The C99 initializer ``{ .field = ..., ... }`` of a ctypes structure instance.

    Parameters
    ----------
    struct : ctypes.Structure
        Instance to bake; every field is printed by name, arrays entry by entry
        (nested structures as ``[i] = { ... }``).
    precision : {"float", "double"}
        The build's ``rl_real``; every real field must be of that ctypes type.

    Returns
    -------
    str
        Initializer text for ``const T name = <text>;``.
    """
    if precision not in _REAL_TYPES:
        raise InitializerError(f"precision must be 'float' or 'double', got {precision!r}")
    return _render(struct, type(struct), precision, type(struct).__name__, 0)
