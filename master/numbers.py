"""Numbers as the file formats define them, and numbers as messages print them.

Python's ``float()`` and ``int()`` accept more than the formats we read:
``float("1_0")`` is 10, ``float(" inf ")`` and ``float("nan")`` are numbers,
``int("٣")`` is 3 (any Unicode digit). The readers here follow the grammar
of each format instead:

- SSD / SSV attributes (XML Schema 1.0 ``xs:double`` and ``xs:integer``, the
  version the SSP 1.0 schemas are written in): :func:`xs_double`,
  :func:`xs_int`. Surrounding XML white space is allowed (the types
  *collapse* white space), digits are ASCII, the special values are exactly
  ``INF``, ``-INF`` and ``NaN``, and an exponent needs digits (libxml2's
  validator lets ``1e`` and ``1e-`` pass; the grammar does not).
- Sweep files (JSON, RFC 8259; TOML 1.0): the parsers already follow the
  grammar of numbers, except that Python's ``json`` module accepts
  ``NaN``, ``Infinity`` and ``-Infinity``; :func:`json_loads` refuses them.
  A number in a sweep must then *be* a number, not a string that Python could
  turn into one: :func:`number`.

:func:`plain` turns numpy scalars into Python numbers, so that messages print
``0.5``, not ``np.float64(0.5)``; :func:`plain_text` removes such reprs from a
message that already holds them.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

__all__ = ["json_loads", "number", "plain", "plain_text", "xs_double", "xs_int"]

_XML_SPACE = " \t\r\n"
_DOUBLE = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?")
_SPECIAL = {"INF": math.inf, "-INF": -math.inf, "NaN": math.nan}
_INT = re.compile(r"[+-]?[0-9]+")
_NP_REPR = re.compile(r"np\.(?:float|int|uint|bool|complex|str)\w*\(([^()]*)\)")


def xs_double(raw: str) -> float:
    """An ``xs:double`` lexical value as a float.

    Parameters
    ----------
    raw : str
        The attribute text.

    Returns
    -------
    float
        May be ``inf``, ``-inf`` or ``nan`` (written ``INF``, ``-INF``, ``NaN``).

    Raises
    ------
    ValueError
        ``raw`` is not in the lexical space of ``xs:double`` (for example
        ``1_0``, ``nan``, ``inf``, ``0x10`` or ``1,5``).
    """
    s = str(raw).strip(_XML_SPACE)
    if s in _SPECIAL:
        return _SPECIAL[s]
    if not _DOUBLE.fullmatch(s):
        raise ValueError(f"{raw!r} is not an xs:double")
    return float(s)  # may overflow to +-inf, as the XML Schema rounding rule says


def xs_int(raw: str) -> int:
    """An ``xs:int`` / ``xs:integer`` lexical value as an int (range not checked).

    Raises
    ------
    ValueError
        Not an optional sign followed by ASCII digits (``1_0``, ``1.0``, ``0x1``).
    """
    s = str(raw).strip(_XML_SPACE)
    if not _INT.fullmatch(s):
        raise ValueError(f"{raw!r} is not an integer")
    return int(s)


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def json_loads(raw: str | bytes) -> Any:
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity`` (not JSON).

    Raises
    ------
    ValueError
        Those constants (``json.JSONDecodeError`` for every other syntax error).
    """
    return json.loads(raw, parse_constant=_refuse_constant)


def number(value: Any, what: str, *, integer: bool = False) -> int | float:
    """A value read from JSON / TOML that must be a number.

    Parameters
    ----------
    value : Any
        The parsed value.
    what : str
        Name of the setting, for the message.
    integer : bool
        Require an integer (a float with an integral value is not one).

    Returns
    -------
    int or float

    Raises
    ------
    ConfigError
        A string (``"1_0"``, ``"10"``), a boolean, or a float where an
        integer is required.
    """
    from .errors import ConfigError  # here: crane_cosim.master.errors imports this module

    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{what}: expected {kind}, got {plain(value)!r}")
    if integer and not isinstance(value, int):
        raise ConfigError(f"{what}: expected an integer, got {value!r}")
    return value


def plain(value: Any) -> Any:
    """``value`` with numpy scalars (also inside lists, tuples, dicts) made Python numbers."""
    item = getattr(value, "item", None)
    if item is not None and type(value).__module__ == "numpy" and getattr(value, "ndim", 1) == 0:
        return item()
    if isinstance(value, list | tuple):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {plain(k): plain(v) for k, v in value.items()}
    return value


def plain_text(text: str) -> str:
    """``text`` with every ``np.float64(x)``-style repr replaced by ``x``."""
    return _NP_REPR.sub(r"\1", text)
