"""The route mode's no-progress rule (code 12) and its no-route rule (code 4).

Crafted maps (recognizer arrays set directly, everything else seen free) and
an ideal load that follows the plan at a fixed speed: progress is the
distance advanced along the routes followed, so a route lengthened by a
newly recognised wall is a new reference, while a load that stands or goes
back and forth still stops with code 12.
"""

from __future__ import annotations

import numpy as np
import pytest
from crane_cosim.crane_components.kinematic import kinematic_route_drive
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.planner import PlanReason, PlanStatus
from crane_cosim.crane_components.route_policy import RouteConfig, RoutePlanner

from crane_cosim.app.families import family_layout

START = np.array([0.05, 0.1, 0.0])
GOAL = np.array([1.05, 0.65, 0.32])
DT = 0.05
SPEED = 0.1  # [m/s] horizontal and vertical


def _seen_free() -> OccupancyRecognizer:
    rec = OccupancyRecognizer()
    rec.ceiling[:, :] = 0.0  # every cell seen down to the floor
    rec.version += 1
    return rec


def _wall(rec: OccupancyRecognizer, x: tuple[float, float], y: tuple[float, float]) -> None:
    """A confirmed tall wall (seen from above at 0.335 m)."""
    i = (rec.xc > x[0]) & (rec.xc < x[1])
    j = (rec.yc > y[0]) & (rec.yc < y[1])
    m = i[:, None] & j[None, :]
    rec.hits[m] = 5
    rec.need[m] = 0.33
    rec.ceiling[m] = 0.335
    rec.version += 1


