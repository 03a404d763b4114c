"""Viewpoints for a held load (crane_components.route_views) and the held route policy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.kinematic import kinematic_route_drive
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.planner import PlanReason, PlanStatus
from crane_cosim.crane_components.route_policy import RouteConfig, RoutePlanner
from crane_cosim.crane_components.route_views import occupied_boxes
from crane_cosim.crane_components.uss import UltrasonicArray

from crane_cosim.app.families import family_layout

START = np.array([0.05, 0.1, 0.0])
GOAL = np.array([1.05, 0.65, 0.32])
#: a tall wall across the workspace with one gap (y 0.175 .. 0.429 m)
WALL = (
    Box(0.48, 0.53, 0.0, 0.175, 0.334),
    Box(0.48, 0.53, 0.429, 0.75, 0.334),
)
#: where the load comes to, in front of the gap, at its travel height [m]
HELD = np.array([0.30, 0.28, 0.31])


def _approach(arr: UltrasonicArray, rec: OccupancyRecognizer, to: np.ndarray) -> None:
    """Readings along the straight way from START to ``to``, the fan sweeping +-40 deg."""
    hd = math.atan2(to[1] - START[1], to[0] - START[0])
    for k, u in enumerate(np.linspace(0.0, 1.0, 60)):
        x, y = START[0] + u * (to[0] - START[0]), START[1] + u * (to[1] - START[1])
        h = hd + math.radians(40.0) * math.sin(k / 3.0)
        rec.update(arr.measure(x, y, h), x, y, h)


def _still_holding(cells: np.ndarray, bound: np.ndarray) -> int:
    after = bound[cells[:, 0].astype(int), cells[:, 1].astype(int)]
    return int(np.count_nonzero((after > 0.0) & (after > cells[:, 2] + 1e-9)))


def test_occupied_boxes_cover_exactly_the_occupied_cells() -> None:
    rec = OccupancyRecognizer()
    rec.hits[10:15, 20:40] = 3
    rec.need[10:15, 20:40] = 0.2
    rec.need[10:15, 30:40] = 0.3  # a taller part: a box of its own
    rec.hits[50, 5] = 3  # a lone column
    rec.need[50, 5] = 0.1
    rec.ceiling[:] = 0.0
    rec.ceiling[rec.hits > 0] = rec.need[rec.hits > 0]  # seen from above at its top
    boxes = occupied_boxes(rec)
    f = rec.fine
    cover = np.zeros(rec.hits.shape)
    for b in boxes:
        i = (rec.xc > b.x_min) & (rec.xc < b.x_max)
        j = (rec.yc > b.y_min) & (rec.yc < b.y_max)
        cover[np.ix_(i, j)] = np.maximum(cover[np.ix_(i, j)], b.height)
    assert np.array_equal(cover > 0.0, rec.occupied)
    assert np.allclose(cover, np.maximum(rec.heights(), 0.0))
    assert len(boxes) == 5 + 5 + 1  # one box per x row and height, run-length merged
    assert all(abs((b.x_max - b.x_min) - f) < 1e-12 for b in boxes)


def test_viewpoint_is_reached_through_seen_space_and_reveals_the_band() -> None:
    """In front of a wall's gap the cells beside its edges hold the load; the chosen
    viewpoint is reachable through space seen free and a real reading from it clears
    most of them (the prediction is checked against the true world)."""
    arr, rec = UltrasonicArray(WALL), OccupancyRecognizer()
    _approach(arr, rec, HELD)
    pl = RoutePlanner(GOAL, fine=rec.fine, start=START)
    pl.update(HELD, 0.0, rec, t=0.0)
    bound = pl.guard_map(rec)
    cells = pl.views.holding_cells(HELD, bound)
    assert len(cells) > 20
    # no fan heading from where the load is clears them (the band beside the edges)
    for h in np.radians(np.arange(-90.0, 91.0, 10.0)):
        twin = OccupancyRecognizer()
        twin.ceiling, twin.need, twin.hits = rec.ceiling.copy(), rec.need.copy(), rec.hits.copy()
        for _ in range(3):
            twin.update(arr.measure(HELD[0], HELD[1], h), HELD[0], HELD[1], h)
        assert _still_holding(cells, pl.guard_map(twin)) > 0.5 * len(cells)
    visited: list[tuple[float, float, float]] = []
    found = pl.views.choose(HELD, bound, rec, visited)
    assert found is not None
    Q, heading, gain = found
    assert gain > 0.5 * len(cells)
    assert visited == [(Q[0], Q[1], heading)]
    assert math.hypot(Q[0] - HELD[0], Q[1] - HELD[1]) > 0.02  # it has to move
    # the way there keeps the margin in the guard map: only space seen free
    assert np.all(pl.clearance_ok(pl._way(HELD, Q), bound))
    for _ in range(3):
        rec.update(arr.measure(Q[0], Q[1], heading), Q[0], Q[1], heading)
    assert _still_holding(cells, pl.guard_map(rec)) < 0.25 * len(cells)
    # a viewpoint is not chosen twice
    again = pl.views.choose(HELD, bound, rec, visited)
    assert again is None or not (np.allclose(again[0], Q) and abs(again[1] - heading) < 0.2)


@pytest.mark.slow
def test_held_load_goes_to_viewpoints_and_on_through_the_gap() -> None:
    """A kinematic drive on a tuning layout (pocket family, seed 1, below 1000): without
    viewpoints unseen space holds the load until ``unseen_time`` (code 11); with them
    it reaches the goal, never touching the true boxes. (Wall seed 0 and block seed 0,
    used before, are now reached without viewpoints too: the route map keeps
    echo-named cells, and the route keeps slack round corners. The rules of approach
    D2 are off in the drive without viewpoints: the viewpoints alone are tested.)"""
    lay = family_layout("pocket", 1)
    kw = {"speed": 0.2, "hoist_speed": 0.1, "t_max": 60.0}
    bare = RouteConfig(
        viewpoints=False,
        every_candidate=False,
        view_by_height=False,
        level_first=False,
        way_cells=False,
    )
    off = kinematic_route_drive(lay.boxes, lay.start, lay.goal, bare, **kw)
    assert off.step.code == int(PlanReason.UNSEEN)
    on = kinematic_route_drive(lay.boxes, lay.start, lay.goal, RouteConfig(), **kw)
    assert on.step.status == PlanStatus.REACHED
    assert on.min_clearance > 0.0
