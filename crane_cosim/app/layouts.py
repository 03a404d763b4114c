"""Seeded random obstacle layouts for Monte Carlo studies of the crane transport.

A layout is 1-4 flat-topped boxes inside the paper's workspace, placed near the
straight start-goal line so that most of them matter to the path, with a mix of
*low* boxes (the load passes over them: X-Z avoidance) and *tall* ones (taller
than the load can clear under the 0.35 m ceiling: X-Y avoidance).

Guarantees of :func:`random_layout` (checked by ``tests/test_sweep.py``):

- the same arguments give the same boxes, on every platform and Python 3.11+
  (it uses :class:`random.Random`, whose ``random()`` stream is stable, seeded
  with a string);
- every box lies inside the workspace;
- the footprints keep ``load_radius + margin`` away from the start and the
  goal (in X-Y), so the load neither starts nor ends touching a box;
- the start zone of the guarded planner policy is respected (``start_pad``,
  ``start_zone``; ``docs/model/planner.md``, "Guarded unknown"): no footprint
  comes within ``start_pad`` (0.17 m) of the start, so no box lies in a grid
  cell of the load's pad (cells within load radius + planner margin, 93 mm, of
  the start axis; a cell's points lie within 93 mm + the 71 mm cell diagonal),
  and no box taller than ``start_zone_height`` (0.15 m) comes within
  ``start_zone`` (0.29 m: zone radius 0.25 m + half a cell diagonal) of it. The
  sensor fan cannot see the floor within 0.35 m of the trolley, so a box there
  would never be recognised before the load reached it;
- footprints keep at least ``min_gap`` apart from each other, which is wider
  than the load: disjoint boxes narrower than the workspace cannot wall the
  goal off, so a collision-free path always exists (a potential-field planner
  may still be trapped: that is what such studies measure);
- with two or more boxes, at least one is low and one is tall.

Coordinates are rounded to whole millimetres, so tables and SSD files stay
readable.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace

from .scenario import PAPER_GOAL, PAPER_START

__all__ = ["LOW_HEIGHT", "TALL_HEIGHT", "footprint_distance", "random_layout"]

#: Height range of low boxes [m]: the load (30 mm tall) passes over them.
LOW_HEIGHT = (0.04, 0.15)
#: Height range of tall boxes [m]: with the load's 30 mm and a safety margin
#: nothing passes over them below the 0.35 m ceiling.
TALL_HEIGHT = (0.26, 0.32)
_BOX_TRIES = 200
_LAYOUT_TRIES = 50


def footprint_distance(box: Box, x: float, y: float) -> float:
    """Distance in X-Y from the point ``(x, y)`` to the footprint of ``box`` [m] (0 inside)."""
    dx = max(box.x_min - x, 0.0, x - box.x_max)
    dy = max(box.y_min - y, 0.0, y - box.y_max)
    return math.hypot(dx, dy)


def _gap(a: Box, b: Box) -> float:
    """X-Y distance between two footprints [m] (0 when they overlap)."""
    dx = max(a.x_min - b.x_max, 0.0, b.x_min - a.x_max)
    dy = max(a.y_min - b.y_max, 0.0, b.y_min - a.y_max)
    return math.hypot(dx, dy)


def _mm(v: float) -> float:
    return round(v * 1000.0) / 1000.0


def _place(
    rng: random.Random,
    n: int,
    tall: list[bool],
    ws: Workspace,
    ends: tuple[float, float, float, float],
    clear: float,
    min_gap: float,
    size: tuple[float, float],
    path_spread: float,
    start_rules: tuple[float, float, float] = (0.0, 0.0, math.inf),
) -> list[Box] | None:
    """Place ``n`` boxes one after the other; None when one finds no room."""
    sx, sy, gx, gy = ends
    length = math.hypot(gx - sx, gy - sy) or 1.0
    ux, uy = (gx - sx) / length, (gy - sy) / length
    lo_size, hi_size = size
    pad, zone, zone_h = start_rules
    boxes: list[Box] = []
    for k in range(n):
        for _ in range(_BOX_TRIES):
            w = lo_size + (hi_size - lo_size) * rng.random()
            d = lo_size + (hi_size - lo_size) * rng.random()
            t = 0.15 + 0.70 * rng.random()
            off = rng.gauss(0.0, path_spread)
            cx = sx + t * (gx - sx) - uy * off
            cy = sy + t * (gy - sy) + ux * off
            x0 = _mm(min(max(cx - w / 2, 0.0), ws.x_size - w))
            y0 = _mm(min(max(cy - d / 2, 0.0), ws.y_size - d))
            x1, y1 = _mm(min(x0 + w, ws.x_size)), _mm(min(y0 + d, ws.y_size))
            lo_h, hi_h = TALL_HEIGHT if tall[k] else LOW_HEIGHT
            h = _mm(min(lo_h + (hi_h - lo_h) * rng.random(), ws.z_size))
            box = Box(x0, x1, y0, y1, h)
            if footprint_distance(box, sx, sy) < clear or footprint_distance(box, gx, gy) < clear:
                continue
            d_start = footprint_distance(box, sx, sy)
            if d_start < pad or (box.height > zone_h and d_start < zone):
                continue
            if any(_gap(box, other) < min_gap for other in boxes):
                continue
            boxes.append(box)
            break
        else:
            return None
    return boxes


def random_layout(
    seed: int,
    n_boxes: int | None = None,
    *,
    min_boxes: int = 1,
    max_boxes: int = 4,
    workspace: Workspace | None = None,
    start: Sequence[float] = PAPER_START,
    goal: Sequence[float] = PAPER_GOAL,
    load_radius: float = 0.05,
    margin: float = 0.05,
    min_gap: float = 0.15,
    size: tuple[float, float] = (0.08, 0.25),
    path_spread: float = 0.12,
    start_pad: float = 0.17,
    start_zone: float = 0.29,
    start_zone_height: float = 0.15,
) -> tuple[Box, ...]:
    """A reproducible random obstacle layout.

    Parameters
    ----------
    seed : int
        Layout seed; the same seed (and arguments) gives the same layout.
    n_boxes : int, optional
        Number of boxes; default: drawn uniformly from ``min_boxes..max_boxes``.
    min_boxes, max_boxes : int
        Range of the number of boxes (1 <= min_boxes <= max_boxes <= 8).
    workspace : Workspace, optional
        Default: the paper's 1.2 x 0.75 x 0.35 m.
    start, goal : sequence of float
        Load start and goal ``(x, y, z)`` [m] (paper §5.1 by default).
    load_radius : float
        Load radius [m].
    margin : float
        Extra X-Y clearance of every footprint from start and goal [m].
    min_gap : float
        Smallest X-Y gap between two footprints [m]; must exceed the load's
        diameter ``2 * load_radius``.
    size : (float, float)
        Range of footprint edge lengths [m].
    path_spread : float
        Standard deviation [m] of a box centre's offset from the start-goal
        line in X-Y; the position along the line is uniform on 15-85 %.
    start_pad : float
        No footprint comes within this X-Y distance of the start [m] (the
        guarded planner's pad cells stay empty). 0 switches it off.
    start_zone, start_zone_height : float
        No box taller than ``start_zone_height`` [m] comes within
        ``start_zone`` [m] of the start (the guarded planner's start zone).

    Returns
    -------
    tuple of Box
        Sorted by ``x_min`` (then ``y_min``).

    Raises
    ------
    ParameterError
        An argument is out of range, or no layout satisfying the constraints
        was found (e.g. a margin too large for the workspace).
    """
    ws = workspace or Workspace()
    if not 1 <= min_boxes <= max_boxes <= 8:
        raise ParameterError(
            "min_boxes/max_boxes", (min_boxes, max_boxes), "need 1 <= min <= max <= 8"
        )
    if n_boxes is not None and not 1 <= n_boxes <= 8:
        raise ParameterError("n_boxes", n_boxes, "must be in 1..8")
    if min_gap <= 2 * load_radius:
        raise ParameterError("min_gap", min_gap, f"must exceed the load diameter {2 * load_radius}")
    lo_size, hi_size = size
    if not 0 < lo_size <= hi_size < min(ws.x_size, ws.y_size):
        raise ParameterError("size", size, "need 0 < min <= max < the workspace's smaller side")
    if margin < 0:
        raise ParameterError("margin", margin, "must be >= 0")
    for name, v in (("start_pad", start_pad), ("start_zone", start_zone)):
        if not v >= 0:
            raise ParameterError(name, v, "must be >= 0 [m]")
    rng = random.Random(f"crane-cosim-layout:{int(seed)}")
    if n_boxes is None:
        n = min_boxes + min(int(rng.random() * (max_boxes - min_boxes + 1)), max_boxes - min_boxes)
    else:
        n = n_boxes
    tall = [rng.random() < 0.5 for _ in range(n)]
    if n >= 2 and len(set(tall)) == 1:  # all low or all tall: flip one
        tall[int(rng.random() * n)] = not tall[0]
    sx, sy = float(start[0]), float(start[1])
    gx, gy = float(goal[0]), float(goal[1])
    for _ in range(_LAYOUT_TRIES):  # a dead end (no room for the next box): start over
        boxes = _place(
            rng,
            n,
            tall,
            ws,
            (sx, sy, gx, gy),
            load_radius + margin,
            min_gap,
            size,
            path_spread,
            (start_pad, start_zone, start_zone_height),
        )
        if boxes is not None:
            break
    else:
        raise ParameterError(
            "seed", seed, f"no layout of {n} boxes found in {_LAYOUT_TRIES} attempts"
        )
    for b in boxes:
        b.check_inside(ws)
    return tuple(sorted(boxes, key=lambda b: (b.x_min, b.y_min)))
