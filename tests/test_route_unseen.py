"""Held by unseen space (issue 13, approach D2): the next position beside a bend, and the
distance from which the fan sees what a descending load needs.

Crafted geometry, the planner's own clearance tests and the sensor model; no drive.
"""

from __future__ import annotations

import numpy as np
import pytest
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.route import Route
from crane_cosim.crane_components.route_policy import RouteConfig, RoutePlanner
from crane_cosim.crane_components.uss import UltrasonicArray

GOAL = np.array([1.05, 0.65, 0.32])
#: the load at its travel height, at the start of a route that bends [m]
P = np.array([0.30, 0.30, 0.31])


def _bend_planner(every: bool) -> tuple[RoutePlanner, np.ndarray]:
    """A planner whose route goes 0.10 m along +x, then along +y; one unseen cell
    (bound inf) lies inside the bend, farther than the load's reach from every route
    point and from the first leg, but within reach of the ways that cut the bend."""
    rec = OccupancyRecognizer()
    pl = RoutePlanner(GOAL, config=RouteConfig(every_candidate=every), fine=rec.fine)
    leg_y = [(0.40, 0.30 + 0.028 * k) for k in range(1, 9)]
    xy = np.array([P[:2], (0.315, 0.30), (0.40, 0.30), *leg_y, GOAL[:2]])
    pl._route = Route(xy, np.zeros(len(xy)), 1.0, "crafted")
    bound = np.zeros(rec.hits.shape)
    bound[29, 40] = np.inf  # centre (0.295, 0.405) m
    return pl, bound


def test_the_crafted_cell_blocks_no_route_point_but_the_ways_across_the_bend() -> None:
    pl, bound = _bend_planner(True)
    xy = pl.route.xy[:-1]
    pts = np.column_stack([xy, np.full(len(xy), P[2])])
    assert np.all(pl.clearance_ok(pts, bound))
    for q in xy[3:]:  # every point on the second leg: its way cuts the bend
        assert not np.all(pl.clearance_ok(pl._way(P, np.array([*q, P[2]])), bound))


def test_a_nearer_route_point_is_taken_when_the_spread_candidates_are_blocked() -> None:
    pl, bound = _bend_planner(True)
    Q, why = pl._choose(P, bound, 0.0)
    assert Q is not None and why == "step along the route"
    assert Q[:2] == pytest.approx([0.40, 0.30])
    assert np.all(pl.clearance_ok(pl._way(P, Q), bound))  # through seen space only


def test_without_every_candidate_no_route_point_is_taken() -> None:
    pl, bound = _bend_planner(False)
    Q, why = pl._choose(P, bound, 0.0)
    # held, or (approach D's corner rule) a step along one axis only
    assert Q is None or why == "step along one axis of the route"


# ---------------------------------------------------------------- view_by_height


def _seen_below(d: float, need: float) -> bool:
    """One reading on an empty floor, the middle sensor aimed at a cell ``d`` m away:
    is the cell seen free below ``need`` [m] in the guard map?"""
    rec = OccupancyRecognizer()
    arr = UltrasonicArray([], config=rec.config)
    cell = (0.80, 0.40)
    x, y = cell[0] - d, cell[1]
    rec.update(arr.measure(x, y, 0.0), x, y, 0.0)
    return float(rec.bound()[int(cell[0] / rec.fine), int(cell[1] / rec.fine)]) <= need


def _planner_after_a_reading() -> RoutePlanner:
    rec = OccupancyRecognizer()
    pl = RoutePlanner(GOAL, fine=rec.fine)
    pl.update(np.array([0.05, 0.1, 0.0]), 0.0, rec, t=0.0)  # sets the fan's geometry
    return pl


@pytest.mark.parametrize("z", [0.20, 0.10, 0.0])
def test_the_view_distance_is_where_the_fan_sees_what_a_lower_load_needs(z: float) -> None:
    pl = _planner_after_a_reading()
    need = max(z - pl.margin, 0.0)
    d = float(pl._view_dist(np.array([z]), 0.21)[0])
    assert d > 0.21 + 0.02  # farther than the fixed distance
    assert _seen_below(d + 0.01, need)
    assert not _seen_below(0.21, need)  # from the fixed distance the fan cannot


def test_the_view_distance_at_the_travel_height_is_the_fixed_one() -> None:
    pl = _planner_after_a_reading()
    z = pl.search.z_cap
    assert float(pl._view_dist(np.array([z]), 0.21)[0]) == pytest.approx(0.21, abs=0.005)
    off = RoutePlanner(GOAL, config=RouteConfig(view_by_height=False))
    off._geo = pl._geo
    assert float(off._view_dist(np.array([0.0]), 0.21)[0]) == 0.21


