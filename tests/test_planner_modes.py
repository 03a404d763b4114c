"""Planner modes beyond the paper (issue 8): continuous hand-over and search-guided escape.

Core-level tests with a teleported or kinematically moved load (fast). Each
asserts against independent geometry (:func:`geometry.cylinder_box_clearance`
on the true boxes) or hand-computed values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box, cylinder_box_clearance
from crane_cosim.crane_components.planner import (
    REASON_TEXT,
    PlannerConfig,
    PlanReason,
    PlanStatus,
    SrinivasPlanner,
    grid_from_boxes,
)
from crane_cosim.crane_components.search import CoarseSearch, load_gap
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_cosim.app.layouts import random_layout
from crane_cosim.app.scenario import PAPER_GOAL, PAPER_LAYOUT, PAPER_START

MARGIN = PlannerConfig().margin()  # 42.7 mm
R, H = 0.05, 0.03


def _min_clearance(boxes, a, b) -> float:
    """Smallest load-to-box gap along the segment a -> b (sampled every <= 2 mm)."""
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / 0.002) + 1)
    return min(
        cylinder_box_clearance(a + s * (b - a), R, H, box)
        for s in np.linspace(0.0, 1.0, n)
        for box in boxes
    )


def teleport(boxes, start, goal, max_plans=600, **cfg):
    """Stop-and-go with the load teleported to each NP; (last step, plans, min clearance)."""
    pl = SrinivasPlanner(np.array(goal), config=PlannerConfig(slide_below=0.1, **cfg))
    grid = grid_from_boxes(boxes)
    T = np.array(start, dtype=float)
    worst = math.inf
    for _ in range(max_plans):
        step = pl.update(T, 0.0, grid)
        if boxes:
            worst = min(worst, _min_clearance(boxes, T, step.np))
        if step.status != PlanStatus.MOVING:
            return step, pl.steps, worst
        T = step.np.copy()
    raise AssertionError("planner neither finished nor reported STUCK")  # endless loop


WALL = 0.32  # too tall to pass over: 0.32 + margin > the 0.32 m reachable top
CASES = {
    # an obstacle centred on the start-goal line
    "line": ([Box(0.5, 0.7, 0.25, 0.5, WALL)], (0.1, 0.375, 0.0), (1.1, 0.375, 0.0)),
    # a U open toward the start, the load inside it
    "u_trap": (
        [
            Box(0.55, 0.60, 0.15, 0.60, WALL),
            Box(0.35, 0.60, 0.15, 0.20, WALL),
            Box(0.35, 0.60, 0.55, 0.60, WALL),
        ],
        (0.45, 0.375, 0.0),
        (1.0, 0.375, 0.0),
    ),
    # the goal's load edge 60 mm beside a 0.25 m box
    "goal_60mm": ([Box(0.8, 1.0, 0.3, 0.45, 0.25)], (0.1, 0.1, 0.0), (1.11, 0.375, 0.0)),
    # a 0.2 m gap between two walls: wider than the load plus margins (0.185 m)
    "gap_200mm": (
        [Box(0.5, 0.6, 0.0, 0.25, WALL), Box(0.5, 0.6, 0.45, 0.75, WALL)],
        (0.1, 0.375, 0.0),
        (1.1, 0.375, 0.0),
    ),
    # a 0.15 m gap: no path exists
    "gap_150mm": (
        [Box(0.5, 0.6, 0.0, 0.30, WALL), Box(0.5, 0.6, 0.45, 0.75, WALL)],
        (0.1, 0.375, 0.0),
        (1.1, 0.375, 0.0),
    ),
}


def test_defaults_keep_the_paper_planner() -> None:
    c = PlannerConfig()
    assert c.mode == 0 and c.escape is False
    with pytest.raises(ParameterError, match="mode"):
        PlannerConfig(mode=2)
    assert set(REASON_TEXT) == {int(r) for r in PlanReason}


@pytest.mark.parametrize("name", list(CASES))
def test_escape_reaches_or_reports_no_path(name: str) -> None:
    boxes, start, goal = CASES[name]
    step, plans, worst = teleport(boxes, start, goal, escape=True)
    assert worst >= MARGIN - 1e-6  # the free sphere / polytope still holds every step
    if name == "gap_150mm":
        assert step.status == PlanStatus.STUCK and step.code == PlanReason.NO_PATH
        assert plans <= 2  # known at once, not after a shuttle
        assert "no path" in step.reason
    else:
        assert step.status == PlanStatus.REACHED, step.reason
        assert np.linalg.norm(step.np - np.array(goal)) < 1e-9


@pytest.mark.parametrize("name", ["line", "u_trap", "gap_150mm"])
def test_paper_planner_ends_in_a_clear_stuck(name: str) -> None:
    boxes, start, goal = CASES[name]
    step, plans, worst = teleport(boxes, start, goal)
    assert step.status == PlanStatus.STUCK and step.code == PlanReason.NO_PROGRESS
    assert plans <= PlannerConfig().stuck_window + 10
    assert worst >= MARGIN - 1e-6


def test_z_required_over_a_box_is_height_plus_margin() -> None:
    box = Box(0.4, 0.6, 0.2, 0.4, 0.1)
    pl = SrinivasPlanner(np.array([1.0, 0.6, 0.0]))
    s = CoarseSearch(pl.lower_bound, pl.upper_bound, pl.goal, R, H, MARGIN)
    lo, hi = grid_from_boxes([box]).occupied_columns()
    z = s._z_required(np.array([[0.5, 0.3], [0.5, 0.3 + 0.1 + R + 0.03], [0.9, 0.6]]), lo, hi)
    assert z[0] == pytest.approx(0.1 + MARGIN)  # over the top
    # beside the footprint with a 30 mm horizontal gap: lift by sqrt(m^2 - 0.03^2)
    assert z[1] == pytest.approx(0.1 + math.sqrt(MARGIN**2 - 0.03**2))
    assert z[2] == -math.inf  # far away: any height


def test_load_gap_matches_the_scalar_geometry() -> None:
    rng = np.random.default_rng(3)
    boxes = [Box(0.3, 0.5, 0.1, 0.3, 0.2), Box(0.7, 0.9, 0.4, 0.6, 0.1)]
    lo = np.array([b.lower for b in boxes])
    hi = np.array([b.upper for b in boxes])
    pts = rng.uniform([0, 0, 0], [1.2, 0.75, 0.32], size=(200, 3))
    got = load_gap(pts, lo, hi, R, H)
    want = [min(cylinder_box_clearance(p, R, H, b) for b in boxes) for p in pts]
    apart = np.array(want) > 0
    np.testing.assert_allclose(got[apart], np.array(want)[apart], atol=1e-12)
    assert np.all(got[~apart] <= 0)


def follow(boxes, start, goal, v=0.1, dt=0.05, t_max=120.0, **cfg):
    """A kinematic trolley that drives at v toward the current NP; the load at rest below it."""
    pl = SrinivasPlanner(np.array(goal), config=PlannerConfig(slide_below=0.1, **cfg))
    grid = grid_from_boxes(boxes)
    T = np.array(start, dtype=float)
    t, speed, stops, worst = 0.0, 0.0, 0, math.inf
    while t < t_max:
        step = pl.update(T, speed, grid)
        if step.status != PlanStatus.MOVING:
            return step, t, stops, worst
        s = step.np - T
        n = float(np.linalg.norm(s))
        if n <= v * dt:
            nxt, speed = step.np.copy(), 0.0
            stops += 1
        else:
            nxt, speed = T + s * (v * dt / n), v
        worst = min(worst, _min_clearance(boxes, T, nxt))
        T, t = nxt, t + dt
    raise AssertionError("no end within t_max")


def test_continuous_mode_hands_over_before_arrival() -> None:
    step0, t0, stops0, worst0 = follow(PAPER_LAYOUT, PAPER_START, PAPER_GOAL)
    step1, t1, stops1, worst1 = follow(PAPER_LAYOUT, PAPER_START, PAPER_GOAL, mode=1)
    assert step0.status == step1.status == PlanStatus.REACHED
    # stop-and-go halts at every NP; continuous mode only where a hand-over was unsafe
    assert stops1 <= 0.5 * stops0
    assert t1 <= t0
    assert min(worst0, worst1) >= MARGIN - 1e-6


def test_continuous_hand_over_stays_in_the_polytope() -> None:
    """Every hand-over target keeps margin + continuous_margin to the boxes from P."""
    boxes = [Box(0.5, 0.7, 0.0, 0.4, WALL)]
    pl = SrinivasPlanner(np.array([1.1, 0.375, 0.0]), config=PlannerConfig(mode=1, escape=True))
    grid = grid_from_boxes(boxes)
    T = np.array([0.1, 0.6, 0.0])
    handed = 0
    for _ in range(2000):
        step = pl.update(T, 0.1, grid)
        if step.status != PlanStatus.MOVING:
            break
        if step.code == PlanReason.CONTINUOUS or "planned ahead" in step.reason:
            handed += 1
            assert _min_clearance(boxes, T, step.np) >= MARGIN - 1e-6
        s = step.np - T
        n = float(np.linalg.norm(s))
        T = step.np.copy() if n <= 0.005 else T + s * (0.005 / n)
    assert step.status == PlanStatus.REACHED
    assert handed > 3


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_random_layouts_end_reached_or_stuck_with_reason(seed: int) -> None:
    boxes = random_layout(seed)
    step, _plans, worst = teleport(list(boxes), PAPER_START, PAPER_GOAL, escape=True)
    assert worst >= MARGIN - 1e-6
    assert step.status in (PlanStatus.REACHED, PlanStatus.STUCK)
    if step.status == PlanStatus.STUCK:
        assert step.code in (PlanReason.NO_PROGRESS, PlanReason.MAX_STEPS, PlanReason.NO_PATH)
        assert step.reason


def test_guarded_policy_is_opt_in_and_validated() -> None:
    assert PlannerConfig().unknown_policy == 0
    with pytest.raises(ParameterError, match="unknown_policy"):
        PlannerConfig(unknown_policy=2)
    with pytest.raises(ParameterError, match="unknown_as_obstacle"):
        PlannerConfig(unknown_policy=1, unknown_as_obstacle=True)
    with pytest.raises(ParameterError, match="start_zone"):
        PlannerConfig(start_zone=-0.1)


def test_random_layouts_keep_the_guarded_start_zone() -> None:
    """No footprint within 0.17 m of the start, nothing above 0.15 m within 0.29 m."""
    sx, sy = PAPER_START[0], PAPER_START[1]
    for seed in range(200):
        for b in random_layout(seed):
            dx = max(b.x_min - sx, 0.0, sx - b.x_max)
            dy = max(b.y_min - sy, 0.0, sy - b.y_max)
            d = math.hypot(dx, dy)
            assert d >= 0.17 - 1e-9
            assert b.height <= 0.15 or d >= 0.29 - 1e-9
    # the pad cells of the planner (nearest point within R + margin = 92.7 mm of the
    # start axis) lie within 92.7 mm + one cell diagonal (70.7 mm) < 0.17 m of it
    assert R + MARGIN + 0.05 * math.sqrt(2.0) < 0.17


def test_guarded_policy_on_a_fully_known_map_changes_nothing() -> None:
    """No unknown cells: the guarded planner takes the paper planner's steps."""
    for name in ("line", "goal_60mm"):
        boxes, start, goal = CASES[name]
        a = teleport(boxes, start, goal, escape=True)
        b = teleport(boxes, start, goal, escape=True, unknown_policy=1)
        assert a[0].status == b[0].status and a[1] == b[1]
