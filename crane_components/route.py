"""Global 3-D route search on a recognised fine height map (issue 13, beyond the paper).

Obstacles are floor-standing columns with flat tops, so the load's free
configuration space is a height field: at X-Y position q the load (bottom
face at height z, a cylinder of radius R) keeps the clearance ``margin`` to
every column when ``z >= z_req(q)``, with

    z_req(q) = max { top_c + margin : cell c with |q - centre_c| < R + margin }

(conservative: the full vertical margin wherever the horizontal one is
violated). Hoisting over a low obstacle is a route; a position is passable
when ``z_req <= z_cap`` (the highest the load may travel: the workspace top
less the load height less ``top_margin``) and the load's edge keeps
``wall_margin`` from the workspace's side walls.

:class:`RouteSearch` computes ``z_req`` on the lattice of fine-cell centres
with an exact maximum filter over the disc of reach (separable rectangle
filters), joins passable neighbours
(8-neighbourhood, edge length as cost) and runs Dijkstra from the goal
(:func:`scipy.sparse.csgraph.dijkstra`): the cost-to-go of every node, from
which :meth:`RouteSearch.route` reads the shortest lattice route from any
position. The load's own position and the goal may lie off the lattice (at
the wall margin, the paper's start touches the x = 0 wall): they join the
nearest passable nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.ndimage
import scipy.sparse
import scipy.sparse.csgraph

from .geometry import Workspace

__all__ = ["Route", "RouteSearch"]


@dataclass(frozen=True)
class Route:
    """A route found by :meth:`RouteSearch.route`.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Horizontal route points [m]: the load's position, the lattice nodes, the goal.
    z_req : ndarray, shape (n,)
        Lowest load height that keeps the margin at each point [m].
    length : float
        Horizontal length [m] (``inf``: no route).
    reason : str
        What was found (why there is no route).
    """

    xy: np.ndarray
    z_req: np.ndarray
    length: float
    reason: str

    @property
    def found(self) -> bool:
        """True when a route exists."""
        return math.isfinite(self.length)


class RouteSearch:
    """Shortest routes on the fine lattice over a height map (module docstring).

    Parameters
    ----------
    workspace : Workspace
    fine : float
        Lattice step, the edge of the height map's cells [m].
    goal : ndarray, shape (3,)
        The goal (bottom-face centre) [m].
    radius, height : float
        Load radius and height [m].
    margin : float
        Clearance to keep to every recognised column [m].
    wall_margin : float
        Clearance of the load's edge to the side walls [m].
    top_margin : float
        Clearance of the load's top below the workspace top while travelling [m].
    slack : float, optional
        Extra clearance the route keeps where it can [m]: nodes passable with
        ``margin`` but not with ``margin + slack`` ("tight") cost ``tight_cost``
        more per unit length. A shortest route hugs every convex corner at
        exactly the margin, so a straight way between two of its points cuts
        inside the margin there; with the slack the chords of a few cm keep it.
        Narrow passages stay passable (only dearer).
    tight_cost : float, optional
        Cost factor of the tight nodes (0: no slack).
    """

    def __init__(
        self,
        workspace: Workspace,
        fine: float,
        goal: np.ndarray,
        radius: float,
        height: float,
        margin: float,
        wall_margin: float,
        top_margin: float,
        slack: float = 0.0,
        tight_cost: float = 0.0,
    ) -> None:
        self.workspace = ws = workspace
        self.fine = float(fine)
        self.goal = np.asarray(goal, dtype=float).copy()
        self.radius, self.height = float(radius), float(height)
        self.margin = float(margin)
        self.reach = self.radius + self.margin
        self.z_cap = ws.z_size - self.height - float(top_margin)
        self.nx = max(1, math.ceil(ws.x_size / self.fine - 1e-9))
        self.ny = max(1, math.ceil(ws.y_size / self.fine - 1e-9))
        self.xc = (np.arange(self.nx) + 0.5) * self.fine
        self.yc = (np.arange(self.ny) + 0.5) * self.fine
        lim = self.radius + float(wall_margin)
        ax = (self.xc >= lim - 1e-9) & (self.xc <= ws.x_size - lim + 1e-9)
        ay = (self.yc >= lim - 1e-9) & (self.yc <= ws.y_size - lim + 1e-9)
        self.allowed = ax[:, None] & ay[None, :]
        #: X-Y box the load axis keeps inside (the wall margin) [m]
        self.allowed_box = (
            np.array([lim, lim]),
            np.array([ws.x_size - lim, ws.y_size - lim]),
        )
        # the lattice's edges (each once): right, up, and the two diagonals
        idx = np.arange(self.nx * self.ny).reshape(self.nx, self.ny)
        src, dst, w = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = idx[: self.nx - di, max(0, -dj) : self.ny - max(0, dj)]
            b = idx[di:, max(0, dj) : self.ny + min(0, dj)]
            src.append(a.ravel())
            dst.append(b.ravel())
            w.append(np.full(a.size, self.fine * math.hypot(di, dj)))
        self._src = np.concatenate(src)
        self._dst = np.concatenate(dst)
        self._w = np.concatenate(w)
        self._rects = self._disc(self.reach / self.fine)
        self.slack = float(slack)
        self._rects_slack = self._disc((self.reach + self.slack) / self.fine)
        self.tight_cost = float(tight_cost)
        self._node_x = np.repeat(self.xc, self.ny)
        self._node_y = np.tile(self.yc, self.nx)
        self.z_req = np.zeros((self.nx, self.ny))
        self.passable = self.allowed.copy()
        self.cost = np.full(self.nx * self.ny, np.inf)
        self._pred = np.full(self.nx * self.ny, -9999)
        self.goal_node = -1

    @staticmethod
    def _disc(r: float) -> list[tuple[int, int]]:
        """The lattice disc of radius ``r`` [cells] (offsets closer than r) as the
        rectangles ``[-d, d] x [-w(d), w(d)]`` whose union it is."""
        rects = []
        for d in range(math.ceil(r) + 1):
            w2 = r * r - d * d
            if w2 <= 0.0:
                break
            w = int(math.ceil(math.sqrt(w2)) - 1)  # largest j with d^2 + j^2 < r^2
            while (w + 1) ** 2 + d * d < r * r:
                w += 1
            while w >= 0 and w * w + d * d >= r * r:
                w -= 1
            if w >= 0:
                rects.append((d, w))
        return rects

    # ------------------------------------------------------------------ fields
    def required_height(self, heights: np.ndarray) -> np.ndarray:
        """``z_req`` on the lattice for a fine height map (0: free) [m], shape (nx, ny).

        The largest height within reach (cell centres closer than load radius
        + margin) plus the margin: a maximum filter over the lattice disc,
        computed exactly as the maximum of separable rectangle filters (the
        disc is the union of the rectangles ``[-d, d] x [-w(d), w(d)]``).
        """
        h = np.asarray(heights, dtype=float)
        if not np.any(h > 0.0):
            return np.zeros(h.shape)
        out = self.reach_max(h)
        return np.where(out > 0.0, out + self.margin, 0.0)

    def node_of(self, x: float, y: float) -> tuple[int, int]:
        """Indices of the lattice node nearest to ``(x, y)`` [m] (clipped to the lattice)."""
        i = min(max(int(x / self.fine), 0), self.nx - 1)
        j = min(max(int(y / self.fine), 0), self.ny - 1)
        return i, j

    def reach_max(self, values: np.ndarray, slack: bool = False) -> np.ndarray:
        """Largest of ``values`` (>= 0) over the cells within reach of each node
        (within reach + ``slack`` with ``slack=True``)."""
        out = np.zeros(values.shape)
        if not np.any(values > 0):
            return out
        for d, w in self._rects_slack if slack else self._rects:
            m = scipy.ndimage.maximum_filter(values, size=(2 * d + 1, 2 * w + 1), mode="constant")
            np.maximum(out, m, out=out)
        return out

    def update(self, heights: np.ndarray, penalty: np.ndarray | None = None) -> None:
        """Recompute ``z_req``, the passable nodes and the cost-to-go for a new map.

        Parameters
        ----------
        heights : ndarray, shape (nx, ny)
            Fine height map [m] (0: free).
        penalty : ndarray, shape (nx, ny), optional
            Extra cost factor per node (>= 0): an edge costs its length times
            ``1 + (penalty at its ends) / 2``.
        """
        self.z_req = self.required_height(heights)
        self.passable = self.allowed & (self.z_req <= self.z_cap + 1e-12)
        n = self.nx * self.ny
        p = self.passable.ravel()
        keep = p[self._src] & p[self._dst]
        # the goal joins the passable nodes within 1.5 lattice steps of it (or the
        # nearest passable nodes within 4 cm when it lies inside the wall margin)
        g = self.goal
        d_goal = np.hypot(self._node_x - g[0], self._node_y - g[1])
        ok_goal = p & (self.z_req.ravel() <= max(g[2], 0.0) + 1e-12)
        link = np.flatnonzero(ok_goal & (d_goal <= 1.5 * self.fine))
        if link.size == 0:
            link = np.flatnonzero(ok_goal & (d_goal <= 0.04))
        rows = np.concatenate([self._src[keep], link])
        cols = np.concatenate([self._dst[keep], np.full(link.size, n)])
        w_e = self._w[keep]
        pen = None if penalty is None else np.asarray(penalty, dtype=float).ravel()
        if self.tight_cost > 0.0 and self.slack > 0.0 and np.any(heights > 0.0):
            zs = self.reach_max(np.asarray(heights, dtype=float), slack=True)
            tight = self.passable & (np.where(zs > 0.0, zs + self.margin, 0.0) > self.z_cap)
            extra = self.tight_cost * tight.ravel()
            pen = extra if pen is None else pen + extra
        if pen is not None:
            w_e = w_e * (1.0 + 0.5 * (pen[self._src[keep]] + pen[self._dst[keep]]))
        w = np.concatenate([w_e, np.maximum(d_goal[link], 1e-9)])
        graph = scipy.sparse.csr_matrix((w, (rows, cols)), shape=(n + 1, n + 1))
        dist, pred = scipy.sparse.csgraph.dijkstra(
            graph, directed=False, indices=n, return_predecessors=True
        )
        self.cost = dist[:n]
        self._pred = pred[:n]
        self.goal_node = n
        self._goal_linked = link.size > 0

    # ------------------------------------------------------------------ queries
    def start_node(self, P: np.ndarray) -> tuple[int, float]:
        """Best lattice node for the load at P: smallest distance + cost-to-go, and its distance."""
        i, j = self.node_of(float(P[0]), float(P[1]))
        for rad in (2, 5, 10):
            i0, i1 = max(i - rad, 0), min(i + rad + 1, self.nx)
            j0, j1 = max(j - rad, 0), min(j + rad + 1, self.ny)
            cost = self.cost.reshape(self.nx, self.ny)[i0:i1, j0:j1]
            if not np.any(np.isfinite(cost)):
                continue
            d = np.hypot(self.xc[i0:i1, None] - P[0], self.yc[None, j0:j1] - P[1])
            tot = d + cost
            k = int(np.argmin(tot))
            a, b = divmod(k, j1 - j0)
            return (i0 + a) * self.ny + (j0 + b), float(d[a, b])
        return -1, math.inf

    def route(self, P: np.ndarray) -> Route:
        """The shortest lattice route from the load at P to the goal.

        Parameters
        ----------
        P : ndarray, shape (3,)
            Load position [m] (bottom-face centre).

        Returns
        -------
        Route
            ``length = inf`` and a reason when no route exists.
        """
        P = np.asarray(P, dtype=float)
        if not self._goal_linked:
            return Route(
                np.zeros((0, 2)),
                np.zeros(0),
                math.inf,
                f"the goal ({self.goal[0]:.3f}, {self.goal[1]:.3f}, {self.goal[2]:.3f}) m is "
                f"inside the margin {self.margin:.3f} m of a recognised obstacle or the walls",
            )
        k, _ = self.start_node(P)
        if k < 0:
            n_pass = int(np.count_nonzero(self.passable))
            return Route(
                np.zeros((0, 2)),
                np.zeros(0),
                math.inf,
                "no passable lattice route joins the load to the goal: recognised obstacles "
                f"(grown by load radius + margin {self.reach:.3f} m) wall it off "
                f"({n_pass} of {self.passable.size} nodes passable)",
            )
        nodes = [k]
        while True:
            q = int(self._pred[nodes[-1]])
            if q < 0 or q == self.goal_node:
                break
            nodes.append(q)
        nodes_a = np.asarray(nodes)
        i, j = np.divmod(nodes_a, self.ny)
        xy = np.column_stack([self.xc[i], self.yc[j]])
        zr = self.z_req[i, j]
        xy = np.vstack([P[:2], xy, self.goal[:2]])
        zr = np.concatenate([[zr[0]], zr, [zr[-1]]])
        seg = np.hypot(*np.diff(xy, axis=0).T)
        return Route(xy, zr, float(seg.sum()), "shortest lattice route")