def test_a_next_position_keeps_the_view_distance_from_low_unseen_route_points() -> None:
    """A straight route that descends to a goal on the floor, all seen but the cells
    around the goal: the next position keeps from every route point whose surroundings
    are unseen the view distance of the point's planned height (more than 0.21 m)."""
    near = {}
    for by_height in (True, False):
        rec = OccupancyRecognizer()
        goal = np.array([0.90, 0.40, 0.0])
        pl = RoutePlanner(goal, config=RouteConfig(view_by_height=by_height), fine=rec.fine)
        pl._geo = _planner_after_a_reading()._geo
        xs = np.arange(0.25, 0.90 + 1e-9, 0.01)
        xy = np.column_stack([xs, np.full(xs.size, 0.40)])
        pl._route = Route(xy, np.zeros(xs.size), float(xs[-1] - xs[0]), "crafted")
        bound = np.zeros(rec.hits.shape)
        bound[80:, :] = np.inf  # around the goal: never looked at
        P0 = np.array([0.25, 0.40, 0.31])
        Q, why = pl._choose(P0, bound, 0.0)
        assert Q is not None and why == "step along the route"
        rxy, rz, _ = pl._trim(pl._route, P0)
        bad = ~pl.clearance_ok(np.column_stack([rxy, rz]), bound)
        gap = np.hypot(rxy[bad, 0] - Q[0], rxy[bad, 1] - Q[1])
        on = RoutePlanner(goal, fine=rec.fine)
        on._geo = pl._geo
        near[by_height] = bool(np.any(gap < on._view_dist(rz[bad], 0.21) - 1e-9))
        assert np.all(gap >= 0.21 - 1e-9)
    assert not near[True]  # keeps the view distance of every unseen point
    assert near[False]  # the fixed 0.21 m comes nearer than the fan can see them from


# ---------------------------------------------------------------- level_first


def _descent(level_first: bool) -> tuple[RoutePlanner, np.ndarray, np.ndarray]:
    """A load at its travel height at the start of a straight route that comes down to
    a goal 0.20 m on; the cells just behind it are seen free only above 0.20 m."""
    rec = OccupancyRecognizer()
    goal = np.array([0.60, 0.40, 0.15])
    pl = RoutePlanner(goal, config=RouteConfig(level_first=level_first), fine=rec.fine)
    xs = np.arange(0.40, 0.60 + 1e-9, 0.01)
    xy = np.column_stack([xs, np.full(xs.size, 0.40)])
    pl._route = Route(xy, np.zeros(xs.size), 0.2, "crafted")
    bound = np.zeros(rec.hits.shape)
    bound[32:37, 38:43] = 0.20
    return pl, bound, np.array([0.40, 0.40, 0.31])


def test_every_route_point_of_the_descent_keeps_the_margin() -> None:
    pl, bound, P0 = _descent(True)
    xy, z, _ = pl._trim(pl.route, P0)
    assert np.all(pl.clearance_ok(np.column_stack([xy, z]), bound))
    assert not np.all(pl.clearance_ok(pl._way(P0, pl.goal), bound))  # lowering at once


def test_the_load_stays_high_and_comes_down_where_the_surroundings_are_known() -> None:
    pl, bound, P0 = _descent(True)
    Q, why = pl._choose(P0, bound, 0.0)
    assert Q is not None and why == "step along the route"
    assert Q == pytest.approx([0.60, 0.40, 0.31])  # over the goal, at the present height
    assert np.all(pl.clearance_ok(pl._way(P0, Q), bound))
    assert np.all(pl.clearance_ok(pl._way(Q, pl.goal), bound))  # and down from there


def test_without_level_first_only_a_short_descending_step_is_taken() -> None:
    pl, bound, P0 = _descent(False)
    Q, _ = pl._choose(P0, bound, 0.0)
    assert Q is not None and Q[0] < 0.50


# ---------------------------------------------------------------- way_cells


def _way_held(way_cells: bool) -> tuple[RoutePlanner, np.ndarray]:
    """Every route point keeps the margin; the way to the nearest one (diagonal first)
    passes within reach of one cell seen free only down to 0.277 m (0.267 m needed)."""
    rec = OccupancyRecognizer()
    pl = RoutePlanner(GOAL, config=RouteConfig(way_cells=way_cells), fine=rec.fine)
    pts = [(0.365, 0.305), (0.385, 0.315), (0.395, 0.315), (0.405, 0.325), (0.415, 0.335)]
    xy = np.array([*pts, (0.425, 0.345), (0.435, 0.355), GOAL[:2]])
    pl._route = Route(xy, np.zeros(len(xy)), 1.0, "crafted")
    bound = np.zeros(rec.hits.shape)
    bound[33, 39] = 0.277  # centre (0.335, 0.395) m
    return pl, bound


def test_the_cells_across_the_way_hold_the_load_when_no_route_point_does() -> None:
    pl, bound = _way_held(True)
    P0 = np.array([0.365, 0.305, 0.31])
    xy = pl.route.xy[:-1]
    assert np.all(pl.clearance_ok(np.column_stack([xy, np.full(len(xy), 0.31)]), bound))
    assert not np.all(pl.clearance_ok(pl._way(P0, np.array([*xy[1], 0.31])), bound))
    cells = pl.way_holding(P0, bound)
    assert cells[:, :2].tolist() == [[33, 39]]
    assert cells[0, 2] == pytest.approx(0.31 - pl.margin)
    assert pl.views.holding_cells(P0, bound)[:, :2].tolist() == [[33, 39]]  # for viewpoints


def test_without_way_cells_nothing_holds_the_load() -> None:
    pl, bound = _way_held(False)
    P0 = np.array([0.365, 0.305, 0.31])
    assert pl.way_holding(P0, bound).size == 0
    assert pl.views.holding_cells(P0, bound).size == 0
