"""The route mode's guard: the guard map and the clearance tests (issue 13).

:class:`GuardMixin` holds what :class:`~crane_cosim.crane_components.route_policy.RoutePlanner`
checks before the load may go anywhere: the guard map (the recognizer's
bound with the start-zone and shadow preconditions), the clearance of load
positions to its columns, the shapes of a way (straight and per-axis), the
cells that block a position or a way, and the distance from which the fan sees
what a load at a given height needs (approach D2, docs/route_mode.md). Kept
apart so that the policy module stays short.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import scipy.ndimage

from .occupancy import OccupancyRecognizer

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable

    from .route import Route
    from .route_config import RouteConfig

__all__ = ["GuardMixin"]


class GuardMixin:
    """Guard map and clearance tests of the route planner (module docstring).

    The host class sets ``config``, ``fine``, ``reach``, ``margin``, the lattice
    offsets ``_oi``, ``_oj``, the start-zone state (``_start``, ``_zone``,
    ``_pad``, ``_shadow_at``, ``_shadow``), the fan's geometry ``_geo``, the
    route ``_route`` and its ``_trim``.
    """

    config: RouteConfig
    fine: float
    reach: float
    margin: float
    _oi: np.ndarray
    _oj: np.ndarray
    _start: np.ndarray | None
    _zone: np.ndarray | None
    _pad: np.ndarray | None
    _shadow_at: int
    _shadow: np.ndarray
    _geo: tuple[float, float] | None
    _route: Route | None
    _trim: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]

    def guard_map(self, rec: OccupancyRecognizer) -> np.ndarray:
        """The recognizer's bound with the two preconditions applied [m].

        Start zone: as in the guarded policy. Shadow: unknown cells that no
        echo named, within ``shadow`` of a recognised column, count as free
        (module docstring).
        """
        b = rec.bound()
        sh = self.config.shadow
        if sh > 0.0:
            if self._shadow_at != rec.version:
                occ = rec.occupied
                k = round(sh / self.fine)
                ii, jj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
                disc = ii * ii + jj * jj <= k * k
                self._shadow = (
                    scipy.ndimage.binary_dilation(occ, structure=disc)
                    if np.any(occ)
                    else np.zeros(occ.shape, dtype=bool)
                )
                self._shadow_at = rec.version
            b = np.where(self._shadow & (rec.hits == 0) & (b > 0.0), 0.0, b)
        if self._start is not None:
            if self._zone is None:
                d = np.hypot(rec.xc[:, None] - self._start[0], rec.yc[None, :] - self._start[1])
                self._zone = d <= self.config.start_zone
                self._pad = d <= self.reach + self.fine
            b = np.where(self._zone, np.minimum(b, self.config.start_zone_height), b)
            b = np.where(self._pad & ~rec.occupied, 0.0, b)
        return b

    def clearance_ok(self, pts: np.ndarray, bound: np.ndarray, extra: float = 0.0) -> np.ndarray:
        """True per load position (rows of ``pts``, [m]) that keeps the margin (plus
        ``extra``) to every column of ``bound`` whose cell centre is within reach."""
        p = np.atleast_2d(pts)
        f = self.fine
        nx, ny = bound.shape
        bi = np.floor(p[:, 0] / f).astype(int)[:, None] + self._oi[None, :]
        bj = np.floor(p[:, 1] / f).astype(int)[:, None] + self._oj[None, :]
        inside = (bi >= 0) & (bi < nx) & (bj >= 0) & (bj < ny)
        bi = np.clip(bi, 0, nx - 1)
        bj = np.clip(bj, 0, ny - 1)
        dx = (bi + 0.5) * f - p[:, 0:1]
        dy = (bj + 0.5) * f - p[:, 1:2]
        near = inside & (dx * dx + dy * dy < (self.reach + extra) ** 2)
        hb = np.where(near, bound[bi, bj], 0.0)
        need = np.where(hb > 0.0, hb + self.margin + extra, -np.inf).max(axis=1)
        return p[:, 2] >= need - 1e-9

    def _way(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Load positions along both shapes of the way P -> Q (straight, per-axis)."""
        d = Q[:2] - P[:2]
        L = float(np.hypot(d[0], d[1]))
        n = max(2, math.ceil(L / self.fine) + 1)
        u = np.linspace(0.0, 1.0, n)
        dz = float(Q[2] - P[2])
        if dz > 0.0:  # the hoist lags: no faster than climb_ratio x the trolley, nor the line
            frac = np.minimum(u, u * L * self.config.climb_ratio / dz)
        else:  # lowering: at the lower height at once
            frac = np.where(u > 0.0, 1.0, 0.0)
        z = P[2] + dz * np.minimum(frac, 1.0)
        straight = np.column_stack([P[0] + u * d[0], P[1] + u * d[1], z])
        # per-axis trapezoids from rest (equal limits): diagonal first, then one axis
        m = min(abs(d[0]), abs(d[1]))
        corner = P[:2] + m * np.sign(d)
        s1 = math.sqrt(2.0) * m
        tot = s1 + abs(abs(d[0]) - abs(d[1]))
        if tot <= 0.0 or m <= 0.0:
            return straight
        s = u * tot
        a = np.minimum(s / s1, 1.0)
        b = np.maximum(s - s1, 0.0) / max(tot - s1, 1e-12)
        xy = P[:2] + a[:, None] * (corner - P[:2]) + b[:, None] * (Q[:2] - corner)
        return np.vstack([straight, np.column_stack([xy, z])])

    def blocking_cells(self, pt: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """Centres (x, y) [m] of the cells within reach of the load at ``pt`` whose
        bound leaves less than the margin below it, shape (n, 2)."""
        f = self.fine
        nx, ny = bound.shape
        bi = math.floor(pt[0] / f) + self._oi
        bj = math.floor(pt[1] / f) + self._oj
        ok = (bi >= 0) & (bi < nx) & (bj >= 0) & (bj < ny)
        bi, bj = bi[ok], bj[ok]
        cx, cy = (bi + 0.5) * f, (bj + 0.5) * f
        near = (cx - pt[0]) ** 2 + (cy - pt[1]) ** 2 < self.reach**2
        hb = bound[bi, bj]
        blocks = near & (hb > 0.0) & (hb + self.margin > pt[2] + 1e-9)
        return np.column_stack([cx[blocks], cy[blocks]])

    def _view_dist(self, z: np.ndarray, base: float) -> np.ndarray:
        """Horizontal distance [m] from which the fan's steepest ray comes down to what
        the load at height ``z`` [m] needs (``z - margin``, at least the floor), at
        least ``base``; ``base`` alone without ``view_by_height`` or before a reading."""
        z = np.asarray(z, dtype=float)
        if self._geo is None or not self.config.view_by_height:
            return np.full(z.shape, base)
        H, steep = self._geo
        return np.maximum(base, (H - np.maximum(z - self.margin, 0.0)) / steep)

    def way_holding(self, P: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """Fine-cell indices (i, j) of the cells that block the way to the nearest route
        point ahead (at least 2 cm on) while that point itself keeps the margin, with
        the height each must be seen below [m], shape (n, 3): what holds a load whose
        route points are all known (``way_cells``)."""
        out = np.zeros((0, 3))
        if self._route is None or not self.config.way_cells:
            return out
        xy, z, s = self._trim(self._route, P)
        ahead = np.flatnonzero((s >= 0.02) & (s <= self.config.step))
        if ahead.size == 0:
            return out
        k = int(ahead[0])
        Q = np.array([xy[k, 0], xy[k, 1], z[k]])
        if not bool(self.clearance_ok(Q[None, :], bound)[0]):
            return out  # the point itself is held: holding_cells names its cells
        W = self._way(P, Q)
        rows: dict[tuple[int, int], float] = {}
        for pt in W[~self.clearance_ok(W, bound)]:
            for cx, cy in self.blocking_cells(pt, bound):
                key = (math.floor(cx / self.fine), math.floor(cy / self.fine))
                rows[key] = min(rows.get(key, math.inf), float(pt[2]) - self.margin)
        if rows:
            out = np.array([(i, j, v) for (i, j), v in rows.items()])
        return out