def _follow(T: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
    """One period of an ideal load toward ``target``: the new position and speed."""
    s = target - T
    n = float(np.linalg.norm(s))
    return (target.copy(), 0.0) if n <= SPEED * DT else (T + s * (SPEED * DT / n), SPEED)


def _to_go(pl: RoutePlanner, P: np.ndarray) -> float:
    assert pl.route is not None
    return float(pl._trim(pl.route, P)[2][-1])


def test_a_route_lengthened_by_a_new_wall_is_a_new_reference() -> None:
    """The load follows its route; at 0.35 m along a wall is recognised that
    lengthens the way to go by more than the load covers in ``stuck_time``.
    The load goes on along the new route without a stop until the distance to
    go is back below its best before the wall, more than ``stuck_time`` later
    (with the distance to go as the measure, code 12 came in between)."""
    rec = _seen_free()
    cfg = RouteConfig(stuck_time=1.5, unseen_time=0.0)
    pl = RoutePlanner(GOAL, config=cfg, fine=rec.fine)
    T, v, t = START.copy(), 0.0, 0.0
    t_wall, best_before = None, np.inf
    while t < 20.0:
        step = pl.update(T, v, rec, t=t)
        assert step.status == PlanStatus.MOVING, step.reason
        if t_wall is None:
            best_before = min(best_before, _to_go(pl, T))
            if np.hypot(*(T[:2] - START[:2])) > 0.35:
                _wall(rec, (0.58, 0.62), (0.2, 0.75))  # the way on: below it, near y = 0.1
                t_wall = t
        elif _to_go(pl, T) < best_before - cfg.stuck_progress:
            break  # the old measure's progress at last
        (T, v), t = _follow(T, step.np), t + DT
    assert t_wall is not None
    assert t - t_wall > cfg.stuck_time + 0.2  # the precondition: a longer way round


def _dither(move: str) -> tuple[float, int, str]:
    """No progress: the load stands (``move = "stand"``) while the wall comes
    and goes every 0.5 s, or goes 0.5 s toward its next position and 0.5 s
    back (``"back"``). The time of the stop, its code and its reason."""
    rec = _seen_free()
    cfg = RouteConfig(stuck_time=1.5, unseen_time=0.0)
    pl = RoutePlanner(GOAL, config=cfg, fine=rec.fine)
    T0 = np.array([0.30, 0.30, 0.31])
    T, v, t, k = T0.copy(), 0.0, 0.0, 0
    step = pl.update(T, v, rec, t=t)
    while step.status == PlanStatus.MOVING and t < 10.0:
        k += 1
        t = k * DT
        phase = ((k - 1) // 10) % 2
        if move == "stand" and k % 10 == 0:
            if phase:
                _wall(rec, (0.58, 0.62), (0.2, 0.75))
            else:
                rec.hits[:, :] = 0
                rec.need[:, :] = np.inf
                rec.ceiling[:, :] = 0.0
                rec.version += 1
        elif move == "back":
            T, v = _follow(T, step.np if phase == 0 else T0)
        step = pl.update(T, v, rec, t=t)
    return t, step.code, step.reason


def test_a_load_that_stands_while_its_route_changes_makes_no_progress() -> None:
    t, code, why = _dither("stand")
    assert code == int(PlanReason.NO_PROGRESS_TIME), why
    assert t < 1.5 + 0.2


def test_a_load_that_goes_back_and_forth_makes_no_progress() -> None:
    t, code, why = _dither("back")
    assert code == int(PlanReason.NO_PROGRESS_TIME), why
    assert t < 2 * 1.5


# ---------------------------------------------------------------- corners: slack, one-axis steps


def _drive_past_a_corner(cfg: RouteConfig) -> tuple[int, str]:
    """Everything seen, one tall wall down from the far side; the load drives from
    the start (its way on turns round the wall's lower end). The final code, reason."""
    rec = _seen_free()
    _wall(rec, (0.58, 0.62), (0.2, 0.75))
    pl = RoutePlanner(GOAL, config=cfg, fine=rec.fine)
    T, v, t = START.copy(), 0.0, 0.0
    step = pl.update(T, v, rec, t=t)
    while step.status == PlanStatus.MOVING and t < 40.0:
        (T, v), t = _follow(T, step.np), t + DT
        step = pl.update(T, v, rec, t=t)
    return step.code, step.reason


def test_the_route_keeps_slack_round_a_corner_and_the_load_passes() -> None:
    code, why = _drive_past_a_corner(RouteConfig(stuck_time=3.0, unseen_time=0.0))
    assert code == int(PlanReason.REACHED), why


def _chords_keep_the_margin(slack: float) -> bool:
    """Round the wall's lower end: do the straight ways between route points up to
    6 cm apart keep the margin (both ends do: they are passable nodes)?"""
    rec = _seen_free()
    _wall(rec, (0.58, 0.62), (0.2, 0.75))
    pl = RoutePlanner(GOAL, config=RouteConfig(route_slack=slack), fine=rec.fine)
    pl.search.update(rec.route_heights())
    xy = pl.search.route(START).xy
    z = np.full(len(xy), pl.search.z_cap)
    heights = rec.route_heights()
    ok = True
    for k in range(1, len(xy) - 1):
        for j in range(k + 1, len(xy) - 1):
            if np.hypot(*(xy[j] - xy[k])) > 0.06:
                break
            u = np.linspace(0.0, 1.0, 13)[:, None]
            seg = np.column_stack([xy[k] + u * (xy[j] - xy[k]), np.full(13, z[k])])
            ok &= bool(np.all(pl.clearance_ok(seg, heights)))
    return ok


def test_with_slack_chords_round_a_corner_keep_the_margin() -> None:
    """A shortest route hugs the corner at exactly the margin, so straight ways
    between its points cut inside it (the guard then refuses them); with the
    default 6 mm slack the route keeps off where it can."""
    assert not _chords_keep_the_margin(0.0)
    assert _chords_keep_the_margin(RouteConfig().route_slack)


def test_without_slack_one_axis_steps_pass_the_corner() -> None:
    """Every diagonal way round the hugged corner cuts the margin (on one shape or
    the other); a step along one axis of the route, whose two shapes coincide,
    does not: the load is not held in known space (it was, until code 12)."""
    cfg = RouteConfig(stuck_time=3.0, unseen_time=0.0, route_slack=0.0)
    code, why = _drive_past_a_corner(cfg)
    assert code == int(PlanReason.REACHED), why


def test_a_gap_narrower_than_the_slack_stays_passable() -> None:
    """A gap 4 mm wider than the load + margins (less than the 12 mm the slack would
    need on both sides) keeps a route: tight nodes are dearer, not blocked."""
    rec = _seen_free()
    pl = RoutePlanner(GOAL, fine=rec.fine)
    reach = pl.search.reach
    lo = 0.40 - reach - 0.002  # the gap's lower edge: cells with centres below lo
    hi = 0.40 + reach + 0.002
    _wall(rec, (0.58, 0.62), (-1.0, lo - 0.005))
    _wall(rec, (0.58, 0.62), (hi + 0.005, 1.0))
    step = pl.update(START, 0.0, rec, t=0.0)
    assert step.status == PlanStatus.MOVING, step.reason
    assert pl.route is not None and pl.route.found
    near = np.abs(pl.route.xy[:, 0] - 0.60) < 0.005
    assert np.all(np.abs(pl.route.xy[near, 1] - 0.40) < 0.01)  # through the gap


# ---------------------------------------------------------------- no route (code 4)


def _hypothesis_wall(need: float) -> OccupancyRecognizer:
    """Everything seen free except a band across the workspace at x = 0.6 that echoes
    named (3 each, at ``need``) and no free cone came down to: height unknown."""
    rec = _seen_free()
    i = (rec.xc > 0.58) & (rec.xc < 0.62)
    rec.hits[i, :] = 3
    rec.need[i, :] = need
    rec.ceiling[i, :] = np.inf
    rec.version += 1
    return rec


def test_unconfirmed_echoes_at_their_lowest_heights_leave_a_route() -> None:
    """The band stands for columns as tall as the workspace in the route map (no
    route there); at the heights the echoes show (0.10 m) the load passes over it.
    No code 4; the guard map still blocks the band (the load waits to see it)."""
    rec = _hypothesis_wall(0.10)
    pl = RoutePlanner(GOAL, fine=rec.fine)
    pl.search.update(rec.route_heights())
    assert not pl.search.route(START).found  # the default route map holds none
    step = pl.update(START, 0.0, rec, t=0.0)
    assert step.status == PlanStatus.MOVING, step.reason
    assert pl.route is not None and pl.route.found
    band = (rec.xc > 0.58) & (rec.xc < 0.62)
    assert np.all(pl.guard_map(rec)[band, :] >= rec.Z - 1e-9)
    xy = pl.route.xy
    for k in range(0, len(xy), 5):  # the route passes over the band at the top limit
        if abs(xy[k, 0] - 0.60) < 0.02:
            assert pl.search.z_req[pl.search.node_of(*xy[k])] <= pl.search.z_cap + 1e-12


def test_echoes_that_close_the_way_even_at_their_lowest_heights_are_no_route() -> None:
    rec = _hypothesis_wall(0.30)  # 0.30 m + margin is above the top limit
    pl = RoutePlanner(GOAL, fine=rec.fine)
    step = pl.update(START, 0.0, rec, t=0.0)
    assert step.status == PlanStatus.STUCK
    assert step.code == int(PlanReason.NO_PATH)
    assert "lowest heights" in step.reason


@pytest.mark.slow
def test_no_step_back_up_the_descent_to_a_route_point_passed() -> None:
    """A kinematic drive on a tuning layout (pocket family, seed 0, below 1000). On the
    descent into the pocket the load lay between two route points, a little below
    the profile at the one it had passed, which was taken as a step: 5 mm back and
    up, 5 mm on and down, every 0.1 s until code 12. Now the route point behind is
    no step and the load reaches the goal, never touching the true boxes."""
    lay = family_layout("pocket", 0)
    r = kinematic_route_drive(
        lay.boxes, lay.start, lay.goal, speed=0.2, hoist_speed=0.1, t_max=60.0
    )
    assert r.step.code == int(PlanReason.REACHED), r.step.reason
    assert r.min_clearance > 0.0
