"""Layout files: a transport world in TOML (workspace, start, goal, boxes).

Format (``docs/layouts.md``; examples in ``scenarios/layouts/``)::

    version = 1                    # optional; only 1 exists
    name = "paper"                 # optional label
    units = "m"                    # optional: "m" (default) or "mm", for every length
    start = [0.05, 0.10, 0.0]      # optional: load bottom-face centre (x, y, z)
    goal = [1.05, 0.65, 0.32]      # optional (defaults: the paper's start and goal)

    [workspace]                    # optional (default: the paper's 1.2 x 0.75 x 0.35 m)
    size = [1.2, 0.75, 0.35]

    [[box]]                        # one table per box, standing on the floor
    name = "A"                     # optional label
    x = [0.55, 0.67]               # footprint x_min, x_max
    y = [0.05, 0.50]               # footprint y_min, y_max
    height = 0.18                  # flat top above the floor

Boxes are given by their min/max extents per axis (not centre and size): a
box stands on the floor, so x and y ranges and the top height are all there
is. Lengths are metres unless ``units = "mm"``, which converts every length of
the file once, on reading.

Every mistake is one line ``FILE: FIELD: what is wrong``, for instance
``wall.toml: box[3].x: [1.1, 1.3] m reaches outside the workspace (x in
[0, 1.2] m)``. :func:`load_layout` collects all of them and raises one
:class:`~crane_cosim.master.errors.ConfigError` whose ``problems`` lists each (the CLI's
exit code 2).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace, boxes_array
from crane_cosim.crane_components.layout import Layout
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.search import load_gap
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.schema import read_input, schema_problems
from crane_cosim.master.system import SystemSpec

from .scenario import N_SLOTS, PAPER_GOAL, PAPER_START

__all__ = [
    "EXIT_INFEASIBLE",
    "apply_layout",
    "layout_parameters",
    "layout_toml",
    "load_layout",
    "parse_layout",
]

#: Exit code of ``crane-cosim layout check`` when no route keeps the planner's margin.
EXIT_INFEASIBLE = 4
_UNITS = {"m": 1.0, "mm": 1e-3}

_NUMBER = {"type": "number", "x-expect": "a number [{unit}]"}
_STRING = {"type": "string", "x-expect": "a string"}


def _vector(n: int) -> dict[str, Any]:
    return {
        "type": "array",
        "items": _NUMBER,
        "minItems": n,
        "maxItems": n,
        "x-expect": f"an array of {n} numbers [{{unit}}]",
    }


#: The shape of a layout file (JSON Schema, checked by master.schema); values are checked after.
LAYOUT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "properties": {
        "version": {"const": 1, "x-messages": {"const": "{shown} is not supported (only 1)"}},
        "name": _STRING,
        "units": {"enum": list(_UNITS), "x-messages": {"enum": '{shown}: expected "m" or "mm"'}},
        "start": _vector(3),
        "goal": _vector(3),
        "workspace": {
            "type": "object",
            "x-expect": "a table",
            "properties": {"size": _vector(3)},
            "additionalProperties": False,
        },
        "box": {
            "type": "array",
            "maxItems": N_SLOTS,
            "x-messages": {
                "type": "expected an array of tables ([[box]] sections)",
                "maxItems": f"{{count}} boxes: at most {N_SLOTS} (the FMUs' obstacle slots)",
            },
            "items": {
                "type": "object",
                "x-messages": {"type": "expected an array of tables ([[box]] sections)"},
                "properties": {
                    "name": _STRING,
                    "x": _vector(2),
                    "y": _vector(2),
                    "height": _NUMBER,
                },
                "required": ["x", "y", "height"],
                "additionalProperties": False,
            },
        },
    },
    "additionalProperties": False,
}


class _Reader:
    """One pass over the parsed TOML after the schema check; collects one line per problem."""

    def __init__(self, src: str, data: Mapping[str, Any]) -> None:
        self.src = src
        self.unit = data.get("units", "m") if data.get("units", "m") in _UNITS else "m"
        self.scale = _UNITS[self.unit]
        self.problems, self.failed = schema_problems(
            data, LAYOUT_SCHEMA, src, context={"unit": self.unit}, one_based=("box",)
        )

    def bad(self, field: str, reason: str) -> None:
        self.problems.append(f"{self.src}: {field}: {reason}")

    def skip(self, field: str) -> bool:
        """True if the schema check already named ``field`` or a part of it."""
        return any(f == field or f.startswith((f"{field}.", f"{field}[")) for f in self.failed)

    def length(self, field: str, v: object, *, nonneg: bool = False) -> float | None:
        if self.skip(field):
            return None
        x = float(v) * self.scale  # type: ignore[arg-type]
        if not math.isfinite(x):
            self.bad(field, f"{v!r} is not finite")
            return None
        if nonneg and x < 0.0:
            self.bad(field, f"{v!r} {self.unit} is negative")
            return None
        return x

    def vector(self, field: str, v: object, n: int, **kw: bool) -> list[float] | None:
        if self.skip(field):
            return None
        assert isinstance(v, list)  # the schema says so
        out = [self.length(f"{field}[{k}]", c, **kw) for k, c in enumerate(v)]
        return None if any(c is None for c in out) else out  # type: ignore[return-value]


def _m(v: float) -> str:
    return f"{v:g}"


def parse_layout(data: Mapping[str, Any], source: str | os.PathLike[str] = "<layout>") -> Layout:
    """Check a parsed layout table and build the :class:`~crane_components.layout.Layout`.

    Parameters
    ----------
    data : mapping
        The TOML document (see the module docstring).
    source : str or PathLike
        File name used in the messages.

    Raises
    ------
    ConfigError
        One line per mistake in ``problems`` (the message is the first one and
        the count).
    """
    src = str(source)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{src}: expected a table at the top level")
    r = _Reader(src, data)  # the schema check: keys, types, sizes, words
    name = data.get("name", Path(src).stem)
    if r.skip("name"):
        name = Path(src).stem
    # workspace
    ws = Workspace()
    wst = data.get("workspace", {})
    if not r.skip("workspace"):
        if "size" in wst:
            size = r.vector("workspace.size", wst["size"], 3)
            if size is not None:
                if min(size) <= 0.0:
                    r.bad("workspace.size", f"{wst['size']!r} {r.unit}: every side must be > 0")
                else:
                    ws = Workspace(*size)
    # start and goal
    ends: dict[str, tuple[float, float, float] | None] = {}
    for which, default in (("start", PAPER_START), ("goal", PAPER_GOAL)):
        if which not in data:
            ends[which] = tuple(default)  # type: ignore[assignment]
            continue
        v = r.vector(which, data[which], 3)
        ends[which] = None if v is None else (v[0], v[1], v[2])
    R, h = DEFAULT_PARAMETERS.load_radius, DEFAULT_PARAMETERS.load_height
    reach = ((R, ws.x_size - R), (R, ws.y_size - R), (0.0, ws.z_size - h))
    for which, p in ends.items():
        if p is None:
            continue
        for k, (axis, (lo, hi)) in enumerate(zip("xyz", reach, strict=True)):
            if not lo - 1e-9 <= p[k] <= hi + 1e-9:
                r.bad(
                    which,
                    f"{axis} = {_m(p[k] / r.scale)} {r.unit} is outside the load's reachable "
                    f"range [{_m(lo / r.scale)}, {_m(hi / r.scale)}] {r.unit} (the load column, "
                    f"radius {R:g} m and height {h:g} m, stays inside the workspace)",
                )
    # boxes
    raw = data.get("box", [])
    if not isinstance(raw, list) or not all(isinstance(b, Mapping) for b in raw):
        raw = []  # named by the schema check
    boxes: list[Box | None] = []
    for k, b in enumerate(raw, start=1):
        boxes.append(_box(r, f"box[{k}]", b, ws))
    # start and goal inside a box (the load column overlapping it)
    good = [b for b in boxes if b is not None]
    if good:
        lo, hi = boxes_array(good)
        labels = [f"box[{k}]" for k, b in enumerate(boxes, start=1) if b is not None]
        for which, p in ends.items():
            if p is None:
                continue
            for j in range(len(good)):
                g = float(load_gap([list(p)], lo[j : j + 1], hi[j : j + 1], R, h)[0])
                if g < 0.0:
                    r.bad(
                        which,
                        f"({', '.join(_m(c / r.scale) for c in p)}) {r.unit}: the load column "
                        f"there (radius {R:g} m, height {h:g} m) is inside {labels[j]}",
                    )
    if r.problems:
        n = len(r.problems)
        more = f" (+{n - 1} more; 'crane-cosim layout check' lists all)" if n > 1 else ""
        raise ConfigError(r.problems[0] + more, r.problems)
    try:
        return Layout(tuple(good), ends["start"], ends["goal"], ws, name)  # type: ignore[arg-type]
    except ParameterError as e:  # pragma: no cover - every case is checked above
        raise ConfigError(f"{src}: {e.name}: {e.reason}") from None


def _box(r: _Reader, field: str, b: Mapping[str, Any], ws: Workspace) -> Box | None:
    n0 = len(r.problems)
    ext: dict[str, tuple[float, float]] = {}
    for axis, size in (("x", ws.x_size), ("y", ws.y_size)):
        if axis not in b:
            continue
        v = r.vector(f"{field}.{axis}", b[axis], 2)
        if v is None:
            continue
        lo, hi = v
        if hi <= lo:
            r.bad(
                f"{field}.{axis}",
                f"{b[axis]!r} {r.unit}: max must be > min (negative or zero size)",
            )
            continue
        if lo < -1e-12 or hi > size + 1e-12:
            r.bad(
                f"{field}.{axis}",
                f"{b[axis]!r} {r.unit} reaches outside the workspace "
                f"({axis} in [0, {_m(size / r.scale)}] {r.unit})",
            )
            continue
        ext[axis] = (lo, hi)
    if "height" not in b:
        return None
    height = r.length(f"{field}.height", b["height"], nonneg=True)
    if height is not None and height > ws.z_size + 1e-12:
        r.bad(
            f"{field}.height",
            f"{b['height']!r} {r.unit} is above the workspace (z in "
            f"[0, {_m(ws.z_size / r.scale)}] {r.unit})",
        )
        height = None
    if len(r.problems) > n0 or height is None or len(ext) < 2:
        return None
    return Box(ext["x"][0], ext["x"][1], ext["y"][0], ext["y"][1], height)


def load_layout(path: str | os.PathLike[str]) -> Layout:
    """Read and check a layout file (TOML).

    Raises
    ------
    ConfigError
        The file is missing, not TOML, or has mistakes (one line each in
        ``problems``).
    """
    p = Path(path)
    raw = read_input(p)
    try:
        data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        msg = " ".join(str(exc).split())
        raise ConfigError(f"{p}: not a valid TOML layout file ({msg})") from exc
    return parse_layout(data, p)


def layout_toml(layout: Layout, comment: str = "") -> str:
    """The layout as a layout file (metres, whole-micrometre numbers)."""

    def num(v: float) -> str:
        return repr(round(float(v), 6))

    def vec(v: tuple[float, ...]) -> str:
        return "[" + ", ".join(num(c) for c in v) + "]"

    ws = layout.workspace
    lines = [f"# {line}".rstrip() for line in comment.splitlines()] if comment else []
    lines += [
        "version = 1",
        f"name = {json.dumps(layout.name)}",
        'units = "m"',
        f"start = {vec(layout.start)}",
        f"goal = {vec(layout.goal)}",
        "",
        "[workspace]",
        f"size = {vec((ws.x_size, ws.y_size, ws.z_size))}",
    ]
    for b in layout.boxes:
        lines += [
            "",
            "[[box]]",
            f"x = {vec((b.x_min, b.x_max))}",
            f"y = {vec((b.y_min, b.y_max))}",
            f"height = {num(b.height)}",
        ]
    return "\n".join(lines) + "\n"


def layout_parameters(layout: Layout) -> dict[str, dict[str, float | int]]:
    """Parameter bindings that put ``layout`` into the crane system, per instance.

    The sensor's and the planner's obstacle slots and workspace, the planner's
    goal ``x_g, y_g, z_g`` and the plant's start ``x0, y0, z0``.
    """
    ws = layout.workspace
    world: dict[str, float | int] = {
        "x_size": ws.x_size,
        "y_size": ws.y_size,
        "z_size": ws.z_size,
        "obstacle_count": len(layout.boxes),
    }
    for i, b in enumerate(layout.boxes, start=1):
        for f in ("x_min", "x_max", "y_min", "y_max", "height"):
            world[f"obstacle[{i}].{f}"] = float(getattr(b, f))
    gx, gy, gz = layout.goal
    sx, sy, sz = layout.start
    return {
        "sensor": dict(world),
        "planner": {**world, "x_g": gx, "y_g": gy, "z_g": gz},
        "plant": {"x0": sx, "y0": sy, "z0": sz},
    }


def apply_layout(spec: SystemSpec, layout: Layout) -> SystemSpec:
    """``spec`` with the true world of the sensor, the planner's goal and the plant's start.

    Every obstacle slot binding of the sensor and the planner is replaced (slots
    the layout does not use are dropped), so the sensor sees, the planner aims
    for and the rating (:func:`crane_cosim.app.summary.layout_from_parameters`) uses one
    and the same world.

    Raises
    ------
    ConfigError
        The system has no instance named ``sensor``, ``planner`` or ``plant``.
    """
    names = {c.name for c in spec.components}
    missing = [n for n in ("sensor", "planner", "plant") if n not in names]
    if missing:
        raise ConfigError(
            f"--layout: the system has no instance {missing[0]!r} "
            "(a layout sets the world of 'sensor', 'planner' and 'plant')"
        )
    bind = layout_parameters(layout)
    comps = []
    for c in spec.components:
        if c.name not in bind:
            comps.append(c)
            continue
        kept = {
            k: v
            for k, v in c.parameters.items()
            if not (k.startswith("obstacle[") or k == "obstacle_count")
        }
        comps.append(replace(c, parameters={**kept, **bind[c.name]}))
    return replace(spec, components=tuple(comps))


def check_report(layout: Layout, needed: float | None = None) -> tuple[bool, list[str]]:
    """Feasibility of ``layout`` as the lines ``crane-cosim layout check`` prints.

    Parameters
    ----------
    layout : Layout
    needed : float, optional
        Clearance needed beyond the load radius [m]; default the route mode's
        margin (``RouteConfig().margin()``, 42.7 mm). The load's edge keeps the
        route mode's wall clearance (32.7 mm) from the side walls and travels its
        ``top_margin`` (10 mm) below its highest position.

    Returns
    -------
    (bool, list of str)
        Feasible, and the report lines (lengths in mm).
    """
    from crane_cosim.crane_components.layout import route_feasibility

    f = route_feasibility(layout, needed)
    R = DEFAULT_PARAMETERS.load_radius
    name = layout.name or "layout"
    lines = [
        f"{name}: {len(layout.boxes)} boxes, start {_mm3(layout.start)} mm, "
        f"goal {_mm3(layout.goal)} mm"
    ]
    if not layout.boxes:
        lines.append("narrowest passage: none (no boxes)")
    else:
        where = {"start": "at the start", "goal": "at the goal", "passage": "in a passage"}
        lines.append(
            f"narrowest passage: {1e3 * f.clearance:.1f} mm beyond the load radius "
            f"({1e3 * R:.0f} mm) {where[f.limited_by]}, at {_mm3(f.where)} mm "
            f"(lattice resolution {1e3 * f.resolution:.1f} mm)"
        )
    verdict = "feasible" if f.feasible else "NOT feasible"
    lines.append(
        f"{verdict}: needed {1e3 * f.needed:.1f} mm (load radius {1e3 * R:.0f} mm + "
        f"{1e3 * f.needed:.1f} mm margin = {1e3 * (R + f.needed):.1f} mm from the load's axis), "
        f"spare {1e3 * f.spare:+.1f} mm; the load's edge keeps {1e3 * f.wall_margin:.1f} mm "
        f"from the side walls and travels {1e3 * f.top_margin:.0f} mm below its top"
    )
    return f.feasible, lines


def _mm3(p: tuple[float, ...] | None) -> str:
    return "-" if p is None else "(" + ", ".join(f"{1e3 * c:.0f}" for c in p) + ")"


def layout_command(
    action: str,
    *,
    file: str | os.PathLike[str] | None = None,
    margin: float | None = None,
    family: str | None = None,
    seed: int = 0,
) -> int:
    """``crane-cosim layout check FILE`` and ``crane-cosim layout family NAME SEED``.

    Parameters
    ----------
    action : {"check", "family"}
        ``check`` prints the report of :func:`check_report` of ``file`` and
        returns 0 (feasible) or :data:`EXIT_INFEASIBLE` (4); a file with
        mistakes prints one line per mistake on stderr and returns 2.
        ``family`` prints the layout of ``family`` and ``seed`` as a layout file.
    file : str or PathLike
        The layout file (``check``).
    margin : float, optional
        Clearance needed beyond the load radius [m] (``check``; default: the
        planner's margin).
    family, seed : str, int
        The layout family and its seed (``family``).
    """
    import sys

    if action == "family":
        from .families import family_layout

        try:
            lay = family_layout(str(family), seed)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        print(layout_toml(lay, f"layout family {family!r}, seed {seed}"), end="")
        return 0
    try:
        lay = load_layout(file)  # type: ignore[arg-type]
    except ConfigError as exc:
        for p in exc.problems or [str(exc)]:
            print(f"crane-cosim layout check: error: {p}", file=sys.stderr)
        return 2
    if margin is not None and not (math.isfinite(margin) and margin >= 0.0):
        raise ConfigError(f"--margin {margin!r}: must be a finite length >= 0 [m]")
    ok, lines = check_report(lay, margin)
    for line in lines:
        print(line)
    return 0 if ok else EXIT_INFEASIBLE
