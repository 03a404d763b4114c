"""Steered sensor fan and the planner's time rules (issues 5 and 8, beyond the paper).

Core level: the turret's rate limit and wrap-around, the coarse search's
look-ahead point, the planner's fan bearing, the STUCK-by-time rules (codes 12,
13). Kinematic drives (planner core + sensor model + recognizer + turret on an
ideal trolley) show what steering buys on a random layout; one co-simulation
run of ``scenarios/beyond_paper`` checks the FMU wiring end to end.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.kinematic import kinematic_drive
from crane_cosim.crane_components.planner import (
    PlannerConfig,
    PlanReason,
    PlanStatus,
    SrinivasPlanner,
    grid_from_boxes,
)
from crane_cosim.crane_components.search import CoarseSearch
from crane_cosim.crane_components.uss import (
    FanTurret,
    SensorConfig,
    wrap_angle,
)

from crane_cosim.app.layouts import random_layout
from crane_cosim.app.scenario import PAPER_GOAL, PAPER_START, VARIANTS, crane_system
from tests.helpers import cosim_summary

START = np.array(PAPER_START)
GOAL = np.array(PAPER_GOAL)


# ----------------------------------------------------------------------------- turret
def test_wrap_angle_is_in_minus_pi_to_pi() -> None:
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)
    assert wrap_angle(2 * math.pi + 0.25) == pytest.approx(0.25)


def test_turret_turns_at_its_rate_the_short_way_round() -> None:
    tur = FanTurret(0.0, rate=1.0)
    assert tur.step(0.5, 0.1) == pytest.approx(0.1)  # rate-limited
    assert tur.step(0.5, 1.0) == pytest.approx(0.5)  # reaches it, no overshoot
    tur = FanTurret(math.radians(170), rate=1.0)
    # to -170 deg the short way is +20 deg through 180, not -340 deg
    h = tur.step(math.radians(-170), 0.2)
    assert wrap_angle(h - math.radians(170)) == pytest.approx(0.2)
    h = tur.step(math.radians(-170), 1.0)
    assert h == pytest.approx(math.radians(-170))


def test_turret_rejects_bad_values() -> None:
    with pytest.raises(ParameterError, match="rate"):
        FanTurret(0.0, 0.0)
    with pytest.raises(ParameterError, match="heading"):
        FanTurret(math.nan, 1.0)
    tur = FanTurret(0.0, 1.0)
    with pytest.raises(InputError, match="heading_cmd"):
        tur.step(math.inf, 0.05)
    with pytest.raises(InputError, match="dt"):
        tur.step(0.0, -1.0)


# ----------------------------------------------------------------------------- look-ahead
def _search() -> CoarseSearch:
    pl = SrinivasPlanner(GOAL, config=PlannerConfig(escape=True))
    assert pl._search is not None
    return pl._search


def test_search_look_ahead_point_lies_on_the_path_at_the_distance() -> None:
    wall = Box(0.5, 0.6, 0.0, 0.55, 0.34)  # tall: the path goes round its +y end
    s = _search()
    grid = grid_from_boxes([wall])
    T = np.array([0.3, 0.2, 0.1])
    res = s.subgoal(T, grid, ahead=0.43)
    assert res.ahead is not None and res.subgoal is not None
    # along the path, so never farther than 0.43 m in a straight line (plus a lattice step)
    assert float(np.linalg.norm(res.ahead - T)) <= 0.43 + 0.03
    # ... and it leads round the wall: toward +y, not straight at the wall
    assert res.ahead[1] > T[1] + 0.15
    assert s.subgoal(T, grid).ahead is None  # not asked for
    near = GOAL - np.array([0.1, 0.0, 0.0])
    r2 = s.subgoal(near, grid, ahead=0.43)  # the goal in sight, closer than 0.43 m
    np.testing.assert_allclose(r2.ahead, GOAL)


def test_planner_fan_heading_follows_the_way_on() -> None:
    pl = SrinivasPlanner(GOAL, config=PlannerConfig())
    assert pl.fan_heading(0.05, 0.1, 0.7) == 0.7  # before the first plan: keep
    # no obstacle: the steps go straight at the goal, and so does the fan
    pl.update(START, 0.0, grid_from_boxes([]))
    assert pl.fan_heading(START[0], START[1], 0.0) == pytest.approx(math.atan2(0.55, 1.0))
    # a look point above the trolley axis (within 1 cm): keep the bearing
    pl._look = np.array([START[0] + 0.005, START[1], 0.3])
    assert pl.fan_heading(START[0], START[1], -1.2) == -1.2
    # escape: toward the coarse path round a tall wall, not toward the goal
    wall = Box(0.5, 0.6, 0.0, 0.55, 0.34)
    pe = SrinivasPlanner(GOAL, config=PlannerConfig(escape=True))
    T = np.array([0.3, 0.2, 0.1])
    pe.next_position(T, grid_from_boxes([wall]))
    h = pe.fan_heading(T[0], T[1], 0.0)
    assert h > math.atan2(GOAL[1] - T[1], GOAL[0] - T[0]) + math.radians(10)


# ----------------------------------------------------------------------------- time rules
def _held(cfg: PlannerConfig, t_end: float) -> tuple[object, float]:
    """Planner fed a load that never moves (a jammed crane): last step and its time."""
    pl = SrinivasPlanner(GOAL, config=cfg)
    grid = grid_from_boxes([])
    t, step = 0.0, None
    while t < t_end:
        step = pl.update(START, 0.0, grid, t=t)
        if step.status != PlanStatus.MOVING:
            return step, t
        t += 0.05
    return step, t


def test_no_progress_in_time_ends_stuck_with_code_12() -> None:
    # the step rule is out of the way (window > steps taken); the time rule decides
    cfg = PlannerConfig(stuck_time=5.0, stuck_window=10_000, max_steps=10_000)
    step, t = _held(cfg, 60.0)
    assert step.status == PlanStatus.STUCK and step.code == int(PlanReason.NO_PROGRESS_TIME)
    assert 5.0 < t <= 5.0 + 0.1 + 1e-9
    assert "in 5 s" in step.reason


def test_time_limit_ends_stuck_with_code_13() -> None:
    cfg = PlannerConfig(time_limit=2.0, stuck_window=10_000, max_steps=10_000)
    step, t = _held(cfg, 60.0)
    assert step.code == int(PlanReason.TIME_LIMIT) and 2.0 < t <= 2.1 + 1e-9
    with pytest.raises(ParameterError, match="time_limit"):
        PlannerConfig(time_limit=-1.0)
    with pytest.raises(ParameterError, match="stuck_time"):
        PlannerConfig(stuck_time=-1.0)
    # 0 (an FMU cannot take inf) and inf switch a rule off
    for off in (0.0, math.inf):
        step, _t = _held(
            PlannerConfig(time_limit=off, stuck_time=off, max_steps=10_000, stuck_window=10_000),
            20.0,
        )
        assert step.status == PlanStatus.MOVING


def test_time_rules_need_the_time_and_do_not_touch_a_moving_run() -> None:
    cfg = PlannerConfig(stuck_time=1.0, time_limit=1.0, stuck_window=10_000, max_steps=10_000)
    pl = SrinivasPlanner(GOAL, config=cfg)
    grid = grid_from_boxes([])
    for _ in range(200):  # 10 s of calls without t: no time rule
        step = pl.update(START, 0.0, grid)
    assert step.status == PlanStatus.MOVING
    with pytest.raises(InputError, match="input 't' = nan"):
        pl.update(START, 0.0, grid, t=math.nan)
    # a load that keeps making progress is not stopped by stuck_time (it takes
    # 11-15 s, far beyond stuck_time = 3 s), and arrives
    r = kinematic_drive([], START, GOAL, PlannerConfig(stuck_time=3.0), t_max=60.0)
    assert r.step.status == PlanStatus.REACHED and r.time > 3 * 3.0


# ----------------------------------------------------------------------------- drives
def _drive(boxes, steer: bool):
    """Kinematic drive (0.1 m/s, hoist 0.05 m/s): (last step, min true clearance [m], bearings)."""
    cfg = PlannerConfig(mode=1, escape=True, unknown_policy=1)
    r = kinematic_drive(boxes, START, GOAL, cfg, SensorConfig(), steer=steer, t_max=200.0)
    assert not r.timed_out
    return r.step, r.min_clearance, r.headings


def test_kinematic_drive_without_obstacles_takes_the_straight_line_time() -> None:
    r = kinematic_drive([], START, GOAL, PlannerConfig(), t_max=60.0)
    assert r.step.status == PlanStatus.REACHED and not r.timed_out
    assert r.min_clearance == math.inf
    d = GOAL - START
    # no faster than the slower axis allows, and at most a few stop-and-go pauses more
    t_min = max(math.hypot(d[0], d[1]) / 0.1, d[2] / 0.05)
    assert t_min <= r.time <= t_min + 4.0
    with pytest.raises(ParameterError, match="speed"):
        kinematic_drive([], START, GOAL, speed=0.0)


def test_steered_fan_reaches_where_the_fixed_fan_stops_at_unseen_cells() -> None:
    """Random layout 17: the detour leads to +y, outside the fixed fan's view."""
    boxes = list(random_layout(17))
    fixed, worst_f, _ = _drive(boxes, steer=False)
    assert fixed.status == PlanStatus.STUCK and fixed.code == int(PlanReason.UNSEEN)
    steered, worst_s, headings = _drive(boxes, steer=True)
    assert steered.status == PlanStatus.REACHED
    assert worst_f > 0.0 and worst_s > 0.0  # neither touches a true box
    assert max(headings) - min(headings) > math.radians(20)  # the fan did turn


