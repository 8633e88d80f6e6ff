"""A small TOML writer for the configuration file: scalars, 3-vectors, tables and comments.

The configuration needs to write a fixed set of value kinds (finite floats, integers, booleans,
strings and flat arrays of numbers) under ``[table]`` and ``[[array.of.tables]]`` headers, with a
comment before each key. tomli-w writes no comments, and the persisted file is meant to stay
documented after a parameter change rewrites it, so these few functions do the writing instead.
Output follows TOML 1.0 and is read back by the standard library's ``tomllib``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}

Scalar = bool | int | float | str
TomlValue = Scalar | Sequence[int | float]


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_key(key: str) -> str:
    """A key as written: bare when it can be, else quoted."""
    return key if _BARE_KEY.match(key) else toml_string(key)


def toml_float(value: float) -> str:
    """A finite float in the shortest form that reads back to the same double.

    Python's ``repr`` is already valid TOML for finite floats (``0.023``, ``1e-09``, ``-0.0``,
    ``1e+16``); NaN and infinities are refused because the configuration never holds them.
    """
    if not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    return repr(float(value))


def toml_value(value: TomlValue) -> str:
    """One value: boolean, integer, float, string or a flat array of numbers."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return toml_float(value)
    if isinstance(value, str):
        return toml_string(value)
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def comment_lines(text: str) -> list[str]:
    """``text`` as ``# ...`` lines, one per line of text (blank lines become a bare ``#``)."""
    return [f"# {line}".rstrip() for line in text.splitlines()]
