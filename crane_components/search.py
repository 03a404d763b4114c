"""Coarse global search on the recognised height grid: subgoals for the Srinivas step.

The Srinivas rule (paper §3) is a local potential-field step and inherits its
weaknesses: local minima on the start-goal line, U-shaped traps, goals next to
an obstacle. :class:`CoarseSearch` adds a global view, cheaply:

* a lattice of load positions (bottom-face centres) at half a grid cell in X-Y
  (0.025 m for the paper's 0.05 m cells) and ``dz`` in Z over the load's
  reachable box;
* a node is free when the load column there keeps at least ``margin`` to every
  recognised obstacle column. Columns stand on the floor and have flat tops,
  so this is a height test per X-Y node: ``z >= z_req(x, y)`` with
  ``z_req = max_j (top_j + sqrt(margin^2 - max(rho_j - R, 0)^2))`` over the
  columns whose horizontal gap ``rho_j - R`` is below the margin;
* 26-neighbour edges between free nodes, weighted by their length, and one
  extra node, the goal itself, joined to the free nodes near it whose segment
  to it is clear;
* Dijkstra from the goal (:func:`scipy.sparse.csgraph.dijkstra`, one call,
  bounded time: about 15 000 nodes on the paper's workspace) gives the
  cost-to-go of every node.

:meth:`CoarseSearch.subgoal` then walks the shortest path from the load and
returns the farthest path point whose straight segment from the load is clear
(line of sight, sampled every ``sample`` metres): that point replaces the goal
in the Srinivas step. The search only steers; the safety of every step still
comes from the planner's free sphere / free polytope. Unknown cells are free
here (as in the paper); a goal that no lattice path reaches means that no path
exists on the known map (with the margin), which the planner reports as STUCK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from .grid import HeightGrid

__all__ = ["CoarseSearch", "SearchResult", "load_gap"]


def load_gap(
    points: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, height: float
) -> np.ndarray:
    """Smallest gap between the load column at each point and the floor-standing boxes [m].

    The same geometry as :func:`crane_cosim.crane_components.planner.load_clearance` (exact
    where apart, some value <= 0 where overlapping), vectorised over points.

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        Load bottom-face centres [m].
    lower, upper : ndarray, shape (n, 3)
        Box corners [m] (boxes standing on the floor).
    radius, height : float
        Load radius and height [m].

    Returns
    -------
    ndarray, shape (m,)
        ``inf`` where there are no boxes.
    """
    p = np.atleast_2d(np.asarray(points, dtype=float))
    if lower.shape[0] == 0:
        return np.full(p.shape[0], np.inf)
    ex = np.maximum(
        np.maximum(lower[None, :, 0] - p[:, None, 0], p[:, None, 0] - upper[None, :, 0]), 0.0
    )
    ey = np.maximum(
        np.maximum(lower[None, :, 1] - p[:, None, 1], p[:, None, 1] - upper[None, :, 1]), 0.0
    )
    horiz = np.hypot(ex, ey) - radius
    above = p[:, None, 2] - upper[None, :, 2]
    below = lower[None, :, 2] - (p[:, None, 2] + height)
    vert = np.maximum(above, below)
    gap = np.where((horiz > 0) & (vert > 0), np.hypot(horiz, vert), np.maximum(horiz, vert))
    return gap.min(axis=1)


@dataclass(frozen=True)
class SearchResult:
    """Outcome of one :meth:`CoarseSearch.subgoal` query.

    Parameters
    ----------
    subgoal : ndarray, shape (3,), or None
        The farthest point of the shortest lattice path visible from the load [m]
        (when the load sits on a node and no farther node is in line of sight:
        the next node of the path); None when no path exists.
    cost_to_go : float
        Length of the lattice path from the load to the goal [m] (``inf``: none).
    reason : str
        What was found.
    ahead : ndarray, shape (3,), or None
        The point of the shortest path ``ahead`` metres along it from the load,
        the distance measured horizontally (the fan pivots on the trolley; a
        hoist adds nothing), or the goal when the path is shorter [m]: where a
        steered sensor fan should look. None when no path exists or none was
        asked for.
    """

    subgoal: np.ndarray | None
    cost_to_go: float
    reason: str
    ahead: np.ndarray | None = None


class CoarseSearch:
    """Wavefront (Dijkstra) on a 3-D lattice of load positions over a :class:`HeightGrid`.

    Parameters
    ----------
    lower, upper : ndarray, shape (3,)
        The load's reachable box [m] (bottom-face centre).
    goal : ndarray, shape (3,)
        Goal [m].
    radius, height : float
        Load column radius and height [m].
    margin : float
        Clearance a lattice node must keep to every recognised column [m].
    cell : float
        Edge of the height grid's cells [m]; the X-Y lattice step is ``cell / 2``.
    dz : float
        Lattice step in Z [m].
    sample : float
        Spacing of the line-of-sight samples [m].
    horizon : float
        Longest straight shortcut the subgoal may take [m].
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        goal: np.ndarray,
        radius: float,
        height: float,
        margin: float,
        cell: float = 0.05,
        dz: float = 0.04,
        sample: float = 0.01,
        horizon: float = 0.5,
    ) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        self.radius, self.height, self.margin = float(radius), float(height), float(margin)
        self.sample, self.horizon = float(sample), float(horizon)
        step = 0.5 * cell
        xs = np.arange(self.lower[0], self.upper[0] + 1e-9, step)
        ys = np.arange(self.lower[1], self.upper[1] + 1e-9, step)
        nz = max(1, math.ceil((self.upper[2] - self.lower[2]) / dz - 1e-9))
        zs = np.linspace(self.lower[2], self.upper[2], nz + 1)
        self.xs, self.ys, self.zs = xs, ys, zs
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        self._xy = np.column_stack([gx.ravel(), gy.ravel()])
        self.shape = (xs.size, ys.size, zs.size)
        self._key: tuple[bytes, bytes] | None = None
        self._dist: np.ndarray | None = None
        self._pred: np.ndarray | None = None
        self._nodes: np.ndarray | None = None

    # ------------------------------------------------------------------ lattice
    def _z_required(self, xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Lowest load height that keeps ``margin`` at each X-Y point [m] (-inf: any)."""
        if lo.shape[0] == 0:
            return np.full(xy.shape[0], -np.inf)
        ex = np.maximum(
            np.maximum(lo[None, :, 0] - xy[:, None, 0], xy[:, None, 0] - hi[None, :, 0]), 0
        )
        ey = np.maximum(
            np.maximum(lo[None, :, 1] - xy[:, None, 1], xy[:, None, 1] - hi[None, :, 1]), 0
        )
        horiz = np.hypot(ex, ey) - self.radius
        m = self.margin
        near = horiz < m
        lift = np.sqrt(np.maximum(m * m - np.maximum(horiz, 0.0) ** 2, 0.0))
        req = np.where(near, hi[None, :, 2] + lift, -np.inf)
        return req.max(axis=1)

    def _build(self, grid: HeightGrid) -> None:
        lo, hi = grid.occupied_columns()
        nx, ny, nz = self.shape
        zreq = self._z_required(self._xy, lo, hi).reshape(nx, ny)
        free = self.zs[None, None, :] >= zreq[:, :, None]
        idx = np.arange(nx * ny * nz).reshape(nx, ny, nz)
        rows, cols, w = [], [], []
        step = np.array(
            [
                self.xs[1] - self.xs[0] if nx > 1 else 1.0,
                self.ys[1] - self.ys[0] if ny > 1 else 1.0,
                self.zs[1] - self.zs[0] if nz > 1 else 1.0,
            ]
        )
        for di in (0, 1):
            for dj in (-1, 0, 1):
                for dk in (-1, 0, 1):
                    if (di, dj, dk) <= (0, 0, 0):
                        continue
                    a = (
                        slice(0, nx - di),
                        slice(max(0, -dj), ny - max(0, dj)),
                        slice(max(0, -dk), nz - max(0, dk)),
                    )
                    b = (
                        slice(di, nx),
                        slice(max(0, dj), ny + min(0, dj)),
                        slice(max(0, dk), nz + min(0, dk)),
                    )
                    ok = free[a] & free[b]
                    rows.append(idx[a][ok])
                    cols.append(idx[b][ok])
                    w.append(np.full(int(ok.sum()), float(np.linalg.norm(step * (di, dj, dk)))))
        n = nx * ny * nz
        # the goal node (index n): joined to the free nodes within two lattice steps
        # whose straight segment to the goal is clear
        pts = self._points(np.arange(n))
        dg = np.linalg.norm(pts - self.goal, axis=1)
        cand = np.flatnonzero(free.ravel() & (dg <= 2.0 * float(np.max(step[:2])) + 1e-9))
        link = [k for k in cand if self._clear(pts[k], self.goal, lo, hi)]
        rows.append(np.asarray(link, dtype=int))
        cols.append(np.full(len(link), n, dtype=int))
        w.append(np.maximum(dg[link], 1e-9))
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        ww = np.concatenate(w)
        graph = scipy.sparse.coo_matrix((ww, (r, c)), shape=(n + 1, n + 1)).tocsr()
        dist, pred = scipy.sparse.csgraph.dijkstra(
            graph, directed=False, indices=n, return_predecessors=True
        )
        self._dist, self._pred, self._free = dist, pred, free.ravel()
        self._lohi = (lo, hi)

    def _points(self, k: np.ndarray) -> np.ndarray:
        _, ny, nz = self.shape
        i, rem = np.divmod(k, ny * nz)
        j, q = np.divmod(rem, nz)
        return np.column_stack([self.xs[i], self.ys[j], self.zs[q]])

    def _point(self, k: int) -> np.ndarray:
        n = self.shape[0] * self.shape[1] * self.shape[2]
        if k == n:
            return self.goal.copy()
        return self._points(np.array([k]))[0]

    def _clear(self, a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Straight segment a -> b keeps ``margin`` to every column (sampled)."""
        if lo.shape[0] == 0:
            return True
        length = float(np.linalg.norm(b - a))
        n = max(2, math.ceil(length / self.sample) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        pts = a + s * (b - a)
        return bool(np.all(load_gap(pts, lo, hi, self.radius, self.height) >= self.margin - 1e-9))

    def update(self, grid: HeightGrid) -> None:
        """Recompute the cost-to-go field if the grid has changed since the last call."""
        key = (grid.state.tobytes(), grid.height.tobytes())
        if key != self._key:
            self._build(grid)
            self._key = key

    # ------------------------------------------------------------------ queries
    def subgoal(self, T: np.ndarray, grid: HeightGrid, ahead: float | None = None) -> SearchResult:
        """The subgoal for a step from T: farthest visible point of the shortest path.

        Parameters
        ----------
        T : ndarray, shape (3,)
            Load position [m].
        grid : HeightGrid
            Recognised obstacles (the field is rebuilt when it changed).
        ahead : float, optional
            Also return the path point this far along the path [m]
            (:attr:`SearchResult.ahead`).
        """
        self.update(grid)
        assert self._dist is not None and self._pred is not None
        T = np.asarray(T, dtype=float)
        lo, hi = self._lohi
        n = self.shape[0] * self.shape[1] * self.shape[2]
        if (
            self._clear(T, self.goal, lo, hi)
            and float(np.linalg.norm(self.goal - T)) <= self.horizon
        ):
            return SearchResult(
                self.goal.copy(),
                float(np.linalg.norm(self.goal - T)),
                "goal in sight",
                None if ahead is None else self._along(T, self.goal, ahead),
            )
        # start: the nearby reachable node with the smallest (distance to it + cost-to-go)
        pts = self._points(np.arange(n))
        d = np.linalg.norm(pts - T, axis=1)
        close = np.flatnonzero((d <= 0.1) & self._free)
        near = close[np.isfinite(self._dist[close])]
        if near.size == 0:
            if close.size:  # free space around the load, none of it joined to the goal
                return SearchResult(None, math.inf, "no lattice path joins the load to the goal")
            # squeezed off the lattice (inside the margin of the nodes): no guidance
            return SearchResult(
                self.goal.copy(),
                math.inf,
                "load off the lattice",
                None if ahead is None else self._along(T, self.goal, ahead),
            )
        order = near[np.argsort(d[near] + self._dist[near])]
        start = None
        for k in order[:12]:
            if self._clear(T, pts[k], lo, hi) or d[k] < 1e-9:
                start = int(k)
                break
        if start is None:
            start = int(order[0])
        cost = float(d[start] + self._dist[start])
        # walk toward the goal; keep the farthest node in line of sight (and the
        # node `ahead` metres along the path from the load, for the sensor fan)
        best = self._point(start)
        k = start
        travelled = 0.0
        along = float(np.hypot(*(pts[start, :2] - T[:2])))
        prev = best
        look = None if ahead is None or along < ahead else best.copy()
        first: np.ndarray | None = None
        while k != n and k >= 0:
            k = int(self._pred[k])
            if k < 0:
                break
            p = self._point(k)
            travelled += float(np.linalg.norm(p - prev))
            along += float(np.hypot(p[0] - prev[0], p[1] - prev[1]))
            prev = p
            if first is None:
                first = p
            if look is None and ahead is not None and along >= ahead:
                look = p.copy()
            if travelled > self.horizon:
                if look is not None or ahead is None:
                    break
                continue
            if self._clear(T, p, lo, hi):
                best = p
        if ahead is not None and look is None:
            look = prev.copy()  # the path ends (at the goal) before `ahead`
        if first is not None and float(np.linalg.norm(best - T)) < 1e-9:
            # the load sits on a node and no farther node is in line of sight (the
            # next edge grazes a column corner): aim at the next node; the step
            # itself stays inside the free sphere / polytope
            best = first
        return SearchResult(best, cost, "subgoal on the shortest lattice path", look)

    @staticmethod
    def _along(T: np.ndarray, target: np.ndarray, distance: float) -> np.ndarray:
        """The point ``distance`` (horizontally) from T toward ``target``, at most it [m]."""
        s = np.asarray(target, dtype=float) - T
        n = float(np.hypot(s[0], s[1]))
        return np.asarray(target, dtype=float).copy() if n <= distance else T + s * (distance / n)

    def reachable(self, grid: HeightGrid) -> bool:
        """True if some lattice node is joined to the goal."""
        self.update(grid)
        assert self._dist is not None
        return bool(np.any(np.isfinite(self._dist[:-1])))