# ----------------------------------------------------------------------------- co-simulation
def test_beyond_paper_scenario_wires_the_fan() -> None:
    spec = crane_system(VARIANTS["beyond_paper"])
    pairs = {
        (c.start_component, c.start_variable, c.end_component, c.end_variable)
        for c in spec.connections
    }
    assert ("planner", "heading_cmd", "sensor", "heading_cmd") in pairs
    assert ("sensor", "fan_heading", "planner", "fan_heading") in pairs
    comp = {c.name: c for c in spec.components}
    assert comp["sensor"].parameters["fan_steering"] is True
    assert comp["planner"].parameters["fan_steering"] is True
    paper = crane_system(VARIANTS["paper_2dof_case2"])
    assert not any("heading" in c.start_variable for c in paper.connections)
    # steering only through steer_fan: a binding alone would leave the fan unwired
    from dataclasses import replace

    for side in ("sensor", "planner"):
        bad = replace(VARIANTS["paper_2dof_case2"], extra={f"{side}.fan_steering": True})
        with pytest.raises(ValueError, match=f"'{side}.fan_steering': use CraneScenario"):
            crane_system(bad)


def test_cosim_beyond_paper_reaches_the_goal_with_a_turning_fan(
    built_fmus: Path, tmp_path: Path
) -> None:
    params = {"variant": "beyond_paper", "stop_time": 60.0}
    s = cosim_summary(tmp_path / "run", params, fmu_dir=built_fmus)
    assert s["reached_goal"] and s["collisions"] == 0
    assert s["min_clearance_mm"] > 50.0
    # the controller's keep-in option: the load stays inside the workspace (issue 13)
    assert s["bound_violations"] == 0, s["bound_violation_events"]
    with open(tmp_path / "run" / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    fan = np.array([float(r["sensor.fan_heading"]) for r in rows])
    cmd = np.array([float(r["planner.heading_cmd"]) for r in rows])
    t = np.array([float(r["time"]) for r in rows])
    assert fan.max() - fan.min() > math.radians(20)  # it turned
    rate = np.abs(np.diff(np.unwrap(fan))) / np.diff(t)
    assert rate.max() <= math.pi + 1e-6  # never faster than fan_rate
    # it follows the command: within 0.1 s of turning at full rate behind it
    lag = np.abs(np.angle(np.exp(1j * (cmd[:-2] - fan[2:]))))
    assert np.median(lag) < math.radians(5)
