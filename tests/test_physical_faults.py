"""Physical faults (issue 5): sensor faults, planner stops with a reason, collisions reported.

Core-level tests are fast; two co-simulation runs (each in a fresh subprocess,
through :func:`master.sweep.execute_run`) check that a collision and a planner
stop reach ``summary.json``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from crane_components.errors import ParameterError
from crane_components.geometry import Box
from crane_components.planner import REASON_TEXT, PlanReason
from crane_components.uss import ObstacleRecognizer, SensorConfig, UltrasonicArray
from master.summary import TransportLayout, planner_reason, transport_summary
from master.sweep import RunPoint, RunTask, execute_run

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
    task = RunTask(
        point=RunPoint(0, "run", {}, params),
        run_dir=str(tmp_path / "run"),
        timeout_s=240.0,
        settle_after_s=0.5,
        interval=0.02,
        keep=True,
    )
    row = execute_run(task)
    assert row["status"] == "ok", row["error"]
    return json.loads((tmp_path / "run" / "summary.json").read_text())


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
