"""Tests of the on-line 3-D Srinivas planner (crane_cosim.crane_components.planner)."""

from __future__ import annotations

import copy
import itertools
import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace, cylinder_box_clearance
from crane_cosim.crane_components.grid import FREE, OCCUPIED, HeightGrid
from crane_cosim.crane_components.planner import (
    PlannerConfig,
    PlanStatus,
    SrinivasPlanner,
    grid_from_boxes,
    load_clearance,
    srinivas_direction,
    srinivas_objective,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import points

S = np.array([0.05, 0.10, 0.0])
G = np.array([1.05, 0.65, 0.32])
R, H = 0.05, 0.03
# low box A (passed over: X-Z avoidance) and tall box B (0.30 m: the load top
# would have to be at 0.30 + margin + 0.03 > 0.35, so it must go around: X-Y)
LAYOUT = [Box(0.25, 0.40, 0.05, 0.35, 0.12), Box(0.60, 0.75, 0.30, 0.55, 0.30)]


def fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    th = math.pi * (1 + 5**0.5) * k
    return np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])


SPHERE = fibonacci_sphere(4000)

vec = points((-2.0,) * 3, (2.0,) * 3)


def run_loop(planner: SrinivasPlanner, grid: HeightGrid, T0: np.ndarray, n: int = 1000):
    """Stop-and-go with the load teleported to each NP (speed 0 on arrival)."""
    T = T0.copy()
    path = [T.copy()]
    step = None
    for _ in range(n):
        step = planner.update(T, 0.0, grid)
        if step.status != PlanStatus.MOVING:
            break
        T = step.np.copy()
        path.append(T.copy())
    return step, np.array(path)


def segment_clearance(path: np.ndarray, boxes: list[Box], samples: int = 21) -> float:
    best = math.inf
    for a, b in itertools.pairwise(path):
        for t in np.linspace(0.0, 1.0, samples):
            q = a + t * (b - a)
            for bx in boxes:
                best = min(best, cylinder_box_clearance(q, R, H, bx))
    return best


# ----------------------------------------------------------------- eqs. (1)-(9)


@settings(max_examples=150, deadline=None)
@given(T=vec, Gp=vec, Ob=vec, C_o=st.floats(0.0, 1.0), r=st.floats(0.01, 0.5))
def test_np_is_the_minimiser_of_F_on_the_sphere(T, Gp, Ob, C_o, r):
    if np.linalg.norm(Ob - T) < 1e-3:
        return
    d, P_o = srinivas_direction(T, Gp, Ob, C_o)
    nd = np.linalg.norm(d)
    if nd < 1e-6:
        return
    NP = T + r * d / nd
    assert np.linalg.norm(NP - T) == pytest.approx(r, rel=1e-12)
    pts = T + r * SPHERE
    F = srinivas_objective(pts, Gp, Ob, P_o)
    F_np = float(srinivas_objective(NP, Gp, Ob, P_o))
    F_max = float(srinivas_objective(T - r * d / nd, Gp, Ob, P_o))
    scale = 1.0 + abs(F_np) + abs(F_max)
    assert np.all(F >= F_np - 1e-9 * scale)
    assert np.all(F <= F_max + 1e-9 * scale)
    # on the sphere F = const - 2 r u.d exactly (independent closed form)
    u = SPHERE
    const = F + 2.0 * r * (u @ d)
    assert np.ptp(const) <= 1e-9 * (1.0 + np.abs(const).max())


@settings(max_examples=100, deadline=None)
@given(T=vec, Gp=vec, Ob=vec, C_o=st.floats(0.01, 1.0))
def test_P_o_scaling(T, Gp, Ob, C_o):
    if np.linalg.norm(Ob - T) < 1e-3:
        return
    d, P_o = srinivas_direction(T, Gp, Ob, C_o)
    D_ot = np.linalg.norm(Ob - T)
    assert P_o == pytest.approx(C_o / D_ot)
    _, P_o2 = srinivas_direction(T, Gp, Ob, 2 * C_o)
    assert P_o2 == pytest.approx(2 * P_o)
    # the repulsive term has the constant length C_o and points away from Ob
    rep = d - (Gp - T)
    assert np.linalg.norm(rep) == pytest.approx(C_o, rel=1e-9)
    assert rep @ (Ob - T) == pytest.approx(-C_o * D_ot, rel=1e-9)
    d0, P0 = srinivas_direction(T, Gp, None, C_o)
    assert P0 == 0.0 and np.array_equal(d0, Gp - T)


