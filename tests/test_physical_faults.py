"""Physical faults (issue 5): sensor faults, planner stops with a reason, collisions reported.

Core-level tests are fast; two co-simulation runs (each in a fresh subprocess,
through :func:`crane_cosim.app.sweep.execute_run`) check that a collision and a planner
stop reach ``summary.json``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.planner import REASON_TEXT, PlanReason
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_cosim.app.summary import TransportLayout, planner_reason, transport_summary
from tests.helpers import cosim_summary, points

BOX = Box(0.6, 0.8, 0.25, 0.5, 0.2)


def test_fault_options_are_validated() -> None:
    with pytest.raises(ParameterError, match="spurious_prob"):
        SensorConfig(spurious_prob=1.5)
    with pytest.raises(ParameterError, match="dead_mask"):
        SensorConfig(dead_mask=1 << 7)
    assert list(SensorConfig(dead_mask=0b1000001).dead) == [1, 0, 0, 0, 0, 0, 1]


def test_dead_sensors_read_no_echo_and_are_detected() -> None:
    cfg = SensorConfig(dead_mask=0b0011100)
    arr = UltrasonicArray([BOX], config=cfg)
    rec = ObstacleRecognizer(config=cfg)
    for k in range(25):
        r = arr.measure(0.2 + 0.01 * k, 0.375)
        assert np.all(r[2:5] == cfg.r_max) and not np.any(arr.valid[2:5])
        assert np.all(r[[0, 1, 5, 6]] < cfg.r_max)  # the floor is in range of the others
        rec.update(r, 0.2 + 0.01 * k, 0.375)
    assert rec.silent_mask(20) == 0b0011100


def test_fault_free_sequence_is_unchanged_by_the_new_options() -> None:
    a = UltrasonicArray([BOX], config=SensorConfig(noise_std=0.003, dropout_prob=0.2, seed=4))
    b = UltrasonicArray(
        [BOX], config=SensorConfig(noise_std=0.003, dropout_prob=0.2, seed=4, dead_mask=0)
    )
    for k in range(20):
        np.testing.assert_array_equal(
            a.measure(0.1 + 0.02 * k, 0.3), b.measure(0.1 + 0.02 * k, 0.3)
        )


def test_spurious_echoes_are_early_and_at_the_configured_rate() -> None:
    p = 0.3
    clean = UltrasonicArray([BOX], config=SensorConfig(resolution=0.0))
    fake = UltrasonicArray([BOX], config=SensorConfig(resolution=0.0, spurious_prob=p, seed=7))
    n_short, n = 0, 0
    for k in range(300):
        x = 0.05 + 0.003 * k
        r0, r1 = clean.measure(x, 0.375), fake.measure(x, 0.375)
        assert np.all(r1 <= r0 + 1e-12)  # never hides an obstacle: only earlier echoes
        assert np.all(r1 >= fake.config.r_min)
        n_short += int(np.sum(r1 < r0 - 1e-12))
        n += r0.size
    # binomial(2100, 0.3): mean 630, sd 21; a draw that equals the true range is rare
    assert abs(n_short - p * n) < 5 * math.sqrt(n * p * (1 - p))


def test_summary_reports_collision_time_place_and_reason() -> None:
    """Hand-made signals: the load passes through a box from t = 1 to 2 s."""
    t = np.linspace(0.0, 3.0, 301)
    x = 0.2 + 0.2 * t  # x = 0.4 .. 0.6 inside [0.4 - R, 0.6 + R] from t = 0.75 to 2.25 s
    box = Box(0.45, 0.55, 0.3, 0.45, 0.1)
    cols = {
        "time": t,
        "plant.x_load": x,
        "plant.y_load": np.full_like(t, 0.375),
        "plant.z_load": np.zeros_like(t),
        "plant.alpha": np.zeros_like(t),
        "plant.beta": np.zeros_like(t),
        "planner.status": np.full_like(t, 2.0),
        "planner.reason_code": np.full_like(t, float(PlanReason.NO_PATH)),
    }
    s = transport_summary(cols, TransportLayout((1.0, 0.6, 0.0), (box,)))
    assert s["collisions"] == 1
    ev = s["collision_events"][0]
    # contact while |x - [0.45, 0.55]| < R: x in (0.40, 0.60) -> t in (1.0, 2.0)
    assert ev["start_s"] == pytest.approx(1.01, abs=0.011)
    assert ev["end_s"] == pytest.approx(1.99, abs=0.011)
    assert 0.40 <= ev["x"] <= 0.60 and ev["depth_mm"] > 0  # in contact there
    assert s["planner_reason_code"] == 4 and s["planner_reason"] == REASON_TEXT[4]
    assert planner_reason(99) == "unknown reason code 99"


def _cosim(tmp_path: Path, params: dict) -> dict:
    return cosim_summary(tmp_path / "run", params, settle_after_s=0.5, interval=0.02)


def test_cosim_invisible_obstacle_collision_is_reported(tmp_path: Path) -> None:
    """The sensor sees no obstacle (its slots are empty): the load hits obstacle A."""
    s = _cosim(
        tmp_path,
        {"variant": "paper_2dof_case2", "sensor.obstacle_count": 0, "stop_time": 25.0},
    )
    assert s["collisions"] >= 1
    ev = s["collision_events"][0]
    assert 0.5 <= ev["x"] <= 0.72 and ev["depth_mm"] > 0  # at A (x 0.55 .. 0.67, +R)
    assert ev["start_s"] > 0
    assert s["min_clearance_mm"] < 0


def test_cosim_no_path_stops_with_its_reason(tmp_path: Path) -> None:
    """A full-width wall across the workspace on the known map: STUCK, reason in summary."""
    s = _cosim(
        tmp_path,
        {
            "variant": "paper_2dof_case2",
            "obstacles": [[0.5, 0.6, 0.0, 0.75, 0.32]],
            "planner.known_map": True,
            "planner.escape": True,
            "planner.mode": 1,
            "stop_time": 10.0,
        },
    )
    assert s["planner_status"] == "stuck"
    assert s["planner_reason_code"] == int(PlanReason.NO_PATH)
    assert "no path" in s["planner_reason"]
    assert s["collisions"] == 0


# --------------------------------------------------------------------------- guarded unknown
# The paper's "unknown = free" rule against the guarded policy (unknown_policy = 1),
# with the real sensor model and recognizer on a kinematic trolley (the load at rest
# below it, 0.1 m/s horizontal, 0.05 m/s hoist). Clearances against the true boxes.

START = np.array([0.05, 0.10, 0.0])
GOAL = np.array([1.05, 0.65, 0.32])


def _drive(boxes, sensor=None, t_max=60.0, **cfg):
    """(last step, minimum true clearance [m]) of a kinematic drive with sensing."""
    from crane_cosim.crane_components.kinematic import kinematic_drive
    from crane_cosim.crane_components.planner import PlannerConfig

    r = kinematic_drive(boxes, START, GOAL, PlannerConfig(**cfg), sensor, t_max=t_max)
    assert not r.timed_out, "neither reached nor stopped"
    return r.step, r.min_clearance


def test_planning_grid_makes_unknown_cells_columns_of_their_bound() -> None:
    from crane_cosim.crane_components.grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
    from crane_cosim.crane_components.planner import PlannerConfig, SrinivasPlanner

    g = HeightGrid()
    g.state[:] = UNKNOWN
    g.bound[:] = np.inf
    g.bound[10, 5] = 0.12  # a free ray passed 0.12 m above this cell
    g.state[12, 5] = FREE
    pl = SrinivasPlanner(GOAL, config=PlannerConfig(unknown_policy=1), start=START)
    eff = pl.planning_grid(g)
    assert not np.any(eff.state == UNKNOWN)
    assert eff.state[10, 5] == OCCUPIED and eff.height[10, 5] == pytest.approx(0.12)
    assert eff.state[12, 5] == FREE
    assert eff.height[20, 10] == pytest.approx(0.35)  # never seen: the workspace height
    # the pad: cells within R + margin (92.7 mm) of the start axis (0.05, 0.10) are free
    assert eff.state[2, 3] == FREE  # nearest point (0.10, 0.15): 70.7 mm
    assert eff.state[3, 2] == OCCUPIED  # nearest point (0.15, 0.10): 100 mm
    # the zone: centre within 0.25 m -> at most start_zone_height
    assert eff.height[3, 2] == pytest.approx(0.15)  # centre (0.175, 0.125): 127 mm
    assert eff.height[6, 2] == pytest.approx(0.35)  # centre (0.325, 0.125): 276 mm
    # the paper policy hands the grid through
    assert SrinivasPlanner(GOAL).planning_grid(g) is g


@settings(max_examples=15, deadline=None)
@given(
    i=st.integers(4, 18),
    j=st.integers(1, 12),
    h=st.floats(0.02, 0.34),
    start=points((0.05, 0.05), (0.6, 0.7)),
)
def test_bound_of_a_cell_covered_by_a_box_is_not_below_the_box(i, j, h, start) -> None:
    """A box covering whole cells: no unknown cell's bound is below its top."""
    x, y = start
    box = Box(0.05 * i, 0.05 * (i + 2), 0.05 * j, 0.05 * (j + 2), h)
    arr = UltrasonicArray([box])
    rec = ObstacleRecognizer()
    for k in range(6):
        xt = min(x + 0.02 * k, 1.2)
        rec.update(arr.measure(xt, y), xt, y)
    g = rec.grid
    cells = g.state[i : i + 2, j : j + 2]
    bound = g.bound[i : i + 2, j : j + 2]
    assert np.all(bound[cells == 0] >= h - 1e-9)


