"""The controller's keep-in option (issue 13): the load stays inside the workspace.

The cause of the excursions, checked against an independent model: the hoist's
position servo with speed feed-forward lags its trapezoid by ``T_z`` times the
reference acceleration (error dynamics ``T e'' + e' + K k e = T a_r``), so a
hoist that stops at the goal height overshoots it; integrated here with scipy
on the continuous loop, it predicts the overshoot of the controller + plant
cores. ``hoist_lag_ff`` adds ``T_z a_r / K_z`` and removes it; ``keep_in``
clamps the target NP off the walls so the swing does not carry the load out.
"""

from __future__ import annotations

import numpy as np
import pytest
from crane_cosim.crane_components.controller import (
    AntiSwayController,
    ControllerConfig,
    TrapezoidalReference,
    keep_in_box,
)
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.plant import CranePlant
from crane_cosim.fmus.anti_sway_controller import EXTENSION_PARAMETERS
from crane_cosim.fmus.anti_sway_controller import AntiSwayController as Fmu
from scipy.integrate import solve_ivp

WS = (1.2, 0.75, 0.35)
TOP = WS[2] - P.load_height  # highest load position [m] (its top on the workspace top)


def _run(config: ControllerConfig, target, t_end: float) -> dict[str, float]:
    """Largest excursions of the load beyond the top and the y = 0.75 m wall [m]."""
    plant, ctl, h = CranePlant(), AntiSwayController(config=config), 1e-3
    z_over = y_over = -np.inf
    for k in range(round(t_end / h)):
        plant.step(h, *ctl.step(target(k * h), plant.outputs()))
        o = plant.outputs()
        z_over = max(z_over, o.z_load - TOP)
        y_over = max(y_over, o.y_load + P.load_radius - WS[1])
    return {"z": z_over, "y": y_over}


def _linear_hoist_overshoot(z_goal: float, lag_ff: bool) -> float:
    """Overshoot of the continuous linear hoist loop over z_goal (scipy) [m]."""
    K, T = P.K_z, P.T_z
    kp = 1.0 / (4.0 * K * T)  # the controller's default gain
    ref = TrapezoidalReference(ControllerConfig().v_max_z, ControllerConfig().a_max_z, 1e-3)
    ref.set_target(z_goal)
    t3 = ref.remaining_time
    V, A = ref.v_max, ref.a_max
    t1 = min(V / A, np.sqrt(z_goal / A))
    vp = A * t1

    def a_r(t: float) -> float:
        return A if t < t1 else (-A if t3 - t1 <= t < t3 else 0.0)

    def v_r(t: float) -> float:
        return min(A * t, vp, max(A * (t3 - t), 0.0))

    def z_r(t: float) -> float:
        return ref._eval(t)

    def rhs(t: float, s: np.ndarray) -> list[float]:
        z, v = s
        u = v_r(t) / K + kp * (z_r(t) - z) + (T * a_r(t) / K if lag_ff else 0.0)
        return [v, (K * u - v) / T]

    sol = solve_ivp(rhs, (0.0, t3 + 2.0), [0.0, 0.0], max_step=1e-3, rtol=1e-9, atol=1e-12)
    return float(sol.y[0].max() - z_goal)


def test_the_lagging_hoist_servo_overshoots_as_the_linear_loop_predicts() -> None:
    up = lambda t: (P.x0, P.y0, TOP)  # noqa: E731  hoist straight to the top
    paper = _run(ControllerConfig(), up, 8.0)
    predicted = _linear_hoist_overshoot(TOP, lag_ff=False)
    assert predicted > 2e-3  # the load's top leaves the workspace by millimetres
    assert paper["z"] == pytest.approx(predicted, rel=0.05)
    # with the lag inverted the linear loop and the cores stay on the trapezoid
    assert _linear_hoist_overshoot(TOP, lag_ff=True) < 1e-6
    fixed = _run(ControllerConfig(hoist_lag_ff=True), up, 8.0)
    assert fixed["z"] < 1e-6


def test_keep_in_moves_the_target_off_the_walls_by_the_margin() -> None:
    # NP on the y wall limit (edge exactly at y = 0.75 m) and on the top, reached in
    # one 0.1 m planner step, as the paper planner sets them near the goal
    on_wall = WS[1] - P.load_radius

    def target(t: float) -> tuple[float, float, float]:
        return (0.35, on_wall - 0.1 * (t < 8.0), TOP)

    paper = _run(ControllerConfig(), target, 14.0)
    assert paper["y"] > 1e-3 and paper["z"] > 1e-3  # both excursions, as in the paper runs
    margin = 0.004
    box = keep_in_box(*WS, P.load_radius, P.load_height, wall_margin=margin, top_margin=0.001)
    kept = _run(ControllerConfig(keep_in=box, hoist_lag_ff=True), target, 14.0)
    # the top: the lag inverted and 1 mm below it; the wall: the whole motion
    # shifted off it by the margin (an excursion past the target larger than the
    # margin still leaves the workspace: docs/results.md, "Controller: swing control
    # beyond the paper")
    assert -0.001 - 1e-4 < kept["z"] < 0.0
    assert kept["y"] == pytest.approx(paper["y"] - margin, abs=5e-4)


def test_keep_in_box() -> None:
    box = keep_in_box(1.2, 0.75, 0.35, 0.05, 0.03, wall_margin=0.004, top_margin=0.001)
    assert box == pytest.approx((0.054, 1.146, 0.054, 0.696, 0.0, 0.319))
    # a side narrower than the load and its margins collapses to its middle
    assert keep_in_box(0.1, 0.75, 0.35, 0.05, 0.03, 0.004, 0.001)[:2] == (0.05, 0.05)
    with pytest.raises(ParameterError, match="wall_margin"):
        keep_in_box(1.2, 0.75, 0.35, 0.05, 0.03, -0.01, 0.001)
    with pytest.raises(ParameterError, match="keep_in"):
        ControllerConfig(keep_in=(0.0, 1.0, 0.5, 0.4, 0.0, 0.3))
    with pytest.raises(ParameterError, match="keep_in"):
        ControllerConfig(keep_in=(0.0, 1.0))  # type: ignore[arg-type]


def test_keep_in_is_off_by_default_and_beyond_the_paper_contract() -> None:
    starts = {v.name: v.start for v in Fmu.VARIABLES}
    assert starts["keep_in"] is False
    names = ("keep_in", "wall_margin", "top_margin", "x_size", "y_size", "z_size")
    assert set(names) <= set(EXTENSION_PARAMETERS)
    assert ControllerConfig().keep_in is None and ControllerConfig().hoist_lag_ff is False
