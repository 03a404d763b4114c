"""Input files checked against a JSON Schema (jsonschema), one line per mistake.

The shape of a file (which keys, which types, how many items, which words) is
written as a JSON Schema (draft 2020-12) and checked by :mod:`jsonschema`;
the values that need arithmetic (finite, inside the workspace, ...) are
checked by the file's reader afterwards. Every violation becomes one line
``"<file>: <field>: <reason>"`` with the field in the file's own spelling
(``box[2].x``, ``start[0]``).

A schema node may carry two keywords of ours, which jsonschema ignores:

``x-expect``
    What the node holds, e.g. ``"an array of 3 numbers [{unit}]"``; a type or
    size violation there reads ``expected <x-expect>, got <value>``.
``x-messages``
    ``{keyword: template}`` for a violated keyword (``minimum``, ``enum``,
    ``maxItems``, ``additionalProperties``, ...).

Templates are :meth:`str.format` strings with ``{value}`` (``repr``),
``{shown}`` (the value with its kind: ``string 'a'``), ``{count}`` (items),
``{key}`` / ``{keys}`` / ``{known}`` (unknown keys and the known ones) and any
``context`` the caller passes (e.g. ``unit``).

:func:`read_input` reads such a file, with one line when it cannot be read.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError as SchemaError

from .errors import ConfigError

__all__ = ["field_name", "read_input", "schema_problems", "show"]

#: Keywords whose violation means "not the expected kind or size" (x-expect applies).
_SHAPE = {"type", "minItems", "maxItems", "items", "prefixItems"}


def read_input(path: str | os.PathLike[str]) -> bytes:
    """The bytes of an input file.

    Raises
    ------
    ConfigError
        ``<file>: cannot be read (<reason>)``: missing, a folder, no permission.
    """
    try:
        return FilePath(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{FilePath(path)}: cannot be read ({exc.strerror or exc})") from exc


def show(v: object) -> str:
    """A value as the messages show it: ``string 'a'``, ``boolean True``, ``1.5``."""
    kind = {bool: "boolean", str: "string", list: "array", dict: "table"}.get(type(v))
    return f"{kind} {v!r}" if kind else repr(v)


def field_name(path: Iterable[str | int], one_based: Iterable[str] = ()) -> str:
    """``("box", 1, "x")`` -> ``"box[2].x"`` if ``"box"`` is in ``one_based``, else ``box[1].x``."""
    ones = set(one_based)
    out = ""
    last = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p + 1 if last in ones else p}]"
        else:
            out += f".{p}" if out else str(p)
            last = str(p)
    return out


def _position(instance: Any, path: Sequence[str | int]) -> tuple[int, ...]:
    """Document position of ``path`` (key order of the parsed file, array indices)."""
    pos: list[int] = []
    node = instance
    for p in path:
        if isinstance(p, int):
            pos.append(p)
            node = node[p] if isinstance(node, list) and p < len(node) else None
        elif isinstance(node, Mapping):
            keys = list(node)
            pos.append(keys.index(p) if p in keys else -1)  # -1: missing, listed first
            node = node.get(p)
        else:
            pos.append(-1)
    return tuple(pos)


Path = list[str | int]


def _lines(err: SchemaError, context: Mapping[str, Any]) -> list[tuple[Path, str, Path]]:
    """``(path, reason, where)`` of one jsonschema error (``where``: its place in the file)."""
    schema = err.schema if isinstance(err.schema, Mapping) else {}
    path = list(err.absolute_path)
    msgs = schema.get("x-messages", {})
    value = err.instance
    fill = {"value": value, "shown": show(value), **context}
    if isinstance(value, list | dict):
        fill["count"] = len(value)
    kw = err.validator
    if kw == "additionalProperties":
        known = list(schema.get("properties", {}))
        extra = [k for k in value if k not in known]
        fill.update(keys=sorted(extra), known=", ".join(known), allowed=sorted(known))
        if "additionalProperties" in msgs and "{key}" not in msgs["additionalProperties"]:
            return [(path, msgs["additionalProperties"].format(**fill), [*path, extra[0]])]
        template = msgs.get("additionalProperties", "unknown key (known: {known})")
        return [([*path, k], template.format(**{**fill, "key": k}), [*path, k]) for k in extra]
    if kw == "required":
        missing = [k for k in err.validator_value if k not in value]
        template = msgs.get("required", "missing")
        return [([*path, k], template.format(**{**fill, "key": k}), [*path, k]) for k in missing]
    if kw in msgs:
        reason = msgs[kw].format(**fill)
    elif kw in _SHAPE and "x-expect" in schema:
        reason = f"expected {schema['x-expect'].format(**fill)}, got {show(value)}"
    else:
        reason = " ".join(err.message.split())
    return [(path, reason, path)]


def schema_problems(
    data: Any,
    schema: Mapping[str, Any],
    source: str,
    *,
    context: Mapping[str, Any] | None = None,
    one_based: Iterable[str] = (),
) -> tuple[list[str], set[str]]:
    """Check ``data`` against ``schema``; one line per violation, in document order.

    Parameters
    ----------
    data : object
        The parsed file (TOML or JSON).
    schema : mapping
        A JSON Schema (draft 2020-12), with ``x-expect`` / ``x-messages``.
    source : str
        File name that starts every line (``""``: none).
    context : mapping, optional
        More names for the templates (e.g. ``{"unit": "mm"}``).
    one_based : iterable of str
        Arrays whose items the file's users count from 1 (``[[box]]`` sections).

    Returns
    -------
    tuple
        ``(lines, fields)``: the problem lines ``"<source>: <field>: <reason>"``
        and the set of the fields named (so the reader skips their values).
    """
    ctx = dict(context or {})
    found: list[tuple[tuple[int, ...], str, str]] = []
    for err in Draft202012Validator(schema).iter_errors(data):
        for path, reason, where in _lines(err, ctx):
            found.append((_position(data, where), field_name(path, one_based), reason))
    found.sort(key=lambda f: f[0])
    head = f"{source}: " if source else ""  # no file name: a mapping given in Python
    lines = [f"{head}{name}: {reason}" if name else f"{head}{reason}" for _, name, reason in found]
    return lines, {name for _, name, _ in found}