def test_srinivas_direction_rejects_coincident_obstacle():
    with pytest.raises(InputError, match="'O'"):
        srinivas_direction(np.zeros(3), np.ones(3), np.zeros(3), 0.3)


# ----------------------------------------------------------------- one step


def free_grid() -> HeightGrid:
    g = HeightGrid()
    g.state[:] = FREE
    return g


def test_no_obstacle_steps_toward_the_goal():
    p = SrinivasPlanner(G)
    s = p.next_position(S, free_grid())
    u = (G - S) / np.linalg.norm(G - S)
    assert s.status == PlanStatus.MOVING and s.obstacle is None
    np.testing.assert_allclose(s.np, S + 0.10 * u, atol=1e-12)
    # the unknown grid (nothing recognised) behaves the same with the default config
    np.testing.assert_allclose(p.next_position(S, HeightGrid()).np, S + 0.10 * u, atol=1e-12)


def test_far_obstacle_outside_influence_range_is_ignored_for_direction():
    grid = grid_from_boxes([Box(1.0, 1.1, 0.0, 0.1, 0.1)])
    T = np.array([0.3, 0.4, 0.1])
    s = SrinivasPlanner(G).next_position(T, grid)
    u = (G - T) / np.linalg.norm(G - T)
    np.testing.assert_allclose(s.np, T + 0.1 * u, atol=1e-12)


def test_goal_inside_free_sphere_steps_straight_to_goal():
    p = SrinivasPlanner(G)
    T = G - np.array([0.05, 0.03, 0.02])
    s = p.next_position(T, free_grid())
    np.testing.assert_array_equal(s.np, G)
    assert "goal inside" in s.reason
    # with an obstacle whose clearance still exceeds |G - T| + margin
    grid = grid_from_boxes([Box(0.6, 0.7, 0.0, 0.2, 0.1)])
    s2 = p.next_position(T, grid)
    np.testing.assert_array_equal(s2.np, G)


def test_srinivas_step_matches_hand_computed_equations():
    # obstacle column at cell x in [0.45, 0.5], y in [0.3, 0.4], full height
    grid = grid_from_boxes([Box(0.45, 0.5, 0.3, 0.4, 0.35)])
    cfg = PlannerConfig()
    p = SrinivasPlanner(G, config=cfg)
    T = np.array([0.25, 0.2, 0.1])
    s = p.next_position(T, grid)
    c = T + np.array([0, 0, H / 2])
    Ob = np.array([0.45, 0.3, c[2]])  # nearest point of the column to the centre
    np.testing.assert_allclose(s.obstacle, Ob, atol=1e-12)
    gap = math.hypot(0.2, 0.1) - R
    r_fc = min(gap - cfg.margin(), 0.1)
    assert s.r_fc == pytest.approx(r_fc)
    d = (G - T) - cfg.C_o / np.linalg.norm(Ob - c) * (Ob - c)
    np.testing.assert_allclose(s.np, T + r_fc * d / np.linalg.norm(d), atol=1e-12)


def test_local_minimum_gives_finite_np_on_sphere():
    # goal exactly C_o = 0.3 m behind the obstacle point: d = 0
    Gm = np.array([0.6, 0.35, 0.1])
    grid = grid_from_boxes([Box(0.45, 0.5, 0.3, 0.4, 0.35)])
    p = SrinivasPlanner(Gm)
    T = np.array([0.3, 0.35, 0.1])
    d, _ = srinivas_direction(
        T + np.array([0, 0, H / 2]),
        Gm + np.array([0, 0, H / 2]),
        np.array([0.45, 0.35, 0.115]),
        0.3,
    )
    assert np.linalg.norm(d) < 1e-12
    s = p.next_position(T, grid)
    assert s.status == PlanStatus.MOVING and "escape over" in s.reason
    assert np.all(np.isfinite(s.np))
    assert np.linalg.norm(s.np - T) == pytest.approx(s.r_fc, rel=1e-12)
    assert s.np[2] > T[2]  # "over" preferred
    # ceiling close above: the escape turns to a side, still on the sphere
    Tc = np.array([0.3, 0.35, 0.32])
    Gc = np.array([0.6, 0.35, 0.32])
    s2 = SrinivasPlanner(Gc).next_position(Tc, grid)
    assert "escape left" in s2.reason
    assert np.linalg.norm(s2.np - Tc) == pytest.approx(s2.r_fc, rel=1e-12)


