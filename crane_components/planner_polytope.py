"""Obstacle geometry of the Srinivas planner and its steps inside the free polytope.

A mixin of :class:`crane_components.planner.SrinivasPlanner`: the gaps and
separation directions of the load to the recognised columns, the point O, and
the steps taken in the free polytope (clipping, escape, sliding, hand-over). The free
polytope around the load is the intersection of the half-spaces that keep it
``margin`` from every recognised column and inside the reachable box; the
sliding step, the local-minimum escape, the re-plan test and the continuous
mode's hand-over are taken in it (``docs/model/planner.md``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .grid import HeightGrid
from .plan_types import PlanReason, PlanStatus, PlanStep
from .srinivas import load_clearance, load_gaps

__all__ = ["PolytopeSteps"]

_EZ = np.array([0.0, 0.0, 1.0])


class PolytopeSteps:
    """Polytope geometry of :class:`~crane_components.planner.SrinivasPlanner`."""

    config: Any
    margin: float
    goal: np.ndarray
    lower_bound: np.ndarray
    upper_bound: np.ndarray
    params: Any
    _unknown_h: float | None
    _half_h: np.ndarray
    _col_cache: Any

    # ------------------------------------------------------------------ geometry
    def _obstacles(
        self, T: np.ndarray, grid: HeightGrid
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Gaps [m] and separation normals of the load to every obstacle column, and O."""
        lo, hi = self._columns(grid)
        if lo.shape[0] == 0:
            return np.zeros(0), np.zeros((0, 3)), None
        gap, n = load_clearance(T, lo, hi, self.params.load_radius, self.params.load_height)
        c = T + self._half_h
        q = np.clip(c, lo, hi)
        d2 = np.einsum("ij,ij->i", q - c, q - c)
        return gap, n, q[int(np.argmin(d2))].copy()

    def _columns(self, grid: HeightGrid) -> tuple[np.ndarray, np.ndarray]:
        """``grid.occupied_columns``, kept while the grid's cells are unchanged."""
        key = (grid.state.tobytes(), grid.height.tobytes(), grid.cell, grid.workspace)
        hit = self._col_cache
        if hit is not None and hit[0] == key:
            return hit[1]
        cols = grid.occupied_columns(self._unknown_h)
        self._col_cache = (key, cols)
        return cols

    def _contact_gap(self, T: np.ndarray, grid: HeightGrid) -> float:
        """Smallest gap of the load column at T to the (planning) grid's columns [m]."""
        lo, hi = self._columns(self._effective(grid))
        if lo.shape[0] == 0:
            return math.inf
        return float(load_gaps(T, lo, hi, self.params.load_radius, self.params.load_height).min())

    def clearance(self, T: np.ndarray, grid: HeightGrid) -> tuple[float, np.ndarray | None]:
        """Clearance of the load at T to the recognised obstacles, and the point O.

        Parameters
        ----------
        T : ndarray, shape (3,)
            Load position [m].
        grid : HeightGrid
            Recognised obstacles.

        Returns
        -------
        clearance : float
            Smallest gap between the load column and an obstacle column [m]
            (``inf`` if none).
        O : ndarray, shape (3,), or None
            Nearest obstacle point to the load's centre [m] (None if none).
        """
        T = self._vec("T", T)
        self._check_grid(grid)
        gap, _, obs = self._obstacles(T, self._effective(grid))
        return (float(gap.min()) if gap.size else math.inf), obs

    def _clip_step(self, T: np.ndarray, target: np.ndarray, r: float) -> np.ndarray:
        """Clip ``target`` into the reachable box, never further than r from T."""
        p = np.clip(target, self.lower_bound, self.upper_bound)
        s = p - T
        n = math.sqrt(float(s @ s))
        if n > r:
            p = T + s * (r / n)
        return p

    @staticmethod
    def _perpendiculars(to_goal: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """Escape directions perpendicular to the goal direction, in order of preference."""
        n = math.sqrt(float(to_goal @ to_goal))
        g = to_goal / n if n > 0.0 else np.array([1.0, 0.0, 0.0])
        over = _EZ - (_EZ @ g) * g
        left = np.cross(_EZ, g)
        if float(left @ left) < 1e-18:  # goal straight above or below: use +x
            left = np.array([1.0, 0.0, 0.0]) - g[0] * g
        out = []
        for name, v in (("over", over), ("left", left), ("right", -left), ("under", -over)):
            nv = math.sqrt(float(v @ v))
            if nv > 1e-9:
                out.append((name, v / nv))
        return out

    def _escape(self, T: np.ndarray, to_goal: np.ndarray, r: float) -> tuple[np.ndarray, str]:
        """Deterministic perpendicular step of length <= r out of a local minimum."""
        best: tuple[np.ndarray, str, float] | None = None
        for name, v in self._perpendiculars(to_goal):
            p = self._clip_step(T, T + r * v, r)
            length = float(np.linalg.norm(p - T))
            if length >= 0.5 * r:
                return p, name
            if best is None or length > best[2]:
                best = (p, name, length)
        assert best is not None
        return best[0], best[1]

    # -------------------------------------------------------------- sliding mode
    def _constraints(
        self, T: np.ndarray, gap: np.ndarray, normal: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Half-spaces ``s . n_j >= -slack_j`` on the step s (obstacles and walls).

        For an obstacle ``slack = gap - margin`` (relaxed to 0 when negative: do
        not come closer); for a wall of the reachable box, the distance to it.
        """
        slack_o = np.maximum(gap - self.margin, 0.0)
        eye = np.eye(3)
        n_w = np.vstack([eye, -eye])
        slack_w = np.concatenate([T - self.lower_bound, self.upper_bound - T])
        return np.vstack([normal, n_w]), np.concatenate([slack_o, np.maximum(slack_w, 0.0)])

    @staticmethod
    def _max_length(u: np.ndarray, normals: np.ndarray, slack: np.ndarray) -> float:
        """Largest t with ``t u`` inside all the half-spaces."""
        rate = normals @ u
        inward = rate < -1e-12
        if not np.any(inward):
            return math.inf
        return float(np.min(slack[inward] / -rate[inward]))

    def _project(self, v: np.ndarray, normals: np.ndarray, slack: np.ndarray) -> np.ndarray:
        """Remove from v its components into the nearly active half-spaces (sliding)."""
        active = slack <= self.config.arrive_tol
        a_n = normals[active]
        w = v.copy()
        for _ in range(6):
            rate = a_n @ w
            k = int(np.argmin(rate)) if rate.size else -1
            if k < 0 or rate[k] >= -1e-12:
                return w
            w = w - rate[k] * a_n[k]
        return w if np.all(a_n @ w >= -1e-12) else np.zeros(3)

    def _slide(
        self,
        T: np.ndarray,
        d: np.ndarray,
        to_goal: np.ndarray,
        gap: np.ndarray,
        normal: np.ndarray,
        goal: np.ndarray | None = None,
    ) -> tuple[np.ndarray, str] | None:
        """Step inside the free polytope along the projected Srinivas direction."""
        cfg = self.config
        normals, slack = self._constraints(T, gap, normal)
        dist_goal = math.sqrt(float(to_goal @ to_goal))
        if dist_goal <= cfg.r_fc_max and self._max_length(to_goal, normals, slack) >= 1.0:
            return (self.goal if goal is None else goal).copy(), "slide: goal in the free polytope"
        cands = [("Srinivas direction", d)] + [
            (f"local-minimum escape {name}", v) for name, v in self._perpendiculars(to_goal)
        ]
        for k, (name, v) in enumerate(cands):
            w = self._project(v, normals, slack)
            nw = math.sqrt(float(w @ w))
            if nw < cfg.d_tol:
                continue
            u = w / nw
            if k > 0 and float(u @ v) < 0.5:  # an escape bent by more than 60 deg
                continue
            t = min(cfg.r_fc_max, self._max_length(u, normals, slack))
            if t >= cfg.min_step:
                return T + t * u, f"slide along the obstacle ({name})"
        return None

    def _plan_ahead(self, P: np.ndarray, cur: PlanStep, grid: HeightGrid) -> PlanStep | None:
        """Continuous mode: the next NP planned from the current NP, if the hand-over is safe.

        Accepted when the current NP and the new one both lie inside the free
        polytope around the rest position P with ``continuous_margin`` to spare
        (then the whole triangle P, NP, NP' does: the polytope is convex), and
        the path does not turn back on itself (angle <= 90 deg).
        """
        cfg = self.config
        if float(np.linalg.norm(cur.np - self.goal)) < 1e-12:
            return None  # the last step: stop at the goal
        key = (cur.np.tobytes(), grid.state.tobytes(), grid.height.tobytes())
        if getattr(self, "_ahead_rejected", None) == key:
            return None
        saved_cost, saved_look = self._cost, self._look
        step = self.next_position(cur.np, grid)
        if step.status != PlanStatus.MOVING or step.code == int(PlanReason.HOLDING):
            self._cost, self._look = saved_cost, saved_look
            self._ahead_rejected = key
            return None
        a = cur.np - P
        b = step.np - cur.np
        ok = float(np.linalg.norm(b)) >= cfg.min_step and float(a @ b) >= 0.0
        if ok:
            gap, normal, _ = self._obstacles(P, grid)
            normals, slack = self._constraints(P, gap, normal)
            slack = slack - cfg.continuous_margin
            n_obs = gap.size
            slack[n_obs:] += cfg.continuous_margin  # the walls need no corner allowance
            for s_ in (a, step.np - P):
                if np.any(normals @ s_ < -slack - 1e-12):
                    ok = False
        if not ok:
            self._cost, self._look = saved_cost, saved_look
            self._ahead_rejected = key
            return None
        step = PlanStep(
            step.np,
            step.status,
            step.r_fc,
            step.obstacle,
            step.reason + " [planned ahead while moving]",
            int(PlanReason.CONTINUOUS) if step.code == 0 else step.code,
        )
        return self._commit(step, cur.np)

    def _must_replan(self, T: np.ndarray, cur: PlanStep, grid: HeightGrid) -> bool:
        """A new obstacle has been recognised that intrudes on the rest of the segment."""
        if not self.config.replan_on_new_obstacle:
            return False
        if (
            self._grid_state is not None
            and np.array_equal(self._grid_state, grid.state)
            and np.array_equal(self._grid_height, grid.height)
        ):
            return False
        self._grid_state = grid.state.copy()
        self._grid_height = grid.height.copy()
        s = cur.np - T
        rest = math.sqrt(float(s @ s))
        if rest <= self.config.tracking_margin:
            return False
        # the rest of the segment must stay inside the new free polytope (which
        # contains the free sphere), up to the tracking allowance
        gap, normal, _ = self._obstacles(T, grid)
        normals, slack = self._constraints(T, gap, normal)
        allowed = self._max_length(s / rest, normals, slack)
        return allowed + self.config.tracking_margin < rest
