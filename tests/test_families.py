"""Layout families (crane_cosim.app.families) and the feasibility check on the true map.

The feasibility check (:func:`crane_cosim.crane_components.layout.feasibility`) is tested
on hand-made layouts whose narrowest passage is known in closed form: a wall
gap of width ``w`` leaves ``w / 2 - R`` beyond the load radius, a field of
height ``H`` under the load's highest bottom ``z_top`` leaves ``z_top - H``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace, boxes_array
from crane_cosim.crane_components.layout import (
    Layout,
    feasibility,
    planner_clearance,
    route_feasibility,
)
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.search import load_gap

from crane_cosim.app.families import END_CLEAR, FAMILIES, family_layout, family_names
from crane_cosim.app.layouts import footprint_distance
from crane_cosim.app.scenario import PAPER_GOAL, PAPER_LAYOUT, PAPER_START

R = DEFAULT_PARAMETERS.load_radius
H = DEFAULT_PARAMETERS.load_height
WS = Workspace()
Z_TOP = WS.z_size - H
M = planner_clearance()
SEEDS = [0, 1, 2, 7, 999, 1000, 1001, 1017]


def test_planner_clearance_is_the_swing_chord_plus_margins() -> None:
    # independent: 2 L0 sin(1 deg) + tracking 10 mm + sensor 10 mm
    assert M == pytest.approx(2 * 0.65 * math.sin(math.radians(1.0)) + 0.02, abs=1e-12)


# --------------------------------------------------------------------------- families


@pytest.mark.parametrize("family", list(FAMILIES))
def test_family_is_deterministic_and_valid(family: str) -> None:
    feasible = 0
    for seed in SEEDS:
        a, b = family_layout(family, seed), family_layout(family, seed)
        assert a == b, "same seed, same layout"
        lo, hi = boxes_array(a.boxes)
        assert np.all(lo >= 0.0) and np.all(hi[:, 0] <= WS.x_size)
        assert np.all(hi[:, 1] <= WS.y_size) and np.all(hi[:, 2] <= WS.z_size)
        assert np.all(hi[:, 2] > 0.0)
        for p in (a.start, a.goal):
            assert np.all(load_gap(np.array([p]), lo, hi, R, H) > 0.0)
            for box in a.boxes:
                assert footprint_distance(box, p[0], p[1]) >= END_CLEAR - 1e-9
        # the guarded planner's start zone stays empty (crane_cosim.app.layouts rules)
        for box in a.boxes:
            d = footprint_distance(box, a.start[0], a.start[1])
            assert d >= 0.17 - 1e-9
            assert box.height <= 0.15 or d >= 0.29 - 1e-9
        # whole millimetres
        assert np.allclose(np.round(lo * 1000), lo * 1000) and np.allclose(
            np.round(hi * 1000), hi * 1000
        )
        feasible += feasibility(a).feasible
    assert feasible >= len(SEEDS) // 2, "families are drawn so that most seeds are feasible"


def test_families_differ_between_seeds_and_keep_the_paper_ends() -> None:
    for family in FAMILIES:
        layouts = {family_layout(family, s).boxes for s in range(6)}
        assert len(layouts) == 6, family
        if family != "pocket":
            assert family_layout(family, 3).goal == PAPER_GOAL
        assert family_layout(family, 3).start == PAPER_START
    goals = {family_layout("pocket", s).goal for s in range(6)}
    assert len(goals) == 6


def test_the_low_family_can_only_be_crossed_over_the_fields() -> None:
    for seed in SEEDS:
        lay = family_layout("low", seed)
        assert all(b.y_min == 0.0 and b.y_max == WS.y_size for b in lay.boxes)
        f = feasibility(lay)
        assert f.feasible
        # the narrowest passage is above the tallest field
        tallest = max(b.height for b in lay.boxes)
        assert f.clearance <= Z_TOP - tallest + 1e-9


def test_family_names() -> None:
    assert family_names("all") == list(FAMILIES)
    assert family_names("wall,low") == ["wall", "low"]
    with pytest.raises(ValueError, match="unknown layout family"):
        family_names("walls")


# --------------------------------------------------------------------------- feasibility


def _wall_gap(width: float, y0: float = 0.30, x0: float = 0.50, t: float = 0.08) -> Layout:
    return Layout(
        (Box(x0, x0 + t, 0.0, y0, 0.35), Box(x0, x0 + t, y0 + width, WS.y_size, 0.35)),
        PAPER_START,
        PAPER_GOAL,
    )


@pytest.mark.parametrize("y0", [0.20, 0.3037, 0.41])
def test_a_gap_10_mm_wider_than_needed_is_feasible_10_mm_narrower_is_not(y0: float) -> None:
    need = 2.0 * (R + M)
    wide = feasibility(_wall_gap(need + 0.010, y0))
    narrow = feasibility(_wall_gap(need - 0.010, y0))
    assert wide.feasible and not narrow.feasible
    # the reported passage is the analytic one within the lattice resolution
    for f, w in ((wide, need + 0.010), (narrow, need - 0.010)):
        assert f.limited_by == "passage"
        assert w / 2 - R - f.resolution <= f.clearance <= w / 2 - R + 1e-9
        assert 0.50 - 0.01 <= f.where[0] <= 0.58 + 0.01  # in the gap


def test_a_low_field_passes_when_the_load_clears_it_by_the_margin() -> None:
    def field(h: float) -> Layout:
        return Layout((Box(0.5, 0.7, 0.0, WS.y_size, h),), PAPER_START, PAPER_GOAL)

    ok, no = feasibility(field(Z_TOP - M - 0.010)), feasibility(field(Z_TOP - M + 0.010))
    assert ok.feasible and not no.feasible
    assert ok.clearance == pytest.approx(M + 0.010, abs=1e-9)  # the vertical gap, exact
    assert ok.where[2] == pytest.approx(Z_TOP)


def test_a_walled_in_goal_is_infeasible_and_an_empty_map_is_free() -> None:
    gx, gy = 0.9, 0.4
    ring = (
        Box(gx - 0.2, gx + 0.2, gy - 0.2, gy - 0.15, 0.35),
        Box(gx - 0.2, gx + 0.2, gy + 0.15, gy + 0.2, 0.35),
        Box(gx - 0.2, gx - 0.15, gy - 0.15, gy + 0.15, 0.35),
        Box(gx + 0.15, gx + 0.2, gy - 0.15, gy + 0.15, 0.35),
    )
    f = feasibility(Layout(ring, PAPER_START, (gx, gy, 0.2)))
    assert not f.feasible and f.clearance == 0.0
    assert feasibility(Layout((), PAPER_START, PAPER_GOAL)).feasible

    # an opening in the ring's -x wall: 10 mm wider than needed passes, 10 mm narrower not
    def opened(width: float) -> Layout:
        side = (
            Box(gx - 0.2, gx - 0.15, gy - 0.15, gy - width / 2, 0.35),
            Box(gx - 0.2, gx - 0.15, gy + width / 2, gy + 0.15, 0.35),
        )
        return Layout(ring[:2] + side + ring[3:], PAPER_START, (gx, gy, 0.2))

    need = 2.0 * (R + M)
    assert feasibility(opened(need + 0.010)).feasible
    assert not feasibility(opened(need - 0.010)).feasible


def test_start_or_goal_too_close_limits_the_clearance() -> None:
    # a tall box 60 mm (beyond the radius) from the goal: 60 mm > margin, but only just
    b = Box(
        PAPER_GOAL[0] - 0.2,
        PAPER_GOAL[0] + 0.1,
        PAPER_GOAL[1] - R - 0.06 - 0.1,
        PAPER_GOAL[1] - R - 0.06,
        0.35,
    )
    f = feasibility(Layout((b,), PAPER_START, PAPER_GOAL))
    assert f.limited_by == "goal" and f.clearance == pytest.approx(0.06)
    assert f.feasible
    f2 = feasibility(Layout((b,), PAPER_START, PAPER_GOAL), needed=0.07)
    assert not f2.feasible


def test_paper_layout_is_feasible_around_and_over() -> None:
    f = feasibility(Layout(PAPER_LAYOUT, PAPER_START, PAPER_GOAL))
    assert f.feasible and f.spare > 0.1


def test_layout_rejects_boxes_outside_and_ends_inside_boxes() -> None:
    with pytest.raises(ParameterError, match=r"boxes\[0\]"):
        Layout((Box(1.1, 1.3, 0.0, 0.2, 0.1),), PAPER_START, PAPER_GOAL)
    with pytest.raises(ParameterError, match=r"'goal'.*overlaps boxes\[1\]"):
        Layout(
            (Box(0.3, 0.4, 0.3, 0.4, 0.1), Box(1.0, 1.1, 0.6, 0.7, 0.34)),
            PAPER_START,
            PAPER_GOAL,
        )
    with pytest.raises(ParameterError, match="'start'"):
        Layout((), (0.05, 0.10, 0.5), PAPER_GOAL)


def test_a_short_hoist_lowers_the_top_of_the_route() -> None:
    # with L_min = 0.5 m the load's bottom rises to 0.665 - 0.5 - 0.015 = 0.15 m at most
    params = DEFAULT_PARAMETERS.replace(L_min=0.5)
    field = Layout((Box(0.5, 0.7, 0.0, WS.y_size, 0.05),), PAPER_START, (1.05, 0.65, 0.1))
    f = feasibility(field, params=params)
    assert f.clearance == pytest.approx(0.15 - 0.05, abs=1e-9) and f.where[2] == pytest.approx(0.15)
    assert feasibility(field).clearance == pytest.approx(Z_TOP - 0.05, abs=1e-9)


def test_the_wall_margin_narrows_the_way_between_a_box_and_the_side_wall() -> None:
    # one tall wall from y = g to the far side: the only way is the gap of width g
    # along the y = 0 side wall; the load's axis needs R + wall_margin from the
    # wall and R + M from the box, so the gap needs 2 R + wall_margin + M
    from crane_cosim.crane_components.route_config import RouteConfig

    wall = RouteConfig().wall_clearance()
    assert wall == pytest.approx(2 * 0.65 * math.sin(math.radians(1.0)) + 0.01, abs=1e-12)

    def gap(g: float) -> Layout:
        return Layout((Box(0.5, 0.58, g, WS.y_size, 0.35),), PAPER_START, PAPER_GOAL)

    need = 2.0 * R + wall + M
    assert feasibility(gap(need - 0.010)).feasible  # the load may touch the wall
    assert not feasibility(gap(need - 0.010), wall_margin=wall).feasible
    assert not route_feasibility(gap(need - 0.010)).feasible
    assert feasibility(gap(need + 0.010), wall_margin=wall).feasible
    assert route_feasibility(gap(need + 0.010)).feasible
    with pytest.raises(ParameterError, match="wall_margin"):
        feasibility(gap(0.2), wall_margin=-0.01)


def test_the_top_margin_lowers_the_travel_over_a_low_field() -> None:
    # a field the load clears by M + 5 mm at its highest position: passable there,
    # not 10 mm lower (the route mode's top_margin)
    lay = Layout((Box(0.5, 0.7, 0.0, WS.y_size, Z_TOP - M - 0.005),), PAPER_START, PAPER_GOAL)
    assert feasibility(lay).feasible
    low = feasibility(lay, top_margin=0.010)
    assert not low.feasible and low.clearance == pytest.approx(M - 0.005, abs=1e-9)
    assert not route_feasibility(lay).feasible
