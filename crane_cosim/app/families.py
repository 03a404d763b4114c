"""Layout families drawn from seeds: worlds unlike the paper's, to measure generalisation.

Each family is a function ``seed -> Layout`` (:class:`crane_cosim.crane_components.layout.Layout`)
on the paper's workspace (1.2 x 0.75 x 0.35 m) with the paper's start
(0.05, 0.10, 0.0) m and goal (1.05, 0.65, 0.32) m, except ``pocket``, which
draws its own goal inside the pocket. The families (:data:`FAMILIES`):

``random``
    Today's :func:`crane_cosim.app.layouts.random_layout`: 1-4 small boxes near the line.
``wall``
    One or two tall walls across the workspace (x = const, full y span), each
    with one gap 0.22-0.32 m wide at a random place.
``block``
    One or two large tall blocks (0.22-0.42 m a side) across the straight
    start-goal line; the way is around them.
``low``
    Two or three low fields (0.04-0.20 m tall) spanning the whole y range, one
    behind the other: the only route is hoisting over them.
``pocket``
    The goal lies inside a U of three tall walls open to one side (-x, -y or
    +y); the goal is drawn near the far side of the workspace, at 0.10-0.32 m.
``zigzag``
    Two to four tall walls from alternate sides (y = 0 and y = 0.75), each
    leaving a 0.22-0.30 m gap at the other end: a zig-zag corridor.
``clutter``
    Six to twelve mixed boxes (low and tall, 0.06-0.20 m a side) anywhere
    between the start zone and the goal, at least 0.12 m apart.

Rules that every family keeps (``tests/test_families.py`` checks them):

- deterministic per seed: :class:`random.Random` seeded with the string
  ``"crane-cosim-<family>:<seed>"``, coordinates rounded to whole millimetres;
- every box inside the workspace, tall walls at most the workspace height;
- the load column at start and goal overlaps no box, and no footprint comes
  within ``load radius + planner margin`` (93 mm) of the start or the goal;
- the start zone of the guarded planner policy is left empty as in
  :func:`~crane_cosim.app.layouts.random_layout` (no footprint within 0.17 m of the
  start, nothing taller than 0.15 m within 0.29 m);
- gaps are drawn wider than the 185 mm the load and the planner's margin
  need (most seeds have 20-70 mm to spare), but whether a route exists is
  decided on the true map with the route mode's margins
  (:func:`~crane_cosim.crane_components.layout.route_feasibility`: 42.7 mm to
  every box, the load's edge 32.7 mm from the side walls, travel 10 mm below
  the load's highest position), not promised here.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping
from typing import Any

from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.layout import Layout, route_feasibility

from .layouts import footprint_distance, random_layout
from .scenario import PAPER_GOAL, PAPER_START

__all__ = [
    "FAMILIES",
    "family_layout",
    "family_names",
    "feasible_seeds",
    "parse_seeds",
    "success_cell",
]

WS = Workspace()
#: Height range of tall walls and blocks [m]: above the load's highest bottom
#: (0.32 m), so nothing passes over them.
WALL_HEIGHT = (0.33, 0.35)
#: Clearance every footprint keeps from start and goal in X-Y [m]: load radius
#: + the planner's margin (42.7 mm), rounded up.
END_CLEAR = 0.095
#: The guarded policy's start rules (see crane_cosim.app.layouts): pad, zone, zone height [m].
START_PAD, START_ZONE, START_ZONE_HEIGHT = 0.17, 0.29, 0.15
_TRIES = 200


def _mm(v: float) -> float:
    return round(v * 1000.0) / 1000.0


def _rng(family: str, seed: int) -> random.Random:
    return random.Random(f"crane-cosim-{family}:{int(seed)}")


def _u(rng: random.Random, lo: float, hi: float) -> float:
    return lo + (hi - lo) * rng.random()


def _box(x0: float, x1: float, y0: float, y1: float, h: float) -> Box | None:
    """A box clipped to the workspace and rounded to mm; None when it vanishes."""
    x0, x1 = _mm(max(x0, 0.0)), _mm(min(x1, WS.x_size))
    y0, y1 = _mm(max(y0, 0.0)), _mm(min(y1, WS.y_size))
    if x1 - x0 < 0.005 or y1 - y0 < 0.005:
        return None
    return Box(x0, x1, y0, y1, _mm(min(h, WS.z_size)))


def _ends_ok(b: Box, start: tuple[float, ...], goal: tuple[float, ...]) -> bool:
    """The footprint keeps clear of start and goal and out of the start zone."""
    ds = footprint_distance(b, start[0], start[1])
    dg = footprint_distance(b, goal[0], goal[1])
    if ds < max(END_CLEAR, START_PAD) or dg < END_CLEAR:
        return False
    return not (b.height > START_ZONE_HEIGHT and ds < START_ZONE)


def _layout(
    family: str, seed: int, boxes: list[Box | None], goal: tuple[float, ...] = PAPER_GOAL
) -> Layout:
    kept = sorted((b for b in boxes if b is not None), key=lambda b: (b.x_min, b.y_min))
    for b in kept:  # the family functions draw within these rules; a slip is a bug
        if not _ends_ok(b, PAPER_START, goal):
            raise AssertionError(f"{family}:{seed}: {b} too close to the start or goal")
    return Layout(tuple(kept), PAPER_START, tuple(goal), WS, f"{family}:{seed}")


def _wall_with_gap(
    x0: float, thick: float, gap_lo: float, gap_hi: float, h: float
) -> list[Box | None]:
    """A wall ``x0 .. x0 + thick`` over the whole y range, open on ``gap_lo .. gap_hi``."""
    return [_box(x0, x0 + thick, 0.0, gap_lo, h), _box(x0, x0 + thick, gap_hi, WS.y_size, h)]


def random_family(seed: int) -> Layout:
    """Today's random layouts (:func:`crane_cosim.app.layouts.random_layout`)."""
    return Layout(random_layout(seed), PAPER_START, PAPER_GOAL, WS, f"random:{seed}")