def test_too_close():
    grid = grid_from_boxes([Box(0.45, 0.5, 0.3, 0.4, 0.35)])
    p = SrinivasPlanner(G)
    T = np.array([0.45 - R - 0.01, 0.35, 0.1])  # 10 mm gap < margin
    s = p.next_position(T, grid)
    assert s.status == PlanStatus.TOO_CLOSE and s.r_fc < 0
    np.testing.assert_array_equal(s.np, T)
    assert "margin" in s.reason


# ----------------------------------------------------------------- safety properties


@settings(max_examples=80, deadline=None)
@given(
    T=points((0.0, 0.0, 0.0), (1.2, 0.75, 0.35)),
    corner=points((0.0, 0.0, 0.01), (1.0, 0.55, 0.35)),  # (x, y, height) of a 0.2 m box
    goal=points((0.05, 0.05, 0.0), (1.15, 0.70, 0.32)),
)
def test_np_stays_in_workspace_and_clear(T, corner, goal):
    bx, by, bh = corner
    box = Box(bx, bx + 0.2, by, by + 0.2, bh)
    grid = grid_from_boxes([box])
    p = SrinivasPlanner(goal)
    s = p.next_position(T, grid)
    assert Workspace().contains(s.np, tol=1e-12)
    assert np.linalg.norm(s.np - T) <= p.config.r_fc_max + 1e-12
    inside = np.all(T >= p.lower_bound) and np.all(T <= p.upper_bound)
    if inside:
        assert np.all(s.np >= p.lower_bound - 1e-12) and np.all(s.np <= p.upper_bound + 1e-12)
    if s.status != PlanStatus.MOVING:
        return
    # the segment T -> NP keeps the margin to the recognised columns (or does not come closer)
    lo, hi = grid.occupied_columns()
    cols = [Box(a[0], b[0], a[1], b[1], b[2]) for a, b in zip(lo, hi, strict=True)]
    start = min(cylinder_box_clearance(T, R, H, c) for c in cols)
    need = min(p.margin, start) - 1e-9
    assert segment_clearance(np.array([T, s.np]), cols, samples=11) >= need


@settings(max_examples=100, deadline=None)
@given(
    T=points((-0.5, -0.5, -0.3), (1.5, 1.5, 0.6)),
    bx=st.floats(0.0, 1.0),
    by=st.floats(0.0, 1.0),
    bh=st.floats(0.0, 0.35),
)
def test_load_clearance_matches_geometry_and_normal(T, bx, by, bh):
    box = Box(bx, bx + 0.15, by, by + 0.1, bh)
    gap, n = load_clearance(T, box.lower[None], box.upper[None], R, H)
    ref = cylinder_box_clearance(T, R, H, box)
    if ref > 0:
        assert gap[0] == pytest.approx(ref, abs=1e-12)
        assert np.linalg.norm(n[0]) == pytest.approx(1.0)
        # moving along the normal increases the gap at unit rate
        eps = 1e-4
        assert cylinder_box_clearance(T + eps * n[0], R, H, box) == pytest.approx(
            ref + eps, abs=1e-9
        )
    else:
        assert gap[0] <= 0.0


def test_grid_from_boxes_is_conservative():
    box = Box(0.27, 0.41, 0.12, 0.33, 0.17)
    grid = grid_from_boxes([box])
    occ = np.argwhere(grid.state == OCCUPIED)
    assert occ[:, 0].min() == 5 and occ[:, 0].max() == 8  # 0.25 .. 0.45
    assert occ[:, 1].min() == 2 and occ[:, 1].max() == 6  # 0.10 .. 0.35
    assert np.all(grid.height[grid.state == OCCUPIED] == 0.17)
    assert np.count_nonzero(grid.state == FREE) == grid.state.size - 20
    # edges on cell boundaries do not spill into the neighbours
    g2 = grid_from_boxes([Box(0.25, 0.45, 0.10, 0.35, 0.1)])
    assert np.count_nonzero(g2.state == OCCUPIED) == 4 * 5
    with pytest.raises(ParameterError, match="boxes"):
        grid_from_boxes(["not a box"])  # type: ignore[list-item]


