"""Viewpoints for a held load: where to move the trolley so the fan can look (issue 13).

A 15 degree cone that contains an obstacle's edge echoes from the edge first,
so the band beside a tall edge is only cleared by cones that just miss the
edge; from where the route planner holds the load, often no fan heading does.
:class:`ViewPlanner` chooses a *viewpoint*: a trolley position the load can
reach through space already seen free, and a fan heading, from which the
cells that hold the load are predicted to be seen.

Prediction. The cones are cast (:func:`crane_cosim.crane_components.uss.first_hits`,
the sensor's own ray pattern) against the recognised obstacles: every
occupied fine cell of the recognizer, as a column of its recognised height
(run-length merged along y), with the floor; cells never looked at count as
empty (the prediction only ranks viewpoints, it never decides what is safe).
The predicted ranges are fused into a copy of the recognizer, and the gain
of the viewpoint is the number of holding cells (those that block the first
route points whose surroundings are not known, :meth:`RoutePlanner.blocking_cells`)
that would no longer block. The viewpoint with the largest gain less
``view_cost`` per metre of travel wins; viewpoints already visited (within
3 cm and 15 degrees) are not chosen again. Candidates lie on rings around
the load, nearest first; once one clears 90 % of the holding cells, farther
rings are not tried.

Safety is not this module's job: the way to a viewpoint is checked in the
guard map like every other next position (the load only enters space seen
free).
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING

import numpy as np

from .geometry import Box
from .occupancy import OccupancyRecognizer
from .planner import PlanReason, PlanStatus, PlanStep
from .uss import UltrasonicArray

if TYPE_CHECKING:  # pragma: no cover
    from .route_config import RouteConfig
    from .route_policy import RoutePlanner

__all__ = ["HeldMixin", "ViewPlanner", "occupied_boxes"]


def occupied_boxes(rec: OccupancyRecognizer) -> list[Box]:
    """The recognizer's occupied fine cells as boxes of their recognised height [m].

    Cells of one x row that are neighbours in y and whose heights differ by
    less than 1 cm are merged into one box (the tallest height).
    """
    occ = rec.occupied
    if not np.any(occ):
        return []
    h = rec.heights()
    f = rec.fine
    out: list[Box] = []
    for i in np.flatnonzero(occ.any(axis=1)):
        js = np.flatnonzero(occ[i])
        start = js[0]
        top = h[i, start]
        for a, b in zip(js, np.append(js[1:], -10), strict=True):
            if b == a + 1 and abs(h[i, b] - top) < 0.01:
                top = max(top, h[i, b])
                continue
            out.append(Box(i * f, (i + 1) * f, start * f, (a + 1) * f, float(top)))
            if b >= 0:
                start, top = b, h[i, b]
    return out


class ViewPlanner:
    """Chooses viewpoints for a held load (module docstring).

    Parameters
    ----------
    planner : RoutePlanner
        The route planner whose guard map, clearance test and way shapes are used.
    radii : sequence of float
        Distances of the candidate trolley positions from the load [m].
    directions : int
        Candidate positions per radius (evenly spread bearings).
    heading_offsets_deg : sequence of float
        Fan headings tried per position, relative to the bearing toward the
        holding cells [deg].
    view_cost : float
        Gain (holding cells) given up per metre of travel to a viewpoint.
    """

    def __init__(
        self,
        planner: RoutePlanner,
        radii: tuple[float, ...] = (0.0, 0.06, 0.12, 0.2, 0.3),
        directions: int = 12,
        heading_offsets_deg: tuple[float, ...] = (0.0, -20.0, 20.0, -40.0, 40.0, -60.0, 60.0),
        view_cost: float = 5.0,
    ) -> None:
        self.planner = planner
        self.radii = tuple(float(r) for r in radii)
        self.directions = int(directions)
        self.offsets = np.radians(np.asarray(heading_offsets_deg, dtype=float))
        self.view_cost = float(view_cost)
        #: viewpoints evaluated so far (predicted readings)
        self.evaluations = 0

    @staticmethod
    def _seen_before(
        visited: list[tuple[float, float, float]], x: float, y: float, h: float
    ) -> bool:
        for vx, vy, vh in visited:
            dh = abs((h - vh + math.pi) % (2.0 * math.pi) - math.pi)
            if math.hypot(x - vx, y - vy) < 0.03 and dh < math.radians(15.0):
                return True
        return False

    def holding_cells(self, P: np.ndarray, bound: np.ndarray, points: int = 3) -> np.ndarray:
        """Fine-cell indices (i, j) of the cells that block the first ``points`` unknown
        route points ahead of P, with the height each must be seen below [m], shape (n, 3)."""
        pl = self.planner
        if pl.route is None:
            return np.zeros((0, 3))
        xy, z, s = pl._trim(pl.route, P)
        sel = np.flatnonzero(s <= pl.config.sense_range)[::2]
        pts = np.column_stack([xy[sel], z[sel]])
        bad = np.flatnonzero(~pl.clearance_ok(pts, bound))[:points]
        rows: dict[tuple[int, int], float] = {}
        for k in bad:
            for cx, cy in pl.blocking_cells(pts[k], bound):
                key = (math.floor(cx / pl.fine), math.floor(cy / pl.fine))
                lim = float(pts[k, 2]) - pl.margin
                rows[key] = min(rows.get(key, math.inf), lim)
        if not rows:  # no route point held: the cells across the way on (way_cells)
            return pl.way_holding(P, bound)
        return np.array([(i, j, v) for (i, j), v in rows.items()])

    def choose(
        self,
        P: np.ndarray,
        bound: np.ndarray,
        rec: OccupancyRecognizer,
        visited: list[tuple[float, float, float]],
    ) -> tuple[np.ndarray, float, int] | None:
        """The best viewpoint from P: ``(load position [m], fan heading [rad], gain)``
        or None when no reachable viewpoint is predicted to clear a holding cell.

        Parameters
        ----------
        P : ndarray, shape (3,)
            Load position [m].
        bound : ndarray
            The guard map [m].
        rec : OccupancyRecognizer
            The recognizer (not modified).
        visited : list of (x, y, heading)
            Viewpoints chosen before [m, m, rad]; not chosen again; the chosen
            one is appended.
        """
        pl = self.planner
        cells = self.holding_cells(P, bound)
        if cells.size == 0:
            return None
        ci, cj = cells[:, 0].astype(int), cells[:, 1].astype(int)
        lim = cells[:, 2]
        target = np.array([(ci.mean() + 0.5) * pl.fine, (cj.mean() + 0.5) * pl.fine])
        arr = UltrasonicArray(occupied_boxes(rec), config=rec.config, params=rec.params)
        r_max = rec.config.r_max
        lo, hi = pl.search.allowed_box
        best: tuple[float, np.ndarray, float, int] | None = None
        for rad in self.radii:
            if best is not None and best[3] >= 0.9 * len(cells):
                break  # nearer rings are cheaper: a viewpoint that clears nearly all wins
            n = 1 if rad == 0.0 else self.directions
            for k in range(n):
                a = 2.0 * math.pi * k / n
                Q = P.copy()
                Q[0] = min(max(P[0] + rad * math.cos(a), lo[0]), hi[0])
                Q[1] = min(max(P[1] + rad * math.sin(a), lo[1]), hi[1])
                d = float(math.hypot(Q[0] - P[0], Q[1] - P[1]))
                if rad > 0.0 and d < 0.5 * rad:
                    continue  # clipped onto another candidate
                if d > 1e-6 and not np.all(pl.clearance_ok(pl._way(P, Q), bound)):
                    continue
                base = math.atan2(target[1] - Q[1], target[0] - Q[0])
                for off in self.offsets:
                    h = float(base + off)
                    if self._seen_before(visited, Q[0], Q[1], h):
                        continue
                    score = self._gain(arr, rec, Q, h, ci, cj, lim, r_max)
                    if score <= 0:
                        continue
                    val = score - self.view_cost * d
                    if best is None or val > best[0]:
                        best = (val, Q, h, score)
        if best is None:
            return None
        _, Q, h, score = best
        visited.append((float(Q[0]), float(Q[1]), h))
        return Q, h, score

    def _gain(
        self,
        arr: UltrasonicArray,
        rec: OccupancyRecognizer,
        Q: np.ndarray,
        heading: float,
        ci: np.ndarray,
        cj: np.ndarray,
        lim: np.ndarray,
        r_max: float,
    ) -> int:
        """Holding cells a reading at ``Q`` with ``heading`` is predicted to clear."""
        self.evaluations += 1
        r = arr.true_ranges(float(Q[0]), float(Q[1]), heading)
        r = np.where(np.isfinite(r), np.minimum(r, r_max), r_max)
        twin = copy.copy(rec)
        twin.ceiling = rec.ceiling.copy()
        twin.need = rec.need.copy()
        twin.hits = rec.hits.copy()
        twin.silent = rec.silent.copy()
        twin.update(r, float(Q[0]), float(Q[1]), heading)
        after = self.planner.guard_map(twin)[ci, cj]
        return int(np.count_nonzero(~((after > 0.0) & (after > lim + 1e-9))))


class HeldMixin:
    """What :class:`~crane_cosim.crane_components.route_policy.RoutePlanner` does with a
    held load: move to viewpoints (:class:`ViewPlanner`) and tell a step that makes
    progress from one that does not (``held_step_min``)."""

    config: RouteConfig
    goal: np.ndarray
    views: ViewPlanner
    _view: np.ndarray | None
    _view_heading: float | None
    _view_at: int
    _tick: int
    _visited: list[tuple[float, float, float]]
    VIEW_DWELL: int
    VIEW_RETRY: int

    def _worth(self, P: np.ndarray, Q: np.ndarray, why: str) -> bool:
        """A next position that makes progress: the goal, a hoist, or a step along the
        route of at least ``held_step_min`` horizontally."""
        if float(np.linalg.norm(Q - self.goal)) < 1e-9 or why.startswith("hoist"):
            return True
        far = float(np.hypot(Q[0] - P[0], Q[1] - P[1])) >= self.config.held_step_min
        return why == "step along the route" and far

    def _held(
        self,
        P: np.ndarray,
        v: float,
        cur: PlanStep | None,
        bound: np.ndarray,
        rec: OccupancyRecognizer,
        why: str,
    ) -> PlanStep:
        """The plan of a held load: on to its viewpoint, look from it, or choose the next
        (:class:`~crane_cosim.crane_components.route_views.ViewPlanner`); else hold where it is."""
        cfg = self.config
        if self._view is not None:
            if cur is not None and (
                float(np.linalg.norm(P - self._view)) > cfg.arrive_tol or v >= cfg.settle_speed
            ):
                return cur  # on the way to the viewpoint
            self._view = None
            self._view_at = self._tick + self.VIEW_DWELL  # look from it first
        if cfg.viewpoints and self._tick >= self._view_at:
            found = self.views.choose(P, bound, rec, self._visited)
            if found is None:
                self._view_at = self._tick + self.VIEW_RETRY
            else:
                Q, heading, gain = found
                self._view, self._view_heading = Q, heading
                return PlanStep(
                    Q,
                    PlanStatus.MOVING,
                    float(np.linalg.norm(Q - P)),
                    None,
                    f"held: moving to a viewpoint ({Q[0]:.3f}, {Q[1]:.3f}) m, fan at "
                    f"{math.degrees(heading):.0f} deg, predicted to clear {gain} holding cells",
                    int(PlanReason.STEP),
                )
        return PlanStep(P.copy(), PlanStatus.MOVING, 0.0, None, why, int(PlanReason.HOLDING))