def wall_family(seed: int) -> Layout:
    """One or two tall walls across the workspace, each with one gap."""
    rng = _rng("wall", seed)
    n = 1 if rng.random() < 0.5 else 2
    slots = [(0.40, 0.80)] if n == 1 else [(0.36, 0.50), (0.66, 0.84)]
    boxes: list[Box | None] = []
    for lo, hi in slots:
        thick = _u(rng, 0.03, 0.10)
        x0 = _u(rng, lo, hi - thick)
        width = _u(rng, 0.24, 0.34)
        y0 = _u(rng, 0.0, WS.y_size - width)
        boxes += _wall_with_gap(x0, thick, y0, y0 + width, _u(rng, *WALL_HEIGHT))
    return _layout("wall", seed, boxes)


def block_family(seed: int) -> Layout:
    """One or two large tall blocks across the straight start-goal line."""
    rng = _rng("block", seed)
    sx, sy, gx, gy = PAPER_START[0], PAPER_START[1], PAPER_GOAL[0], PAPER_GOAL[1]
    n = 1 if rng.random() < 0.6 else 2
    for _ in range(_TRIES):
        boxes: list[Box] = []
        ts = [_u(rng, 0.35, 0.65)] if n == 1 else [_u(rng, 0.30, 0.42), _u(rng, 0.62, 0.75)]
        for t in ts:
            w = _u(rng, 0.22, 0.42) if n == 1 else _u(rng, 0.16, 0.28)
            d = _u(rng, 0.22, 0.42) if n == 1 else _u(rng, 0.16, 0.30)
            off = rng.gauss(0.0, 0.04)
            cx = sx + t * (gx - sx) + off
            cy = sy + t * (gy - sy) - off
            b = _box(cx - w / 2, cx + w / 2, cy - d / 2, cy + d / 2, _u(rng, *WALL_HEIGHT))
            if b is not None:
                boxes.append(b)
        if all(_ends_ok(b, PAPER_START, PAPER_GOAL) for b in boxes):
            return _layout("block", seed, list(boxes))
    raise RuntimeError(f"block:{seed}: no layout found")  # pragma: no cover