# ----------------------------------------------------------------- on-line loop


def test_stop_and_go_reaches_paper_goal_through_two_obstacles():
    # the straight line S -> G would hit both boxes
    line = np.array([S, G])
    for bx in LAYOUT:
        assert segment_clearance(line, [bx], samples=201) < 0.0
    grid = grid_from_boxes(LAYOUT)
    p = SrinivasPlanner(G)
    step, path = run_loop(p, grid, S)
    assert step.status == PlanStatus.REACHED, step.reason
    np.testing.assert_allclose(path[-1], G, atol=1e-12)
    assert p.steps < 100
    assert segment_clearance(path, LAYOUT) >= p.margin - 1e-9
    ws = Workspace()
    assert all(ws.contains(q) for q in path)
    # passed over A (above its top while over its footprint) and around B (never above it)
    over_a = [q for q in path if 0.25 - R < q[0] < 0.40 + R and 0.05 - R < q[1] < 0.35 + R]
    assert over_a and min(q[2] for q in over_a) > 0.12
    assert max(q[2] for q in path) <= 0.32 + 1e-12


def test_u_shaped_trap_ends_stuck_in_bounded_steps():
    h = 0.35
    trap = [
        Box(0.60, 0.65, 0.15, 0.60, h),  # back wall
        Box(0.30, 0.65, 0.15, 0.20, h),  # arms
        Box(0.30, 0.65, 0.55, 0.60, h),
    ]
    grid = grid_from_boxes(trap)
    goal = np.array([1.0, 0.375, 0.1])
    p = SrinivasPlanner(goal, config=PlannerConfig(stuck_window=20, max_steps=300))
    step, path = run_loop(p, grid, np.array([0.2, 0.375, 0.1]), n=5000)
    assert step.status == PlanStatus.STUCK, step.reason
    assert p.steps <= 300
    assert segment_clearance(path, trap) >= p.margin - 1e-9
    # latched: later calls hold the position
    again = p.update(path[-1], 0.0, grid)
    assert again.status == PlanStatus.STUCK and np.array_equal(again.np, step.np)


def test_max_steps_bounds_the_loop():
    p = SrinivasPlanner(G, config=PlannerConfig(max_steps=3, r_fc_max=0.01))
    step, _ = run_loop(p, free_grid(), S)
    assert step.status == PlanStatus.STUCK and "max_steps" in step.reason and p.steps == 3


def test_update_keeps_np_until_arrived_and_settled():
    p = SrinivasPlanner(G)
    grid = free_grid()
    s1 = p.update(S, 0.0, grid)
    assert p.steps == 1
    mid = 0.5 * (S + s1.np)
    assert p.update(mid, 0.2, grid) is s1  # on the way
    assert p.update(s1.np, 0.2, grid) is s1  # there, but still moving
    s2 = p.update(s1.np + np.array([0.002, 0, 0]), 0.001, grid)  # arrived and settled
    assert p.steps == 2 and not np.array_equal(s2.np, s1.np)
    u = (G - s2.np) / np.linalg.norm(G - s2.np)
    T2 = s1.np + np.array([0.002, 0, 0])
    np.testing.assert_allclose(s2.np, T2 + 0.1 * (G - T2) / np.linalg.norm(G - T2), atol=1e-12)
    assert u @ (s2.np - T2) > 0


def test_replans_when_a_new_obstacle_is_recognised_on_the_segment():
    p = SrinivasPlanner(G)
    grid = HeightGrid()
    s1 = p.update(S, 0.0, grid)
    T = S + 0.3 * (s1.np - S)
    grid2 = grid.copy()
    i, j = grid2.cell_of(*(s1.np[:2] + np.array([0.06, 0.06])))
    grid2.state[i, j] = OCCUPIED
    grid2.height[i, j] = 0.35
    s2 = p.update(T, 0.1, grid2)
    assert p.steps == 2 and s2 is not s1
    assert np.linalg.norm(s2.np - T) <= s2.r_fc + 1e-12
    # an unchanged grid does not trigger a re-plan while moving
    assert p.update(T + 0.001, 0.1, grid2) is s2