def test_box_in_the_start_blind_zone_guarded_policy_passes_over_it() -> None:
    """A low box 0.12-0.22 m ahead of the start axis: the fan never sees it."""
    box = Box(0.17, 0.27, 0.04, 0.22, 0.12)
    rec = ObstacleRecognizer()
    arr = UltrasonicArray([box])
    for _ in range(5):
        rec.update(arr.measure(0.05, 0.10), 0.05, 0.10)
    assert not np.any(rec.grid.state[3:6, 0:5] == 2)  # not recognised from the start
    _paper, worst0 = _drive([box])
    assert worst0 < 0.0  # unknown = free: the load runs into it
    step, worst = _drive([box], unknown_policy=1)
    assert worst > 0.0  # guarded: never touches it
    assert step.code in (int(PlanReason.REACHED), int(PlanReason.UNSEEN))


@pytest.mark.parametrize("mask", [0b0011100, 0b0010000, 0b0110000])
def test_dead_sensors_guarded_policy_never_collides(mask: int) -> None:
    """Three dead middle sensors; a dead sensor in the direction of travel (29 deg)."""
    from crane_cosim.app.scenario import PAPER_LAYOUT

    step, worst = _drive(list(PAPER_LAYOUT), SensorConfig(dead_mask=mask), unknown_policy=1)
    assert worst > 0.0
    if step.code != int(PlanReason.REACHED):
        assert step.code == int(PlanReason.UNSEEN)
        assert "unseen cell" in step.reason and "guarded unknown" in step.reason
