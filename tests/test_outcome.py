"""The outcome rules of issue 13 on crafted trajectories (master.outcome, master.summary).

Synthetic ``results.csv`` columns, built here from analytic signals: a collision
before the arrival is no success; the depth of a workspace-bound violation is
the analytic overshoot; the strict arrival time is where the crafted signal
comes to rest; the rope angle equals the angle of the rope vector of the plant.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.plant import CranePlant

from crane_cosim.app.cli import outcome_line
from crane_cosim.app.outcome import (
    BOUND_TOL,
    REST_SPEED,
    bound_violations,
    held_to_end,
    rope_angle,
    transport_outcome,
)
from crane_cosim.app.summary import TransportLayout, transport_summary

GOAL = (1.0, 0.6, 0.2)
H = 1e-3  # sample period [s]


def _cols(t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray, **extra) -> dict:
    """Recorded columns of a load at (x, y, z) hanging still under the trolley."""
    zero = np.zeros_like(t)
    vx, vy = np.gradient(x, t), np.gradient(y, t)
    cols = {
        "time": t,
        "plant.x_load": x,
        "plant.y_load": y,
        "plant.z_load": z,
        "plant.x_t": x,
        "plant.y_t": y,
        "plant.vx_t": vx,
        "plant.vy_t": vy,
        "plant.alpha": zero,
        "plant.beta": zero,
    }
    cols.update(extra)
    return cols


def _approach(t_move: float, t_end: float, start: tuple[float, float, float]):
    """A straight cosine-blended move from ``start`` to GOAL in ``t_move`` s, then rest."""
    t = np.round(np.arange(0.0, t_end + H / 2, H), 9)
    s = np.where(t < t_move, 0.5 - 0.5 * np.cos(np.pi * t / t_move), 1.0)
    x, y, z = (a + (g - a) * s for a, g in zip(start, GOAL, strict=True))
    return t, x, y, z


def test_collision_then_arrival_is_not_a_success() -> None:
    t, x, y, z = _approach(6.0, 10.0, (0.2, 0.6, 0.2))
    box = Box(0.55, 0.65, 0.55, 0.65, 0.21)  # the straight line runs through it
    s = transport_summary(_cols(t, x, y, z), TransportLayout(GOAL, (box,)))
    assert s["reached_goal"] is True and s["reached_goal_strict"] is True
    assert s["collisions"] == 1
    assert s["success"] is False and s["outcome"] == "collision"
    assert "the load arrived" in s["outcome_reason"]
    # the same move without the box is a success
    s = transport_summary(_cols(t, x, y, z), TransportLayout(GOAL, ()))
    assert s["success"] is True and s["outcome"] == "reached"
    assert s["bound_violations"] == 0 and s["bound_violation_max_depth_m"] == 0.0


def test_violation_depth_is_the_analytic_overshoot() -> None:
    # the load swings across the y = 0.75 m wall: y + r - 0.75 = A sin(w t) - 0.001
    A, w, r = 0.004, 2 * np.pi / 1.2, 0.05
    t = np.round(np.arange(0.0, 6.0 + H / 2, H), 9)
    y = 0.75 - r - 0.001 + A * np.sin(w * t)
    x = np.full_like(t, 0.5)
    z = np.full_like(t, 0.2)
    ws = (1.2, 0.75, 0.35)
    events = bound_violations(t, x, y, z, r, 0.03, ws, merge_s=0.0)
    # one crossing per period, each A - 0.001 deep (sampled at the crest to 1e-9 m)
    assert len(events) == 5 and {e.side for e in events} == {"y_max"}
    for e in events:
        assert e.depth_m == pytest.approx(A - 0.001, abs=A * (w * H) ** 2)
        # starts where A sin(w t) = 0.001, to one sample
        phase = math.asin(0.001 / A) / w
        k = round((e.start_s - phase) / 1.2)
        assert e.start_s == pytest.approx(phase + 1.2 * k, abs=1.5 * H)
    # crossings closer than MERGE_S (2 s) are one excursion with the deepest depth
    merged = bound_violations(t, x, y, z, r, 0.03, ws)
    assert len(merged) == 1 and merged[0].depth_m == max(e.depth_m for e in events)
    # the load's top: z + h - Z, and the floor; depths within BOUND_TOL are none
    z2 = np.where(t > 3.0, 0.32 + 0.0059, 0.0)
    ev = bound_violations(t, x, np.full_like(t, 0.3), z2, r, 0.03, ws)
    assert [(e.side, round(e.depth_m, 12)) for e in ev] == [("z_max", 0.0059)]
    assert ev[0].start_s == pytest.approx(3.0 + H)
    flush = np.full_like(t, r)  # the load touching the x = 0 side, to rounding
    assert bound_violations(t, flush - BOUND_TOL / 2, x, z, r, 0.03, ws) == []
    assert len(bound_violations(t, flush - 2 * BOUND_TOL, x, z, r, 0.03, ws)) == 1


def test_out_of_bounds_outranks_the_arrival() -> None:
    t, x, y, z = _approach(5.0, 9.0, (0.5, 0.3, 0.2))
    ztop = np.where((t > 2.0) & (t < 3.0), 0.35 - 0.03 + 0.002, z)  # 2 mm above the top
    s = transport_summary(_cols(t, x, y, ztop), TransportLayout(GOAL, ()))
    assert s["reached_goal_strict"] and s["success"] is False
    assert s["outcome"] == "out of bounds"
    assert s["bound_violations"] == 1
    assert s["bound_violation_max_depth_m"] == pytest.approx(0.002, abs=1e-12)
    assert "2.0 mm above the workspace top" in s["outcome_reason"]
    assert outcome_line({"ended": "completed", **s}).startswith("outcome: out of bounds: 1 ")


def test_strict_arrival_waits_until_the_trolley_is_at_rest() -> None:
    # the rest position is within 5 mm of the goal from t1 on, the trolley creeps on
    # at a speed decaying as v0 exp(-(t - t1) / tau): below 1 mm/s from t1 + tau ln(v0 / 1 mm/s)
    t = np.round(np.arange(0.0, 20.0 + H / 2, H), 9)
    t1, v0, tau = 4.0, 0.004, 1.5
    creep = np.where(t >= t1, v0 * np.exp(-(t - t1) / tau), 0.05)
    x = np.where(t >= t1, GOAL[0] - 0.004 + v0 * tau * (1 - np.exp(-(t - t1) / tau)), 0.3)
    cols = _cols(t, x, np.full_like(t, GOAL[1]), np.full_like(t, GOAL[2]))
    cols["plant.vx_t"], cols["plant.vy_t"] = creep, np.zeros_like(t)
    cols["planner.status"] = np.where(t >= t1, 1.0, 0.0)
    s = transport_summary(cols, TransportLayout(GOAL, ()))
    t_rest = t1 + tau * math.log(v0 / REST_SPEED)
    assert s["transport_time_s"] == pytest.approx(t1)  # the latched rule
    assert s["transport_time_strict_s"] == pytest.approx(t_rest, abs=H)
    assert s["success"] is True
    # a trolley still creeping at the end: arrived by the latched rule only
    end = t <= t_rest - 1.0
    short = {k: v[end] for k, v in cols.items()}
    s = transport_summary(short, TransportLayout(GOAL, ()))
    assert s["reached_goal"] is True and s["reached_goal_strict"] is False
    assert s["outcome"] == "time limit" and "not at rest" in s["outcome_reason"]


def test_held_to_end() -> None:
    assert held_to_end(np.array([True, False, True, True])) == 2
    assert held_to_end(np.array([True, True])) == 0
    assert held_to_end(np.array([True, False])) is None
    assert held_to_end(np.array([], dtype=bool)) is None


def test_rope_angle_is_the_angle_of_the_plant_rope_from_vertical() -> None:
    # independent reference: the plant core's own load position under a held swing
    rng = np.random.default_rng(13)
    for a, b in rng.uniform(-0.6, 0.6, size=(20, 2)):
        plant = CranePlant()
        plant.reset(alpha=float(a), beta=float(b))
        o = plant.outputs()
        half = 0.5 * plant.params.load_height
        rope = np.array(
            [o.x_load - o.x_t, o.y_load - o.y_t, o.z_load + half - plant.params.suspension_height]
        )
        ref = math.acos(-rope[2] / np.linalg.norm(rope))
        assert rope_angle(a, b) == pytest.approx(ref, rel=1e-9)
    # one axis alone: the angle is that axis' angle; small angles keep their digits
    assert rope_angle(0.0, -0.03) == pytest.approx(0.03, rel=1e-14)
    assert rope_angle(1e-9, 0.0) == pytest.approx(1e-9, rel=1e-12)
    # both axes at 1.5 deg: 2.12 deg of rope, more than either axis shows
    both = math.degrees(float(rope_angle(math.radians(1.5), math.radians(1.5))))
    assert both == pytest.approx(math.degrees(math.acos(math.cos(math.radians(1.5)) ** 2)))
    assert both > 2.1


def test_rope_angle_figures_in_the_summary() -> None:
    t, x, y, z = _approach(5.0, 12.0, (0.5, 0.3, 0.2))
    al = be = 0.02 * np.sin(5.0 * t)  # a diagonal swing: sqrt(2) times either axis
    s = transport_summary(
        _cols(t, x, y, z, **{"plant.alpha": al, "plant.beta": be}), TransportLayout(GOAL, ())
    )
    theta = np.degrees(np.arccos(np.cos(al) * np.cos(be)))
    assert s["max_rope_angle_deg"] == pytest.approx(theta.max(), rel=1e-9)
    assert s["max_swing_deg"] == pytest.approx(math.degrees(0.02), rel=1e-6)
    assert s["max_rope_angle_deg"] == pytest.approx(math.sqrt(2) * s["max_swing_deg"], rel=1e-3)
    after = t >= s["transport_time_s"] + 2.0
    assert s["residual_rope_angle_deg"] == pytest.approx(theta[after].max(), rel=1e-9)


@pytest.mark.parametrize(
    ("status", "code", "reason", "outcome", "text"),
    [
        (2, 4, "stuck: no path to the goal on the known map (coarse search)", "stuck",
         "no path to the goal on the known map (coarse search)"),
        (2, 13, "stuck: time_limit exceeded before the goal was reached", "time limit",
         "stuck: time_limit exceeded before the goal was reached"),
        (3, 6, "stopped: the swinging load touches a recognised obstacle", "stuck",
         "stopped: the swinging load touches a recognised obstacle"),
        (0, 10, "moving: next position", "time limit",
         "the goal was not reached by the end of the run (t = 30.00 s)"),
    ],
)  # fmt: skip
def test_outcome_of_a_run_that_did_not_arrive(status, code, reason, outcome, text) -> None:
    got = transport_outcome(
        arrived_s=math.nan,
        latched_s=math.nan,
        end_s=30.0,
        collisions=[],
        violations=[],
        workspace=(1.2, 0.75, 0.35),
        planner_status=status,
        planner_reason_code=code,
        planner_reason=reason,
    )
    assert got == (outcome, text)
    line = outcome_line({"ended": "completed", "outcome": got[0], "outcome_reason": got[1]})
    assert line == f"outcome: {outcome}: {text}"


def test_outcome_line_of_runs_without_transport_figures() -> None:
    assert outcome_line({"ended": "completed"}) == "outcome: completed (no transport figures)"
    assert outcome_line({"ended": "error", "error_kind": "SlaveCrashError"}) == (
        "outcome: fault: SlaveCrashError"
    )


def test_the_workspace_is_read_from_the_planner_bindings() -> None:
    from crane_cosim.app.summary import layout_from_parameters

    paper = layout_from_parameters({}, {}, {})
    assert paper.workspace == (1.2, 0.75, 0.35)
    ws = layout_from_parameters({"y_size": 0.9}, {"x_size": 2.0, "z_size": 0.5}, {})
    assert ws.workspace == (2.0, 0.9, 0.5)
    # rated against it: a load 1 cm past y = 0.75 m is inside a 0.9 m wide workspace
    t, x, y, z = _approach(5.0, 9.0, (0.5, 0.3, 0.2))
    y = np.where((t > 2.0) & (t < 3.0), 0.71, y)
    assert transport_summary(_cols(t, x, y, z), paper)["bound_violations"] == 1
    assert transport_summary(_cols(t, x, y, z), ws)["bound_violations"] == 0