def test_reached_is_latched():
    p = SrinivasPlanner(G)
    s = p.update(G + np.array([0.001, 0, 0]), 0.0, free_grid())
    assert s.status == PlanStatus.REACHED
    np.testing.assert_array_equal(s.np, G)
    assert p.update(S, 0.0, free_grid()).status == PlanStatus.REACHED
    p.reset()
    assert p.update(S, 0.0, free_grid()).status == PlanStatus.MOVING


def test_state_save_restore_and_deepcopy():
    grid = grid_from_boxes(LAYOUT)
    p = SrinivasPlanner(G)
    T = S.copy()
    for _ in range(5):
        T = p.update(T, 0.0, grid).np
    saved = p.get_state()
    twin = copy.deepcopy(p)
    a = [T]
    for _ in range(5):
        a.append(p.update(a[-1], 0.0, grid).np)
    p.set_state(saved)
    b = [T]
    for _ in range(5):
        b.append(p.update(b[-1], 0.0, grid).np)
    c = [T]
    for _ in range(5):
        c.append(twin.update(c[-1], 0.0, grid).np)
    np.testing.assert_array_equal(np.array(a), np.array(b))
    np.testing.assert_array_equal(np.array(a), np.array(c))
    with pytest.raises(ParameterError, match="'state'"):
        p.set_state({"steps": 1})


def test_unknown_as_obstacle_option():
    grid = HeightGrid()  # everything unknown
    p = SrinivasPlanner(G, config=PlannerConfig(unknown_as_obstacle=True))
    assert p.next_position(S, grid).status == PlanStatus.TOO_CLOSE
    grid.state[:] = FREE
    assert p.next_position(S, grid).status == PlanStatus.MOVING


# ----------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"C_o": -0.1}, "C_o"),
        ({"C_o": math.nan}, "C_o"),
        ({"r_fc_max": 0.0}, "r_fc_max"),
        ({"r_fc_max": -1.0}, "r_fc_max"),
        ({"goal_tol": 0.0}, "goal_tol"),
        ({"tracking_margin": -0.01}, "tracking_margin"),
        ({"swing_angle_max": 2.0}, "swing_angle_max"),
        ({"max_steps": 0}, "max_steps"),
        ({"stuck_window": 2.5}, "stuck_window"),
        ({"unknown_height": -1.0}, "unknown_height"),
    ],
)
def test_config_validation_names_parameter(kwargs, name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        PlannerConfig(**kwargs)


def test_planner_argument_validation():
    with pytest.raises(ParameterError, match="'goal'"):
        SrinivasPlanner(np.array([math.nan, 0.3, 0.1]))
    with pytest.raises(ParameterError, match="'goal'"):
        SrinivasPlanner(np.array([1.3, 0.3, 0.1]))
    with pytest.raises(ParameterError, match="'goal'"):
        SrinivasPlanner(np.array([0.5, 0.3, 0.34]))  # load top above the ceiling
    with pytest.raises(ParameterError, match="'goal'"):
        SrinivasPlanner(np.array([0.5, 0.3]))
    with pytest.raises(ParameterError, match="'config'"):
        SrinivasPlanner(G, config={"C_o": 0.3})  # type: ignore[arg-type]
    p = SrinivasPlanner(G)
    grid = free_grid()
    with pytest.raises(InputError, match="'T'"):
        p.update(np.array([0.1, math.nan, 0.0]), 0.0, grid)
    with pytest.raises(InputError, match="'T'"):
        p.next_position(np.array([100.0, 100.0, 0.0]), grid)  # mm by mistake
    with pytest.raises(InputError, match="'speed'"):
        p.update(S, -1.0, grid)
    with pytest.raises(InputError, match="'speed'"):
        p.update(S, math.inf, grid)
    with pytest.raises(InputError, match="'grid'"):
        p.update(S, 0.0, "grid")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="'grid'"):
        p.update(S, 0.0, HeightGrid(Workspace(2.0, 1.0, 0.5)))