def low_family(seed: int) -> Layout:
    """Two or three low fields over the whole y range: the route hoists over them."""
    rng = _rng("low", seed)
    n = 2 if rng.random() < 0.5 else 3
    span = (0.34, 0.92)
    width = (span[1] - span[0]) / n
    boxes: list[Box | None] = []
    for k in range(n):
        depth = _u(rng, 0.08, min(0.25, width - 0.02))
        x0 = span[0] + k * width + _u(rng, 0.0, width - depth)
        boxes.append(_box(x0, x0 + depth, 0.0, WS.y_size, _u(rng, 0.04, 0.20)))
    return _layout("low", seed, boxes)


def pocket_family(seed: int) -> Layout:
    """The goal inside a U of tall walls, open toward -x, -y or +y."""
    rng = _rng("pocket", seed)
    for _ in range(_TRIES):
        side = rng.choice(("-x", "-y", "+y"))
        inner = _u(rng, 0.125, 0.17)  # goal centre to the inside of a side wall [m]
        back = _u(rng, 0.13, 0.17)  # goal centre to the inside of the back wall [m]
        depth = _u(rng, 0.05, 0.15)  # how far the side walls reach past the goal [m]
        t = _u(rng, 0.03, 0.06)  # wall thickness [m]
        gz = _mm(_u(rng, 0.10, 0.32))
        h = _mm(_u(rng, *WALL_HEIGHT))
        if side == "-x":
            gx, gy = _mm(_u(rng, 0.80, 1.15 - back - t)), _mm(_u(rng, 0.30, 0.55))
            boxes = [
                _box(gx + back, gx + back + t, gy - inner - t, gy + inner + t, h),
                _box(gx - depth, gx + back, gy - inner - t, gy - inner, h),
                _box(gx - depth, gx + back, gy + inner, gy + inner + t, h),
            ]
        else:
            s = 1.0 if side == "+y" else -1.0  # the pocket opens toward +y or -y
            gx = _mm(_u(rng, 0.65, 1.0))
            gy = _mm(_u(rng, 0.30, 0.45) if side == "+y" else _u(rng, 0.35, 0.50))
            yb = gy - s * back  # inside face of the back wall
            y0, y1 = sorted((yb, gy + s * depth))  # the side walls' y range
            boxes = [
                _box(gx - inner - t, gx + inner + t, min(yb, yb - s * t), max(yb, yb - s * t), h),
                _box(gx - inner - t, gx - inner, y0, y1, h),
                _box(gx + inner, gx + inner + t, y0, y1, h),
            ]
        goal = (gx, gy, gz)
        if all(b is not None and _ends_ok(b, PAPER_START, goal) for b in boxes):
            return _layout("pocket", seed, boxes, goal)
    raise RuntimeError(f"pocket:{seed}: no layout found")  # pragma: no cover


def zigzag_family(seed: int) -> Layout:
    """Two or three tall walls from alternate sides: a zig-zag corridor.

    The walls stand 0.40 m (two) or 0.28 m (three) apart; each leaves a
    0.22-0.30 m gap at the far end (three walls: the first, 0.25 m from the
    start, hangs from y = 0.75 with a 0.28-0.32 m gap, clear of the start zone).
    """
    rng = _rng("zigzag", seed)
    n = 2 if rng.random() < 0.5 else 3
    centres = (0.40, 0.80) if n == 2 else (0.31, 0.59, 0.87)
    from_top = True if n == 3 else rng.random() < 0.5  # the first wall hangs from y = 0.75
    h = _u(rng, *WALL_HEIGHT)
    boxes: list[Box | None] = []
    for k, xc in enumerate(centres):
        t = _u(rng, 0.03, 0.04)
        x0 = xc + _u(rng, -0.01, 0.01) - t / 2
        gap = _u(rng, 0.28, 0.32) if (n == 3 and k == 0) else _u(rng, 0.22, 0.30)
        if from_top == (k % 2 == 0):  # from y = 0.75, the gap at the y = 0 end
            boxes.append(_box(x0, x0 + t, gap, WS.y_size, h))
        else:
            boxes.append(_box(x0, x0 + t, 0.0, WS.y_size - gap, h))
    return _layout("zigzag", seed, boxes)


