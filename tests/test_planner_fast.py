"""The planner's shortcuts against the full computations they stand for."""

from __future__ import annotations

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.grid import OCCUPIED, UNKNOWN
from crane_cosim.crane_components.planner import (
    PlannerConfig,
    SrinivasPlanner,
    grid_from_boxes,
    load_clearance,
)
from crane_cosim.crane_components.srinivas import load_gaps


def _grid(rng: np.random.Generator):
    boxes = []
    for _ in range(int(rng.integers(0, 5))):
        x0, y0 = rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.6)
        boxes.append(Box(x0, x0 + 0.15, y0, y0 + 0.1, float(rng.uniform(0.02, 0.3))))
    g = grid_from_boxes(boxes)
    g.state[rng.random(g.state.shape) < 0.1] = UNKNOWN
    return g


@pytest.mark.parametrize("seed", range(5))
def test_load_gaps_are_the_gaps_of_load_clearance(seed):
    rng = np.random.default_rng(seed)
    g = _grid(rng)
    lo, hi = g.occupied_columns(0.35)
    for _ in range(20):
        T = np.array([rng.uniform(0, 1.2), rng.uniform(0, 0.75), rng.uniform(0, 0.3)])
        gap, _ = load_clearance(T, lo, hi, 0.03, 0.03)
        assert load_gaps(T, lo, hi, 0.03, 0.03).tobytes() == gap.tobytes()


@pytest.mark.parametrize("policy", [0, 1])
def test_contact_gap_is_the_clearance_and_follows_grid_edits(policy):
    rng = np.random.default_rng(7 + policy)
    cfg = PlannerConfig(unknown_policy=policy, unknown_as_obstacle=False)
    pl = SrinivasPlanner(np.array([1.05, 0.65, 0.32]), config=cfg)
    g = _grid(rng)
    pl.update(np.array([0.15, 0.1, 0.25]), 0.0, g, np.array([0.15, 0.1, 0.25]))
    for k in range(30):
        if k % 5 == 0:  # edit the grid in place: the cached columns must follow
            i, j = rng.integers(0, g.nx), rng.integers(0, g.ny)
            g.state[i, j] = OCCUPIED
            g.height[i, j] = float(rng.uniform(0.05, 0.3))
        T = np.array([rng.uniform(0, 1.2), rng.uniform(0, 0.75), rng.uniform(0, 0.3)])
        eff = pl.planning_grid(g)
        full, _ = pl.clearance(T, g)
        assert pl._contact_gap(T, eff) == full
        lo, hi = eff.occupied_columns(pl._unknown_h)
        c_lo, c_hi = pl._columns(eff)
        assert np.array_equal(c_lo, lo) and np.array_equal(c_hi, hi)
