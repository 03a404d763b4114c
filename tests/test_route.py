"""Route search (crane_cosim.crane_components.route) on known height maps."""

from __future__ import annotations

import numpy as np
from crane_cosim.crane_components.geometry import Workspace
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.planner import PlannerConfig
from crane_cosim.crane_components.route import RouteSearch

M = PlannerConfig().margin(P)
F = 0.01


def search(goal=(1.05, 0.65, 0.32)) -> RouteSearch:
    return RouteSearch(Workspace(), F, np.array(goal), P.load_radius, P.load_height, M, 0.03, 0.01)


def column_map(*boxes) -> np.ndarray:
    h = np.zeros((120, 75))
    xc = (np.arange(120) + 0.5) * F
    yc = (np.arange(75) + 0.5) * F
    for x0, x1, y0, y1, top in boxes:
        h[np.ix_((xc > x0) & (xc < x1), (yc > y0) & (yc < y1))] = top
    return h


def test_empty_map_straight_route() -> None:
    rs = search()
    rs.update(np.zeros((120, 75)))
    r = rs.route(np.array([0.05, 0.1, 0.0]))
    assert r.found
    straight = np.hypot(1.0, 0.55)
    assert straight <= r.length < straight * 1.09  # 8-neighbour lattice: within 8.3 %


def test_required_height_is_the_disc_maximum() -> None:
    h = column_map((0.50, 0.52, 0.30, 0.32, 0.1))
    rs = search()
    z = rs.required_height(h)
    xc = (np.arange(120) + 0.5) * F
    yc = (np.arange(75) + 0.5) * F
    occ = np.argwhere(h > 0)
    cx, cy = xc[occ[:, 0]], yc[occ[:, 1]]
    d = np.min(np.hypot(xc[:, None, None] - cx, yc[None, :, None] - cy), axis=-1)
    ref = np.where(d < P.load_radius + M, 0.1 + M, 0.0)
    np.testing.assert_allclose(z, ref)


def test_route_hoists_over_a_low_box() -> None:
    # a low field across the whole workspace: the only route passes over it
    rs = search()
    rs.update(column_map((0.5, 0.6, 0.0, 0.75, 0.12)))
    r = rs.route(np.array([0.05, 0.1, 0.0]))
    assert r.found
    assert r.z_req.max() > 0.12 + M - 1e-9


def test_route_goes_around_a_tall_block() -> None:
    rs = search(goal=(1.0, 0.375, 0.2))
    rs.update(column_map((0.45, 0.65, 0.25, 0.50, 0.33)))
    r = rs.route(np.array([0.2, 0.375, 0.2]))
    assert r.found
    at = np.abs(r.xy[:, 0] - 0.55) < 0.006
    y = r.xy[at, 1]
    assert np.all((y <= 0.25 - P.load_radius - M + 1e-9) | (y >= 0.50 + P.load_radius + M - 1e-9))
    assert np.all(r.z_req <= rs.z_cap)


def test_walled_off_goal_is_no_route_with_reason() -> None:
    rs = search()
    rs.update(column_map((0.7, 0.75, 0.0, 0.75, 0.33)))  # a tall wall across everything
    r = rs.route(np.array([0.05, 0.1, 0.0]))
    assert not r.found
    assert "wall it off" in r.reason


def test_goal_inside_the_margin_is_no_route_with_reason() -> None:
    rs = search()
    rs.update(column_map((1.0, 1.2, 0.6, 0.75, 0.33)))
    r = rs.route(np.array([0.05, 0.1, 0.0]))
    assert not r.found
    assert "goal" in r.reason
