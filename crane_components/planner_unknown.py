"""The guarded unknown policy of the Srinivas planner (``PlannerConfig.unknown_policy = 1``).

A mixin of :class:`crane_components.planner.SrinivasPlanner`: the planning
grid in which each unseen cell is a column as tall as could hide there, and
the STUCK reason that names the unseen cells bounding the way on
(``docs/model/planner.md``, "Guarded unknown").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from .plan_types import PlanReason
from .srinivas import load_clearance

__all__ = ["GuardedUnknown"]


class GuardedUnknown:
    """Guarded-unknown part of :class:`~crane_components.planner.SrinivasPlanner`."""

    config: Any
    params: Any
    margin: float
    workspace: Any
    _start: np.ndarray | None
    _eff_cache: Any
    _last_eff: HeightGrid | None

    @property
    def start(self) -> np.ndarray | None:
        """Centre of the start zone (X-Y) [m]; None until known."""
        return None if self._start is None else self._start.copy()

    def planning_grid(self, grid: HeightGrid) -> HeightGrid:
        """The grid the planner plans on (the recognised one under the paper's policy).

        Guarded policy (``unknown_policy = 1``): a copy without unknown cells.
        Each unknown cell becomes an obstacle column of height
        ``u = min(bound, Z)`` (Z the workspace height), at most
        ``start_zone_height`` in the start zone, and free in the load's pad
        (docs/model/planner.md, "Guarded unknown"); ``u <= 0`` is free.

        Parameters
        ----------
        grid : HeightGrid
            Recognised obstacles, with the sensor's ``bound`` per cell.

        Returns
        -------
        HeightGrid
            The same object (paper policy) or a cached derived grid.
        """
        self._check_grid(grid)
        return self._effective(grid)

    def _effective(self, grid: HeightGrid) -> HeightGrid:
        cfg = self.config
        if cfg.unknown_policy == 0 or getattr(grid, "_planning", False):
            return grid
        st = None if self._start is None else self._start.tobytes()
        key = (grid.state.tobytes(), grid.height.tobytes(), grid.bound.tobytes(), st)
        if self._eff_cache is not None and self._eff_cache[0] == key:
            return self._eff_cache[1]
        nx, ny = grid.nx, grid.ny
        u = np.minimum(grid.bound, self.workspace.z_size)
        zone = np.zeros((nx, ny), dtype=bool)
        pad = np.zeros((nx, ny), dtype=bool)
        if self._start is not None:
            lo = grid._lo[:, :2].reshape(nx, ny, 2)
            hi = grid._hi_xy.reshape(nx, ny, 2)
            s = self._start
            centre = np.linalg.norm(0.5 * (lo + hi) - s, axis=-1)
            nearest = np.linalg.norm(np.clip(s, lo, hi) - s, axis=-1)
            zone = centre <= cfg.start_zone + 1e-12
            pad = nearest <= self.params.load_radius + self.margin + 1e-12
            u = np.where(zone, np.minimum(u, cfg.start_zone_height), u)
            u = np.where(pad, 0.0, u)
        unk = grid.state == UNKNOWN
        col = unk & (u > 0.0)
        eff = grid.copy()
        eff.state[unk] = FREE
        eff.state[col] = OCCUPIED
        eff.height[col] = u[col]
        eff._planning = True  # type: ignore[attr-defined]
        eff._unseen = col  # type: ignore[attr-defined]
        # the coarse search's guide: never-seen cells outside the start zone may be
        # seen later, so the search takes them to be free (the step still guards them)
        guide = eff.copy()
        open_ = col & ~np.isfinite(grid.bound) & ~zone
        guide.state[open_] = FREE
        guide.height[open_] = 0.0
        eff._guide = guide  # type: ignore[attr-defined]
        self._eff_cache = (key, eff)
        return eff

    def _unseen_near(self, T: np.ndarray, grid: HeightGrid) -> str | None:
        """If unseen-cell columns bound the load's way on: a description, else None."""
        mask = getattr(grid, "_unseen", None)
        if mask is None or not np.any(mask):
            return None
        m = mask.ravel()
        lo = grid._lo[m]
        hi = np.column_stack([grid._hi_xy[m], grid.height.ravel()[m]])
        gap, _ = load_clearance(T, lo, hi, self.params.load_radius, self.params.load_height)
        k = int(np.argmin(gap))
        if gap[k] > self.margin + self.config.r_fc_max + grid.cell:
            return None
        return (
            f"unseen cell at ({lo[k, 0]:.2f}, {lo[k, 1]:.2f}) m taken as a column "
            f"{hi[k, 2]:.3f} m tall, {gap[k]:.3f} m from the load"
        )

    def _stuck_code(self, T: np.ndarray, code: int, reason: str) -> tuple[int, str]:
        grid = self._last_eff
        why = None if grid is None else self._unseen_near(T, grid)
        if why is None:
            return code, reason
        return int(PlanReason.UNSEEN), f"{reason}; {why} (guarded unknown)"
