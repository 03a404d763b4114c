"""Route mode (crane_components.route_policy): active sensing, guard, stuck reason, FMU."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.planner import PlanReason, PlanStatus
from crane_cosim.crane_components.route_policy import RouteConfig, RoutePlanner
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray

from tests.helpers import cosim_summary

START = np.array([0.05, 0.1, 0.0])
GOAL = np.array([1.05, 0.65, 0.32])


def _on_route(pl: RoutePlanner, p: np.ndarray) -> float:
    xy = pl.route.xy
    return float(np.min(np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])))


def test_fan_turns_toward_the_unknown_cells_on_the_route() -> None:
    rec = OccupancyRecognizer()
    pl = RoutePlanner(GOAL, fine=rec.fine)
    rec.update(np.full(7, 4.0), *START[:2], 0.0)  # a lost reading: nothing known
    step = pl.update(START, 0.0, rec, t=0.0)
    assert step.status == PlanStatus.MOVING
    look = pl._look
    assert look is not None
    # the look point: the unseen cells that block the first unknown route point
    assert _on_route(pl, look) < pl.reach + 0.011
    bound = pl.guard_map(rec)
    assert not pl.clearance_ok(look[None, :], bound)[0]  # not yet known
    d = math.hypot(look[0] - START[0], look[1] - START[1])
    assert d >= pl.config.view_near - 1e-9  # ... and far enough to be seen
    heading = pl.fan_heading(START[0], START[1], 0.0)
    off = math.degrees(heading - math.atan2(look[1] - START[1], look[0] - START[0]))
    assert min(abs(off - p) for p in pl.config.fan_phases_deg) < 1e-9  # aimed, plus a phase
    # once that stretch has been looked at, the look point moves on along the route
    arr = UltrasonicArray([])
    for _ in range(10):
        rec.update(arr.measure(START[0], START[1], heading), START[0], START[1], heading)
    pl.update(START, 0.0, rec, t=0.05)
    for k in range(8):  # the look point is refreshed every LOOK_EVERY periods
        pl.update(START, 0.0, rec, t=0.1 + 0.05 * k)
    look2 = pl._look
    assert look2 is not None
    xy = pl.route.xy
    along = np.cumsum(np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T)])
    i1 = int(np.argmin(np.hypot(xy[:, 0] - look[0], xy[:, 1] - look[1])))
    i2 = int(np.argmin(np.hypot(xy[:, 0] - look2[0], xy[:, 1] - look2[1])))
    assert along[i2] > along[i1] + 0.02
    assert not pl.clearance_ok(look2[None, :], pl.guard_map(rec))[0]


def test_next_positions_stay_in_space_that_has_been_looked_at() -> None:
    """Empty world, fixed fan: each NP's way is clear in the guard map of its time,
    and the load never leaves the start pad before the fan has seen beyond it."""
    cfg = SensorConfig()
    arr, rec = UltrasonicArray([], config=cfg), OccupancyRecognizer(config=cfg)
    pl = RoutePlanner(GOAL, fine=rec.fine)
    T = START.copy()
    for k in range(200):
        h = pl.fan_heading(T[0], T[1], 0.0) if k else 0.0
        rec.update(arr.measure(T[0], T[1], h), T[0], T[1], h)
        step = pl.update(T, 0.0, rec, t=0.05 * k)
        if step.status != PlanStatus.MOVING:
            break
        if step.code != int(PlanReason.HOLDING):
            assert np.all(pl.clearance_ok(pl._way(T, step.np), pl.guard_map(rec)))
        T = step.np.copy()  # jump there: the strictest test of the guard
    assert step.status == PlanStatus.REACHED


def test_no_route_is_stuck_with_the_reason() -> None:
    rec = OccupancyRecognizer()
    # a recognised tall wall across the workspace at x = 0.6 (confirmed from above)
    i = (rec.xc > 0.58) & (rec.xc < 0.62)
    rec.hits[i, :] = 5
    rec.need[i, :] = 0.33
    rec.ceiling[i, :] = 0.335
    rec.ceiling[~i, :] = 0.0  # the rest seen free
    rec.version += 1
    pl = RoutePlanner(GOAL, fine=rec.fine)
    step = pl.update(START, 0.0, rec, t=0.0)
    assert step.status == PlanStatus.STUCK
    assert step.code == int(PlanReason.NO_PATH)
    assert "wall it off" in step.reason


def test_route_config_rejects_bad_values() -> None:
    from crane_cosim.crane_components.errors import ParameterError

    with pytest.raises(ParameterError, match="step"):
        RouteConfig(step=0.0)
    with pytest.raises(ParameterError, match="view_min"):
        RouteConfig(view_min=-1.0)


def test_fmu_route_mode_reaches_the_goal_on_the_paper_layout(
    built_fmus: Path, tmp_path: Path
) -> None:
    params = {"variant": "beyond_paper", "stop_time": 60.0, "planner.algorithm": 1}
    s = cosim_summary(tmp_path / "run", params, timeout_s=400.0, fmu_dir=built_fmus)
    assert s["reached_goal"] and s["collisions"] == 0
    assert s["min_clearance_mm"] > 40.0
