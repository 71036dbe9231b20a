"""A small declarative schema for TOML tables -> frozen dataclasses.

Each scene section is a frozen dataclass whose fields carry their documentation, unit, bounds
and plausible range in the field metadata (see :func:`key`). :func:`build` turns a parsed
TOML table into such an object, checking every key; problems raise
:class:`~coupling.errors.SceneError` naming the file, the key path and what was expected.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
import warnings
from typing import Any

from coupling.errors import SceneError, SceneWarning

Vec3 = tuple[float, float, float]


def key(doc: str, *, unit: str = "", default: Any = dataclasses.MISSING, gt=None, ge=None,
        lt=None, le=None, choices=None, plausible=None, default_factory=dataclasses.MISSING):
    """A documented scene key.

    Parameters
    ----------
    doc : str
        One line of documentation (shown by ``gears check --keys``).
    unit : str
        The SI unit, for documentation (the unit is also in the key's name).
    gt, ge, lt, le : float, optional
        Hard bounds: a value outside them is an error.
    choices : tuple of str, optional
        The allowed values of a string key.
    plausible : (float, float), optional
        The range of plausible magnitudes; a value outside gets a :class:`SceneWarning`
        suggesting a unit mistake.
    """
    meta = dict(doc=doc, unit=unit, gt=gt, ge=ge, lt=lt, le=le, choices=choices,
                plausible=plausible)
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def build(cls, table: Any, path: str, file: str):
    """Build the dataclass ``cls`` from a TOML table, validating every key."""
    if not isinstance(table, dict):
        raise SceneError(file, path, f"a table of {cls.__name__} keys", table)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in table:
        if name not in fields:
            near = difflib.get_close_matches(str(name), list(fields), n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            valid = ", ".join(fields)
            raise SceneError(file, _join(path, name),
                             f"a known key{hint}; valid keys here: {valid}")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, f in fields.items():
        where = _join(path, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise SceneError(file, where, f"a value ({_describe(hints[name], f)}); "
                                 "this key is required")
            continue
        values[name] = _convert(hints[name], table[name], where, file, f)
    obj = cls(**values)
    check = getattr(obj, "_check", None)
    if check is not None:
        check(path, file)
    return obj


INT64 = (-2 ** 63, 2 ** 63 - 1)


def check_integers(table: Any, file: str, path: str = "") -> None:
    """Reject integers outside TOML's 64-bit range anywhere in a parsed document.

    TOML integers are 64-bit, but :mod:`tomllib` returns Python ints of any size; such a
    value cannot be shown in a message (Python refuses ``str`` of ints beyond 4300 digits)
    nor converted to a float. Walks the tree without recursion (TOML nests deeply).
    """
    stack = [(path, table)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, dict):        # reversed: report the first one in the file
            stack.extend(reversed([(_join(where, k), v) for k, v in value.items()]))
        elif isinstance(value, list):
            stack.extend(reversed([(f"{where}[{i}]", v) for i, v in enumerate(value)]))
        elif (isinstance(value, int) and not isinstance(value, bool)
              and not INT64[0] <= value <= INT64[1]):
            raise SceneError(file, where, "an integer within TOML's 64-bit range, -2^63 to "
                             f"2^63 - 1 (this one has {value.bit_length()} bits)")


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else str(name)


def _describe(tp, f=None) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        text = "a number"
    elif tp is int:
        text = "a whole number"
    elif tp is bool:
        text = "true or false"
    elif tp is str:
        text = "a string"
        if f is not None and f.metadata.get("choices"):
            text = "one of " + ", ".join(repr(c) for c in f.metadata["choices"])
    elif tp == Vec3:
        text = "a list of 3 numbers"
    elif dataclasses.is_dataclass(tp):
        text = f"a table ({tp.__name__})"
    elif origin is tuple:
        args = typing.get_args(tp)
        text = f"a list of {_describe(args[0])}" if args[-1] is Ellipsis else "a list"
    elif origin in (typing.Union, types.UnionType):
        text = " or ".join(_describe(a) for a in typing.get_args(tp) if a is not type(None))
    else:
        text = str(tp)
    if f is not None and f.metadata.get("unit"):
        text += f" in {f.metadata['unit']}"
    return text


def _convert(tp, value, where, file, f=None):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(args[0], value, where, file, f)
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(file, where, "true or false", value)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(file, where, _describe(tp, f), value)
        try:
            value = float(value)
        except OverflowError:       # an integer beyond the range of floats
            raise SceneError(file, where, "a finite number") from None
        if not math.isfinite(value):
            raise SceneError(file, where, "a finite number", value)
        _check_bounds(value, where, file, f)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(file, where, _describe(tp, f), value)
        _check_bounds(value, where, file, f)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(file, where, _describe(tp, f), value)
        choices = f.metadata.get("choices") if f is not None else None
        if choices and value not in choices:
            near = difflib.get_close_matches(value, choices, n=1, cutoff=0.5)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise SceneError(file, where, "one of " + ", ".join(map(repr, choices)) + hint,
                             value)
        return value
    if tp == Vec3:
        if not isinstance(value, list) or len(value) != 3:
            raise SceneError(file, where, "a list of 3 numbers", value)
        return tuple(_convert(float, v, f"{where}[{i}]", file) for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        return build(tp, value, where, file)
    if origin is tuple:
        (item,) = [a for a in typing.get_args(tp) if a is not Ellipsis]
        if not isinstance(value, list):
            raise SceneError(file, where, _describe(tp, f), value)
        out = tuple(_convert(item, v, f"{where}[{i}]", file, f if item is float else None)
                    for i, v in enumerate(value))
        return out
    raise TypeError(f"schema: unsupported type {tp!r} at {where}")  # a bug in the schema


def _check_bounds(value, where, file, f):
    if f is None:
        return
    m = f.metadata
    unit = f" {m['unit']}" if m.get("unit") else ""
    for bound, ok, words in (("gt", lambda v, b: v > b, "greater than"),
                             ("ge", lambda v, b: v >= b, "at least"),
                             ("lt", lambda v, b: v < b, "less than"),
                             ("le", lambda v, b: v <= b, "at most")):
        b = m.get(bound)
        if b is not None and not ok(value, b):
            raise SceneError(file, where, f"a value {words} {b}{unit}", value)
    plausible = m.get("plausible")
    if plausible and value != 0 and not (plausible[0] <= abs(value) <= plausible[1]):
        warnings.warn(SceneWarning(
            f"{file}: {where} = {value}{unit} is outside the plausible range "
            f"{plausible[0]:g} to {plausible[1]:g}{unit}; was it given in another unit?"),
            stacklevel=2)


def documented_keys(cls, prefix: str = ""):
    """Yield (key path, type description, doc) for every key of a section, recursively."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        path = _join(prefix, f.name)
        yield path, _describe(tp, f), f.metadata.get("doc", "")
        inner = tp
        if typing.get_origin(tp) is tuple:
            inner = typing.get_args(tp)[0]
        if typing.get_origin(inner) in (typing.Union, types.UnionType):
            inner = [a for a in typing.get_args(inner) if a is not type(None)][0]
        if dataclasses.is_dataclass(inner):
            sub = path + ("[]" if typing.get_origin(tp) is tuple else "")
            yield from documented_keys(inner, sub)
