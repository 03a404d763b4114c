"""The paper's transport experiment (§5) end to end, through ``crane-cosim run``.

Builds the FMUs into ``fmus/build`` (where the committed scenarios point) with
``crane-cosim build`` (the session's ``built_fmus``), then runs the three paper
variants (2-DOF Case 2, feed-forward, 2-DOF Case 1) in fresh subprocesses (a
rebuilt pythonfmu FMU must not be loaded into a process that already ran the old
one) and checks the claims of §5 on their
``summary.json``: all reach the goal without touching an obstacle, and the 2-DOF
controller swings less than the feed-forward one. About 40-60 s on two cores
(Case 1 simulates 75 s). The first tests check, on the
planner core alone, the two rules of the on-line loop the experiment relies on
(docs/results.md): arrival judged on the load's rest position, and the re-plan
test on the free polytope.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.planner import (
    PlannerConfig,
    PlanStatus,
    SrinivasPlanner,
    grid_from_boxes,
)
from crane_cosim.master.errors import EXIT_NO_SUCCESS

ROOT = Path(__file__).resolve().parents[1]
CLI = Path(sys.executable).with_name("crane-cosim")
VARIANTS = ("paper_2dof_case2", "paper_feedforward", "paper_2dof_case1")


def _cli(*args: str) -> list[str]:
    if CLI.exists():
        return [str(CLI), *args]
    return [sys.executable, "-m", "crane_cosim.app.cli", *args]


S = np.array([0.05, 0.10, 0.0])
G = np.array([1.05, 0.65, 0.32])


def test_arrival_is_judged_on_the_rest_position_and_the_plan_made_from_it() -> None:
    grid = grid_from_boxes([])
    p = SrinivasPlanner(G)
    s1 = p.update(S, 0.0, grid)
    swing = np.array([0.02, -0.01, 0.0])  # the load 22 mm off its rest position
    # judged on the swinging load, the load has not arrived ...
    q = SrinivasPlanner(G)
    first = q.update(S, 0.0, grid)
    assert q.update(first.np + swing, 0.0, grid) is first
    # ... judged on its rest position (1 mm off NP, crane at rest) it has
    rest = s1.np + np.array([0.001, 0.0, 0.0])
    s2 = p.update(s1.np + swing, 0.0, grid, rest=rest)
    assert p.steps == 2 and s2 is not s1
    # and the next NP is planned from the rest position: 0.1 m toward the goal
    u = (G - rest) / np.linalg.norm(G - rest)
    np.testing.assert_allclose(s2.np, rest + 0.1 * u, atol=1e-12)
    # still moving (trolley speed above settle_speed): no arrival
    assert p.update(s2.np + swing, 0.05, grid, rest=s2.np) is s2


def test_a_swinging_load_that_touches_a_recognised_obstacle_stops_the_planner() -> None:
    box = Box(0.5, 0.6, 0.3, 0.4, 0.2)
    grid = grid_from_boxes([box])
    p = SrinivasPlanner(G)
    rest = np.array([0.40, 0.35, 0.1])  # 0.05 m of air between load and box
    inside = np.array([0.47, 0.35, 0.1])  # the swinging load's edge 2 cm into the box
    s = p.update(inside, 0.0, grid, rest=rest)
    assert s.status == PlanStatus.TOO_CLOSE
    np.testing.assert_array_equal(s.np, rest)


def test_a_polytope_step_is_not_replanned_for_an_obstacle_off_its_segment() -> None:
    # A wall beside the path: the free sphere is small (< slide_below = r_fc_max), so
    # the step goes to the polytope boundary, farther than r_fc.
    wall = Box(0.3, 0.9, 0.0, 0.10, 0.35)
    T = np.array([0.4, 0.21, 0.1])  # 0.06 m gap: r_fc = 0.06 - 0.0427 m
    grid = grid_from_boxes([wall])
    p = SrinivasPlanner(G, config=PlannerConfig(slide_below=0.1))
    s1 = p.update(T, 0.0, grid)
    assert s1.status == PlanStatus.MOVING
    assert np.linalg.norm(s1.np - T) > s1.r_fc + 0.02
    # a new obstacle far from the segment changes the grid but does not intrude
    grid2 = grid_from_boxes([wall, Box(1.0, 1.1, 0.0, 0.1, 0.1)])
    mid = T + 0.3 * (s1.np - T)
    assert p.update(mid, 0.1, grid2) is s1
    # one right on the rest of the segment does
    ahead = s1.np + 0.02 * (s1.np - T) / np.linalg.norm(s1.np - T)
    block = Box(ahead[0] - 0.02, ahead[0] + 0.02, ahead[1] - 0.02, ahead[1] + 0.02, 0.35)
    s2 = p.update(mid, 0.1, grid_from_boxes([wall, block]))
    assert s2 is not s1 and p.steps == 2


@pytest.fixture(scope="module")
def summaries(tmp_path_factory: pytest.TempPathFactory, built_fmus: Path) -> dict[str, dict]:
    # built_fmus: ``crane-cosim build`` into fmus/build, its exit code and the four
    # archives checked, once per test run (tests/conftest.py)
    out = tmp_path_factory.mktemp("paper")
    procs = {
        v: subprocess.Popen(
            _cli("run", f"scenarios/{v}", "--out", str(out / v), "--quiet", "--no-plots"),
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for v in VARIANTS
    }
    result = {}
    for v, p in procs.items():
        stdout, stderr = p.communicate(timeout=600)
        # every paper run arrives, and its load leaves the workspace a little (the
        # goal's top is on the workspace top, the route runs along the y = 0.75 m
        # wall): completed without success, exit code 3 (docs/results.md)
        assert p.returncode == EXIT_NO_SUCCESS, f"{v}: {stdout}\n{stderr}"
        assert stdout.strip().splitlines()[-1].startswith("outcome: out of bounds: "), stdout
        result[v] = json.loads((out / v / "summary.json").read_text())
        result[v]["results_sha256"] = hashlib.sha256((out / v / "results.csv").read_bytes())
        result[v]["results_sha256"] = result[v]["results_sha256"].hexdigest()
    return result


#: sha256 of each paper scenario's results.csv as run by main on 2026-12-17
#: (commit 9f20f90, before issue 13): the paper modes must keep their trajectories
#: byte for byte (issues 13 and 14). Change only with a deliberate change of the
#: paper behaviour, and say so in docs/results.md.
PAPER_RESULTS_SHA256_MAIN_9F20F90 = {
    "paper_2dof_case2": "42be4c5d960006ba2365c65c08f5d16090613bb8f730b16e42f99beb75c197f8",
    "paper_feedforward": "dc441a57a6c2ea3910550a7b8288f5d9b217274ba7cece34fab46b34cc4bfdae",
    "paper_2dof_case1": "c282d22515f1051e155b2697aa78c62759ff5f2d4f8d61c75d9b3f02ed898938",
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_paper_results_csv_is_byte_identical_to_main(
    summaries: dict[str, dict], variant: str
) -> None:
    assert summaries[variant]["results_sha256"] == PAPER_RESULTS_SHA256_MAIN_9F20F90[variant]


@pytest.mark.parametrize("variant", VARIANTS)
def test_paper_runs_report_their_outcome_honestly(summaries: dict[str, dict], variant: str) -> None:
    s = summaries[variant]
    assert s["reached_goal"] and s["reached_goal_strict"] and s["collisions"] == 0
    # strict arrival (at rest) comes after the latched one; the rope angle is at
    # least the larger per-axis angle
    assert s["transport_time_strict_s"] > s["transport_time_s"]
    assert s["max_rope_angle_deg"] >= s["max_swing_deg"]
    assert s["bound_violations"] >= 1 and s["bound_violation_max_depth_m"] > 0.0
    assert s["success"] is False and s["outcome"] == "out of bounds"


@pytest.mark.parametrize("variant", VARIANTS)
def test_reaches_the_goal_without_collision(summaries: dict[str, dict], variant: str) -> None:
    s = summaries[variant]
    assert s["ended"] == "completed"
    assert s["planner_status"] == "reached"
    assert s["reached_goal"] is True
    assert s["collisions"] == 0 and s["collision_events"] == []
    assert s["min_clearance_mm"] > 0.0
    # the load comes to rest at the goal (its rest position within the 5 mm tolerance)
    assert s["final_rest_error_mm"] < 5.0
    assert 0.0 < s["transport_time_s"] < s["sim_time_s"]


def test_two_dof_swings_less_than_feed_forward(summaries: dict[str, dict]) -> None:
    two, ff = summaries["paper_2dof_case2"], summaries["paper_feedforward"]
    assert two["max_swing_deg"] < ff["max_swing_deg"]
    for axis in ("x", "y"):
        assert two[f"max_swing_{axis}_deg"] < ff[f"max_swing_{axis}_deg"]
        assert two[f"residual_swing_{axis}_deg"] < ff[f"residual_swing_{axis}_deg"]
