"""The shape of a sweep file (``.toml`` / ``.json``) as a JSON Schema (``docs/sweeps.md``).

:func:`check_sweep_shape` runs before :func:`crane_cosim.app.sweep.parse_sweep` reads
the values: which sections and keys exist, and the kind of each (tables,
arrays of tables, integers, booleans). The values themselves (parameter
names, value lists, distributions) are checked by ``parse_sweep``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from crane_cosim.master.errors import ConfigError
from crane_cosim.master.schema import schema_problems

__all__ = ["SWEEP_SCHEMA", "check_sweep_shape"]

_TABLE = {"type": "object", "x-expect": "a table"}
_BOOL = {"type": "boolean", "x-messages": {"type": "expected true or false, got {value!r}"}}
_POSITIVE = {  # a number > 0, or false / null for "none" (checked further by parse_sweep)
    "type": ["number", "boolean", "null"],
    "x-messages": {"type": "expected a number > 0, got {value!r}"},
}
_LAYOUT_KEYS = (
    "n_boxes",
    "min_boxes",
    "max_boxes",
    "load_radius",
    "margin",
    "min_gap",
    "size",
    "path_spread",
)

#: JSON Schema (draft 2020-12) of a sweep file, with the x-expect / x-messages of master.schema.
SWEEP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "properties": {
        "name": {"type": "string", "x-expect": "a string"},
        "app": {"type": "string", "x-expect": "a string (an application name)"},
        "description": {"type": "string", "x-expect": "a string"},
        "seed": {"type": "integer", "x-messages": {"type": "expected an integer, got {value!r}"}},
        "base": {**_TABLE, "properties": {"extra": _TABLE}},
        "grid": _TABLE,
        "zip": _TABLE,
        "case": {
            "type": "array",
            "items": {
                "type": "object",
                "x-messages": {"type": "expected an array of tables ([[case]])"},
            },
            "x-messages": {"type": "expected an array of tables ([[case]])"},
        },
        "random": {
            **_TABLE,
            "properties": {
                "samples": {
                    "type": "integer",
                    "minimum": 1,
                    "x-messages": {
                        "type": "expected an integer >= 1, got {value!r}",
                        "minimum": "expected an integer >= 1, got {value!r}",
                    },
                }
            },
        },
        "layout": {
            **_TABLE,
            "properties": {key: {} for key in _LAYOUT_KEYS},
            "additionalProperties": False,
            "x-messages": {"additionalProperties": "unknown keys {keys}"},
        },
        "keep_runs": _BOOL,
        "run_plots": _BOOL,
        "retry_failed": _BOOL,
        "timeout_s": _POSITIVE,
        "settle_after_s": _POSITIVE,
        "interval": _POSITIVE,
        "plot": {
            "type": "array",
            "x-expect": "an array of tables ([[plot]])",
            "items": {
                "type": "object",
                "properties": {"x": {}, "y": {}, "by": {}},
                "required": ["x", "y"],
                "additionalProperties": False,
                "x-messages": dict.fromkeys(
                    ("type", "required", "additionalProperties"),
                    "expected tables with keys x, y (and by), got {value!r}",
                ),
            },
        },
    },
    "additionalProperties": False,
    "x-messages": {
        "type": "expected a table at the top level",
        "additionalProperties": "unknown keys {keys}; allowed: {allowed}",
    },
}


def check_sweep_shape(data: Mapping[str, Any], source: Path | None = None) -> None:
    """Check ``data`` (a parsed sweep file) against :data:`SWEEP_SCHEMA`.

    Raises
    ------
    ConfigError
        The first mistake (``FILE: FIELD: reason``) and the count of the
        others; ``problems`` lists each.
    """
    lines, _ = schema_problems(
        data, SWEEP_SCHEMA, str(source) if source else "", one_based=("plot", "case")
    )
    if lines:
        more = f" (+{len(lines) - 1} more)" if len(lines) > 1 else ""
        raise ConfigError(lines[0] + more, lines)