def clutter_family(seed: int) -> Layout:
    """Six to twelve mixed boxes anywhere between the start zone and the goal."""
    rng = _rng("clutter", seed)
    n = 6 + min(int(rng.random() * 7), 6)
    boxes: list[Box] = []
    for _ in range(n):
        for _ in range(_TRIES):
            w, d = _u(rng, 0.06, 0.20), _u(rng, 0.06, 0.20)
            cx, cy = _u(rng, 0.25, 1.15), _u(rng, 0.0, WS.y_size)
            tall = rng.random() < 0.5
            hgt = _u(rng, *WALL_HEIGHT) if tall else _u(rng, 0.04, 0.15)
            b = _box(cx - w / 2, cx + w / 2, cy - d / 2, cy + d / 2, hgt)
            if b is None or not _ends_ok(b, PAPER_START, PAPER_GOAL):
                continue
            if any(_footprint_gap(b, o) < 0.12 for o in boxes):
                continue
            boxes.append(b)
            break
    return _layout("clutter", seed, list(boxes))


def _footprint_gap(a: Box, b: Box) -> float:
    dx = max(a.x_min - b.x_max, 0.0, b.x_min - a.x_max)
    dy = max(a.y_min - b.y_max, 0.0, b.y_min - a.y_max)
    return math.hypot(dx, dy)


#: family name -> ``seed -> Layout``.
FAMILIES: dict[str, Callable[[int], Layout]] = {
    "random": random_family,
    "wall": wall_family,
    "block": block_family,
    "low": low_family,
    "pocket": pocket_family,
    "zigzag": zigzag_family,
    "clutter": clutter_family,
}


def family_names(spec: str) -> list[str]:
    """``"all"`` or a comma-separated list of family names -> the names (checked)."""
    names = list(FAMILIES) if spec == "all" else [s.strip() for s in spec.split(",") if s.strip()]
    bad = [s for s in names if s not in FAMILIES]
    if bad or not names:
        raise ValueError(
            f"unknown layout family {bad or spec!r}; known: all, {', '.join(FAMILIES)}"
        )
    return names


def family_layout(family: str, seed: int) -> Layout:
    """The layout of ``family`` for ``seed`` (see :data:`FAMILIES`)."""
    if family not in FAMILIES:
        raise ValueError(f"unknown layout family {family!r}; known: {', '.join(FAMILIES)}")
    return FAMILIES[family](int(seed))


def parse_seeds(spec: str) -> list[int]:
    """``"1000-1039"``, ``"5"`` or ``"1,2,10-12"`` -> the seeds (ValueError if malformed).

    Tuning uses seeds below 1000, reporting seeds from 1000 up (docs/results.md).
    """
    seeds: list[int] = []
    for part in spec.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if dash else int(lo)
        except ValueError:
            raise ValueError(f"--seeds {spec!r}: expected N, N-M or a comma list of them") from None
        if b < a or a < 0:
            raise ValueError(f"--seeds {spec!r}: need 0 <= first <= last")
        seeds.extend(range(a, b + 1))
    return seeds


def success_cell(row: Mapping[str, Any]) -> str:
    """The success cell of a family table row: ``success/feasible (rate %)``.

    ``row`` holds ``success``, ``feasible`` and ``success_rate``; the cell is
    ``-`` when no layout was feasible.
    """
    n = row["feasible"]
    return f"{row['success']}/{n} ({100 * row['success_rate']:.0f} %)" if n else "-"


def feasible_seeds(family: str, seeds: list[int]) -> tuple[list[int], list[dict[str, object]]]:
    """The feasibility filter: seeds whose layout has a route with the route mode's
    margins (:func:`~crane_cosim.crane_components.layout.route_feasibility`).

    Returns
    -------
    (list of int, list of dict)
        The feasible seeds, and ``{"family", "seed", "spare_mm"}`` of the others.
    """
    ok: list[int] = []
    bad: list[dict[str, object]] = []
    for seed in seeds:
        f = route_feasibility(family_layout(family, seed))
        if f.feasible:
            ok.append(seed)
        else:
            bad.append({"family": family, "seed": seed, "spare_mm": round(1e3 * f.spare, 1)})
    return ok, bad
