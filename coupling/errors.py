"""Errors and warnings that GEARS reports to its users.

Every input problem is a :class:`GearsInputError` (exit code 2 at the command line). A run
that starts but cannot finish is a :class:`GearsRunError` (exit code 1); it carries the
results computed so far so that nothing is lost.
"""
from __future__ import annotations


class GearsError(Exception):
    """Base class of the errors the `gears` command reports without a traceback."""

    exit_code = 1


class GearsInputError(GearsError):
    """Bad input: a scene, a modes file or a command-line argument."""

    exit_code = 2


class SceneError(GearsInputError):
    """A scene file is wrong at one key.

    Parameters
    ----------
    file : str
        The scene file (or ``<string>`` for text given directly).
    key : str
        The key path, e.g. ``gears[0].backlash_m``.
    expected : str
        What was expected there, in words.
    got : object, optional
        What was found (omitted from the message when not given).
    """

    _NOTHING = object()

    def __init__(self, file: str, key: str, expected: str, got: object = _NOTHING):
        self.file, self.key, self.expected = file, key, expected
        self.got = None if got is self._NOTHING else got
        where = f"{file}: {key}" if key else file
        message = f"{where}: expected {expected}"
        if got is not self._NOTHING:
            message += f", got {_short(got)}"
        super().__init__(message)


class SceneWarning(UserWarning):
    """A value that is allowed but probably wrong, e.g. given in the wrong unit."""


class GearsRunError(GearsError):
    """A run that could not go on (divergence, no convergence). Keeps the partial result."""

    def __init__(self, message: str, partial=None):
        super().__init__(message)
        self.partial = partial


def _short(value: object, limit: int = 80) -> str:
    """A value found in a scene, spelt as TOML spells it (``true``, ``[1, 2]``,
    ``{ a = 1 }``, ``1979-05-27``), at most ``limit`` characters. Python's own spelling
    (``True``, ``datetime.date(...)``, ``{'a': 1}``) would not be what the user wrote."""
    parts: list[str] = []
    _toml(value, parts, limit)
    text = "".join(parts)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _toml(value: object, parts: list[str], limit: int) -> None:
    """Append ``value`` in TOML's spelling to ``parts``, stopping once they pass
    ``limit`` characters (a long or deeply nested value is cut anyway)."""
    import datetime

    if sum(map(len, parts)) > limit:
        return
    if hasattr(value, "dtype") and hasattr(value, "item") and not hasattr(value, "__len__"):
        value = value.item()                       # a NumPy scalar: its Python value
    if value is None:                              # TOML has no null: the key was empty
        parts.append("nothing")
    elif isinstance(value, bool):
        parts.append("true" if value else "false")
    elif isinstance(value, int):
        # Python refuses str() of ints beyond 4300 digits; such a one is cut anyway.
        parts.append(str(value) if value.bit_length() < 4 * limit else
                     f"an integer of {value.bit_length()} bits")
    elif isinstance(value, float):
        parts.append(repr(value))                  # 1e+300, inf, nan: TOML's spelling too
    elif isinstance(value, str):
        parts.append(_toml_string(value[:limit + 1]))
    elif isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        parts.append(value.isoformat())
    elif isinstance(value, (list, tuple)):
        _toml_items(value, parts, limit, "[", "]")
    elif isinstance(value, dict):
        _toml_items(value.items(), parts, limit, "{ ", " }")
    else:
        parts.append(repr(value))


def _toml_items(items, parts: list[str], limit: int, open_: str, close: str) -> None:
    """A TOML array (values) or inline table ((key, value) pairs) into ``parts``."""
    parts.append(open_)
    for i, item in enumerate(items):
        if sum(map(len, parts)) > limit:
            return
        if i:
            parts.append(", ")
        if isinstance(item, tuple) and open_ == "{ ":
            key, item = item
            parts.append(_toml_key(str(key)) + " = ")
        _toml(item, parts, limit)
    parts.append(close if parts[-1] != open_ else close.strip())


def _toml_key(key: str) -> str:
    bare = key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key)
    return key if bare else _toml_string(key, literal=False)


def _toml_string(text: str, literal: bool = True) -> str:
    """'text' (a literal string, as Python's repr writes most strings) when it can be
    one, else "text" with TOML's escapes."""
    if literal and "'" not in text and text.isprintable():
        return f"'{text}'"
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch.isprintable() or ch == " ":
            out.append(ch)
        else:
            out.append(f"\\u{ord(ch):04X}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08X}")
    return '"' + "".join(out) + '"'
