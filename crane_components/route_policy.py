"""Route mode: occupancy recognition + global 3-D route search + active sensing (issue 13).

:class:`RoutePlanner` is the planner of the route mode (the planner FMU's
``algorithm = 1``; the paper's :class:`~crane_cosim.crane_components.planner.SrinivasPlanner`
stays the default). Each planner period:

1. **Map.** The :class:`~crane_cosim.crane_components.occupancy.OccupancyRecognizer` has
   fused the reading. Its occupied fine cells (height: an upper bound) are the
   *route map*: unknown space counts as free (optimistic). Its ``bound`` is the
   *guard map*: unknown space is a column as tall as could hide there, never
   seen space is unbounded; in the start zone (around the load's start axis)
   the guarded policy's precondition holds: columns of at most
   ``start_zone_height``, none in the load's pad. Unknown cells that no echo
   named, within ``shadow`` of a recognised column, are free in the guard map: a 15 degree
   cone that contains an obstacle's edge echoes from the edge first, so the
   band beside the edge can only be looked into by cones that just miss it;
   the precondition is that obstacles stand farther apart than ``shadow``.
2. **Route.** When the route map has changed (its version), the
   :class:`~crane_cosim.crane_components.route.RouteSearch` recomputes the cost-to-go on
   the fine lattice (3-D: passing over low columns is allowed up to the top
   limit). No route: STUCK with ``PlanReason.NO_PATH`` and the reason.
3. **Next position.** NP is the farthest route point within ``step`` whose
   way from the load's rest position is clear in the *guard* map, so the load
   only enters space that has been looked at (the blind zone under the
   trolley included). The height follows the route's profile: hoist as early
   as needed (the largest ``z_req`` still ahead), at most the top limit, the
   goal's height at the end. The way is checked on both shapes the crane
   may take: the straight segment (kinematic drive) and the per-axis
   trapezoid path (diagonal first, then along one axis), with the hoist
   assumed to lag (``climb_ratio``). Hand-over while moving: once the rest
   position is within ``lookahead`` of NP the next NP is planned, with
   ``handover_margin`` more clearance; otherwise stop-and-go.
4. **Active sensing.** The steered fan looks at the first route point whose
   surroundings are not yet known at the planned height (else
   ``fan_lookahead`` along the route).
5. **Held.** When no next position is clear, the route is searched again
   every ``HELD_SEARCH_EVERY`` periods (its penalties refreshed), and the
   load moves to a viewpoint (:class:`~crane_cosim.crane_components.route_views.ViewPlanner`):
   a position reached through seen space and a fan heading from which the
   cells that hold it are predicted to be seen (``viewpoints``).
6. **Stuck** only when the route map holds no route (code 4), when unseen
   space has held the load for ``unseen_time`` (code 11), or by the time rules
   (codes 12, 13). Progress (code 12) is the distance the load has advanced
   along the routes it followed, each period's decrease of the distance to go
   along that period's route: a route lengthened by a newly recognised
   obstacle is a new reference, not a loss, and going back and forth (or a
   route that changes while the load stands) gains nothing.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np

from ._checks import finite_input
from .errors import InputError, ParameterError
from .geometry import Workspace
from .occupancy import OccupancyRecognizer
from .params import DEFAULT_PARAMETERS, CraneParameters
from .plan_types import OnlinePlanner, PlanReason, PlanStatus, PlanStep
from .route import Route, RouteSearch
from .route_config import RouteConfig
from .route_guard import GuardMixin
from .route_views import HeldMixin, ViewPlanner
from .uss import wrap_angle

__all__ = ["RouteConfig", "RoutePlanner"]


def _on(v: float) -> bool:
    return 0.0 < v < math.inf


class RoutePlanner(OnlinePlanner, GuardMixin, HeldMixin):
    """The route mode's planner (module docstring).

    Parameters
    ----------
    goal : ndarray, shape (3,)
        Goal [m] (bottom-face centre of the load).
    workspace : Workspace, optional
    config : RouteConfig, optional
    params : CraneParameters, optional
    fine : float, optional
        Edge of the recognizer's fine cells [m] (the lattice step).
    start : ndarray, shape (2,) or (3,), optional
        Start axis of the start zone (default: the first rest position).
    """

    #: full route search at least every this many map changes (obstacles that
    #: disappear may open a shorter route)
    FULL_EVERY = 20
    #: the fan's look point is recomputed every this many periods
    LOOK_EVERY = 4
    #: while held, the route is searched again (penalties refreshed) every this many periods
    HELD_SEARCH_EVERY = 20
    #: periods a held load looks from a reached viewpoint before the next is chosen
    VIEW_DWELL = 8
    #: periods before trying again when no viewpoint promised a gain
    VIEW_RETRY = 20

    def __init__(
        self,
        goal: np.ndarray,
        workspace: Workspace | None = None,
        config: RouteConfig | None = None,
        params: CraneParameters = DEFAULT_PARAMETERS,
        fine: float = 0.01,
        start: np.ndarray | None = None,
    ) -> None:
        config = RouteConfig() if config is None else config
        if not isinstance(config, RouteConfig):
            raise ParameterError("config", config, "must be a RouteConfig")
        self.workspace = ws = workspace or Workspace()
        self.config = cfg = config
        self.params = params
        g = np.asarray(goal, dtype=float)
        R, h = params.load_radius, params.load_height
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ParameterError("goal", goal, "must be a finite 3-vector [m]")
        lo = np.array([R, R, 0.0])
        hi = np.array([ws.x_size - R, ws.y_size - R, ws.z_size - h])
        if np.any(g < lo - 1e-9) or np.any(g > hi + 1e-9):
            raise ParameterError(
                "goal", tuple(g), f"outside the load's reachable box {tuple(lo)} .. {tuple(hi)} [m]"
            )
        self.goal = g.copy()
        self.margin = cfg.margin(params)
        wall = cfg.wall_clearance(params)
        self.search = RouteSearch(
            ws, fine, g, R, h, self.margin, wall, cfg.top_margin, cfg.route_slack, cfg.tight_cost
        )
        self.fine = float(fine)
        self.reach = R + self.margin
        K = math.ceil(self.reach / self.fine) + 1
        oi, oj = np.meshgrid(np.arange(-K, K + 1), np.arange(-K, K + 1), indexing="ij")
        self._oi, self._oj = oi.ravel(), oj.ravel()
        self.views = ViewPlanner(self, heading_offsets_deg=cfg.view_offsets_deg)
        self._phases = np.radians(np.asarray(cfg.fan_phases_deg, dtype=float))
        self._start0 = None if start is None else np.asarray(start, dtype=float).ravel()[:2].copy()
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the state after construction."""
        self._step: PlanStep | None = None
        self._terminal = False
        self._ver = -1
        self._route: Route | None = None
        self._start = None if self._start0 is None else self._start0.copy()
        self._zone: np.ndarray | None = None
        self._pad: np.ndarray | None = None
        self._look: np.ndarray | None = None
        self._look_unknown = False
        self._aims = 0
        self._t0: float | None = None
        self._advance = 0.0  # distance advanced along the routes followed [m]
        self._best = 0.0  # the largest advance so far [m]
        self._best_t: float | None = None
        self._togo: float | None = None  # distance to go along the route, last period [m]
        self._held_since: float | None = None
        self._steps = 0
        self._since_full = 0
        self._tick = 0
        self._searched_at = 0
        self._view: np.ndarray | None = None
        self._view_heading: float | None = None
        self._view_at = 0
        self._visited: list[tuple[float, float, float]] = []
        self._shadow_at = -1
        self._shadow = np.zeros((0, 0), dtype=bool)
        self._geo: tuple[float, float] | None = None

    def get_state(self) -> dict[str, Any]:
        """A deep copy of the whole mutable state (FMU state saving)."""
        return copy.deepcopy({k: v for k, v in self.__dict__.items() if k.startswith("_")})

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        if not isinstance(state, dict) or "_step" not in state:
            raise ParameterError("state", type(state).__name__, "not a route planner state")
        self.__dict__.update(copy.deepcopy(state))
        self._ver = -1  # the search field is rebuilt from the map

    @property
    def route(self) -> Route | None:
        """The last route (from the position of its computation)."""
        return self._route

    # ------------------------------------------------------------------ planning
    def _profile(self, route: Route) -> np.ndarray:
        """Planned load height at each route point [m].

        Travel at the top limit (the fan sees the heights that matter from
        farther, and low obstacles are cleared), come down to the goal's
        height over the last stretch (``descent_slope``), never below what a
        point still ahead needs.
        """
        zr = route.z_req
        suffix = np.maximum.accumulate(zr[::-1])[::-1]
        seg = np.hypot(*np.diff(route.xy, axis=0).T) if len(zr) > 1 else np.zeros(0)
        to_go = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
        cap = self.search.z_cap
        z = np.minimum(self.goal[2] + self.config.descent_slope * to_go, cap)
        z = np.minimum(np.maximum(z, suffix), cap)
        z = np.maximum(z, zr)  # never below what a point needs
        z[-1] = self.goal[2]
        return z

    def _trim(self, route: Route, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Route points from the one nearest to P on, their heights and distances along."""
        z = self._profile(route)
        xy = route.xy
        k = int(np.argmin(np.hypot(xy[:, 0] - P[0], xy[:, 1] - P[1])))
        xy, z = xy[k:], z[k:]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        s = s + float(np.hypot(xy[0, 0] - P[0], xy[0, 1] - P[1]))
        return xy, z, s

    def _choose(
        self, P: np.ndarray, bound: np.ndarray, extra: float
    ) -> tuple[np.ndarray | None, str]:
        """The next position from P, or None (held) with the reason.

        Candidates are route points within ``step`` at least ``view_min``
        (horizontally) from every route point ahead whose surroundings are not
        yet known at the planned height: from there the fan can still look at
        them (closer, its blind zone hides the heights that matter). The
        farthest candidate whose way is clear in the guard map wins.
        """
        assert self._route is not None
        xy, z, s = self._trim(self._route, P)
        cfg = self.config
        last = len(xy) - 1
        ahead = np.flatnonzero(s <= cfg.sense_range)
        ok = self.clearance_ok(np.column_stack([xy[ahead], z[ahead]]), bound)
        bad = ahead[~ok]
        cand = np.flatnonzero(s <= cfg.step + 1e-9)
        if s[last] <= cfg.step:
            cand = np.append(cand[cand != last], last)
        if bad.size:
            cand = cand[cand < bad[0]]
            if cand.size:
                bx, by = xy[bad, 0], xy[bad, 1]
                d = np.hypot(xy[cand, 0, None] - bx[None, :], xy[cand, 1, None] - by[None, :])
                cand = cand[np.all(d >= self._view_dist(z[bad], cfg.view_min)[None, :], axis=1)]
        # the nearest route point lies behind the load (it is between two of them)
        behind = last > 0 and float(np.dot(P[:2] - xy[0], xy[1] - xy[0])) > 1e-9
        # from the farthest, at most 8 tries spread over the candidates
        order = cand[::-1]
        if order.size > 8:
            order = order[np.unique(np.linspace(0, order.size - 1, 8).round().astype(int))]
        if cfg.every_candidate and extra == 0.0 and order.size < cand.size:
            # then the others ahead, farthest first: where the chords to the spread
            # candidates cut into unseen space beside a bend, a nearer point
            # along the route may still be reached through seen space
            rest = np.setdiff1d(cand[(cand > 0) & (s[cand] >= 0.02)], order)
            order = np.concatenate([order, rest[::-1]])
        for k in order:
            Q = self.goal.copy() if k == last else np.array([xy[k, 0], xy[k, 1], z[k]])
            if np.hypot(*(Q[:2] - P[:2])) < 1e-3 and abs(Q[2] - P[2]) < 1e-3:
                continue
            if k < last and s[k] < 0.02 and Q[2] <= P[2] + 1e-3:
                continue  # not worth a step
            if k == 0 and behind:
                continue  # back (and up the descent) to the route point the load has passed
            if bool(np.all(self.clearance_ok(self._way(P, Q), bound, extra))):
                return Q, "step along the route"
            if cfg.level_first and Q[2] < P[2] - 1e-3:
                # lowering at once is what failed: stay at P's height over the way
                # (seen free there) and come down where Q's surroundings are known
                H = np.array([Q[0], Q[1], P[2]])
                way = self._way(P, H)
                if bool(np.all(self.clearance_ok(np.vstack([way, Q]), bound, extra))):
                    return H, "step along the route"
        # every way cuts a margin (the route bends beside an obstacle, and the per-axis
        # shape of a diagonal step leaves the route): one axis of the step, whose two
        # shapes coincide, if it brings the load nearer along the route
        togo = s[last]
        for k in order:
            for Q in (np.array([xy[k, 0], P[1], z[k]]), np.array([P[0], xy[k, 1], z[k]])):
                if np.hypot(*(Q[:2] - P[:2])) < 0.02 or k == last:
                    continue
                if self._trim(self._route, Q)[2][-1] > togo - cfg.stuck_progress:
                    continue
                if bool(np.all(self.clearance_ok(self._way(P, Q), bound, extra))):
                    return Q, "step along one axis of the route"
        # no horizontal progress: hoist where the load is, if height is what is missing
        ahead = np.flatnonzero(s <= 0.15)
        pts = np.column_stack([xy[ahead], np.full(ahead.size, self.search.z_cap)])
        if ahead.size and np.all(self.clearance_ok(pts, bound)):
            zt = float(max(z[ahead].max(), P[2]))
            lo_z = P[2]
            # the lowest height that clears the first stretch
            for zz in np.linspace(lo_z, self.search.z_cap, 16):
                pts[:, 2] = zz
                if np.all(self.clearance_ok(pts, bound)):
                    zt = max(float(zz), P[2])
                    break
            zt = min(max(zt, float(z[0])), self.search.z_cap) if zt > P[2] + 1e-3 else zt
            if zt > P[2] + 1e-3:
                Q = np.array([P[0], P[1], zt])
                if bool(np.all(self.clearance_ok(Q[None, :], bound, extra))):
                    return Q, "hoist before the way on"
        # the unseen route ahead is too close to be looked at: back off from it
        U = self._unseen_point(P, bound, 0.0)
        if U is not None and extra == 0.0:
            dxy = P[:2] - U[:2]
            dist = float(np.hypot(dxy[0], dxy[1]))
            vmin = float(self._view_dist(U[2:3], cfg.view_min)[0])
            if dist < vmin:
                u = dxy / dist if dist > 1e-9 else -np.array(self._route.xy[-1] - P[:2])
                u = u / max(float(np.hypot(u[0], u[1])), 1e-12)
                for back in (vmin + 0.05 - dist, 0.5 * (vmin - dist) + 0.02):
                    Q = np.array([P[0] + back * u[0], P[1] + back * u[1], P[2]])
                    lo, hi = self.search.allowed_box
                    Q[:2] = np.clip(Q[:2], lo, hi)
                    if bool(np.all(self.clearance_ok(self._way(P, Q), bound))):
                        return Q, "backing off to look at the unseen route ahead"
        return None, "unseen or unsafe space ahead: holding while the fan looks"

    def _penalty(self, rec: OccupancyRecognizer) -> np.ndarray | None:
        """Cost factor per node: ``hypothesis_cost`` per echo that named the
        most-named unconfirmed hypothesis within reach (the route prefers what
        fewer echoes contradict: a gap over a wall's face), plus ``unknown_cost``
        where unseen space within reach would block the load."""
        cfg = self.config
        pen = np.zeros(rec.hits.shape)
        if cfg.hypothesis_cost > 0.0:
            unc = rec.occupied & ~rec.confirmed
            if np.any(unc):
                hits = np.where(unc, rec.hits, 0).astype(float)
                pen += cfg.hypothesis_cost * self.search.reach_max(hits)
        if cfg.unknown_cost > 0.0:
            # unseen space that would block the load at the top height: a route
            # through known space is preferred when there is one
            blocked = self.guard_map(rec) + self.margin > self.search.z_cap
            pen += cfg.unknown_cost * self.search.reach_max(blocked.astype(float))
        return pen

    def _search(self, P: np.ndarray, rec: OccupancyRecognizer, heights: np.ndarray) -> Route:
        """The route from P on the route map ``heights``; if it holds none, on the map
        with the unconfirmed hypotheses at their lowest heights
        (:meth:`OccupancyRecognizer.route_heights` with ``lower=True``): NO_PATH only
        when what the readings show closes every way. The guard map is the same
        either way."""
        pen = self._penalty(rec)
        self.search.update(heights, pen)
        route = self.search.route(P)
        if not route.found:
            low = rec.route_heights(lower=True)
            if np.any(low != heights):
                self.search.update(low, pen)
                route = self.search.route(P)
                if not route.found:
                    why = f"{route.reason} (unconfirmed echoes at their lowest heights)"
                    route = dataclasses.replace(route, reason=why)
        return route

    def _route_ok(self, P: np.ndarray, heights: np.ndarray) -> bool:
        """The current route still keeps the margin on the route map ``heights``."""
        assert self._route is not None
        if not self._route.found:
            return False
        xy, z, _ = self._trim(self._route, P)
        pts = np.column_stack([xy, z])[::3]
        return bool(np.all(self.clearance_ok(pts, heights)))

    def _unseen_point(
        self, P: np.ndarray, bound: np.ndarray, min_dist: float | None = None
    ) -> np.ndarray | None:
        """The first route point ahead whose surroundings are not known at its height,
        at least ``min_dist`` horizontally from P (default ``view_near``; else the first)."""
        if self._route is None:
            return None
        xy, z, s = self._trim(self._route, P)
        sel = np.flatnonzero(s <= self.config.sense_range)[::2]
        if sel.size == 0:
            return None
        pts = np.column_stack([xy[sel], z[sel]])
        bad = np.flatnonzero(~self.clearance_ok(pts, bound))
        if bad.size == 0:
            return None
        md = self._view_dist(pts[bad, 2], self.config.view_near) if min_dist is None else min_dist
        far = bad[np.hypot(pts[bad, 0] - P[0], pts[bad, 1] - P[1]) >= md]
        return pts[far[0]] if far.size else pts[bad[0]]

    def _look_target(self, P: np.ndarray, bound: np.ndarray) -> np.ndarray | None:
        """Where the fan should look: the cells that block the first unknown route
        point (those at least ``view_near`` from P), else that point itself."""
        U = self._unseen_point(P, bound)
        if U is None:
            held = self._step is not None and self._step.code == int(PlanReason.HOLDING)
            way = self.way_holding(P, bound) if held else np.zeros((0, 3))
            if way.size == 0:
                return None
            c = (way[:, :2].mean(axis=0) + 0.5) * self.fine
            return np.array([c[0], c[1], P[2]])
        cells = self.blocking_cells(U, bound)
        if cells.size:
            near = float(self._view_dist(U[2:3], self.config.view_near)[0])
            far = np.hypot(cells[:, 0] - P[0], cells[:, 1] - P[1]) >= near
            if np.any(far):
                c = cells[far].mean(axis=0)
                return np.array([c[0], c[1], U[2]])
        return U

    def _along(self, P: np.ndarray, dist: float) -> np.ndarray | None:
        if self._route is None:
            return None
        xy, z, s = self._trim(self._route, P)
        k = int(np.searchsorted(s, dist))
        k = min(k, len(xy) - 1)
        return np.array([xy[k, 0], xy[k, 1], z[k]])

    def fan_heading(self, x_t: float, y_t: float, current: float) -> float:
        """As :meth:`OnlinePlanner.fan_heading`; a held load's viewpoint bearing comes first."""
        if self._view_heading is not None:
            return self._view_heading
        base = super().fan_heading(x_t, y_t, current)
        look = self._look
        if not self._look_unknown or look is None:
            return base
        if math.hypot(float(look[0]) - float(x_t), float(look[1]) - float(y_t)) < 0.01:
            return base
        return wrap_angle(base + float(self._phases[self._aims % self._phases.size]))

    # ------------------------------------------------------------------ on-line loop
    def _check_map(self, recognised: Any) -> None:
        if not isinstance(recognised, OccupancyRecognizer):
            raise InputError("rec", type(recognised).__name__, "must be an OccupancyRecognizer")

    def _period(
        self,
        T: np.ndarray,
        v: float,
        rec: OccupancyRecognizer,
        P: np.ndarray,
        swinging: bool,
        t: Any,
    ) -> PlanStep:
        """:meth:`update` after its checks (module docstring)."""
        cfg = self.config
        if self._geo is None:  # the fan: mounting height, slope of its steepest ray
            sc = rec.config
            self._geo = (sc.height(rec.params), math.tan(min(sc.steepest, 0.5 * math.pi - 1e-6)))
        t_now = None if t is None else finite_input("t", t)
        if t_now is not None:
            if self._t0 is None:
                self._t0 = self._best_t = t_now
            if _on(cfg.time_limit) and t_now - self._t0 > cfg.time_limit:
                return self._stuck(
                    P,
                    PlanReason.TIME_LIMIT,
                    f"time_limit = {cfg.time_limit:g} s exceeded at t = {t_now:.2f} s",
                )
        before = self._route
        new_map = rec.version != self._ver
        held_long = (
            self._step is not None
            and self._step.code == int(PlanReason.HOLDING)
            and self._tick - self._searched_at >= self.HELD_SEARCH_EVERY
        )
        if new_map or held_long:
            heights = rec.route_heights()
            if (
                self._route is None
                or held_long
                or self._since_full >= self.FULL_EVERY
                or not self._route_ok(P, heights)
            ):
                self._searched_at = self._tick
                self._route = self._search(P, rec, heights)
                self._since_full = 0
            else:
                self._since_full += 1
            self._ver = rec.version
        assert self._route is not None
        if not self._route.found:
            return self._stuck(
                P,
                PlanReason.NO_PATH,
                f"no route to the goal on the recognised map: {self._route.reason}",
            )
        cur = self._step
        replan = cur is None or (
            (cur.code == int(PlanReason.HOLDING) or self._view is not None)
            and self._tick % self.LOOK_EVERY == 0
        )
        extra = 0.0
        commit = cfg.held_step_min > 0.0
        to_view = commit and self._view is not None  # on the way to a viewpoint
        look_due = (self._tick + 1) % self.LOOK_EVERY == 0
        lazy: list[np.ndarray] = []

        def guard() -> np.ndarray:
            if not lazy:
                lazy.append(self.guard_map(rec))
            return lazy[0]

        if cur is not None and not replan:
            rest_len = float(np.linalg.norm(P - cur.np))
            if rest_len < cfg.arrive_tol and v < cfg.settle_speed:
                replan = True
            elif new_map and not np.all(self.clearance_ok(self._way(P, cur.np), guard())):
                replan = True  # a newly recognised obstacle crosses the way on
            elif (
                rest_len < cfg.lookahead
                and float(np.linalg.norm(cur.np - self.goal)) > 1e-9
                and not to_view
            ):
                replan, extra = True, cfg.handover_margin
        if replan:
            Q, why = self._choose(P, guard(), extra)
            if Q is not None and to_view and not (self._worth(P, Q, why) and self._gains(Q, why)):
                Q = None  # a short step or a back-off does not stop the way to a viewpoint
            if Q is None and extra > 0.0:
                step = cur  # keep going to the current NP (stop-and-go)
            elif Q is None:
                step = self._held(P, v, cur, guard(), rec, why)
                if self._held_since is None:
                    self._held_since = t_now
            else:
                self._steps += 1
                self._held_since = None
                self._view = self._view_heading = None
                if not commit or (self._worth(P, Q, why) and self._gains(Q, why)):
                    self._visited.clear()  # progress: viewpoints may be chosen again
                step = PlanStep(
                    Q,
                    PlanStatus.MOVING,
                    float(np.linalg.norm(Q - P)),
                    None,
                    why,
                    int(PlanReason.CONTINUOUS if extra else PlanReason.STEP),
                )
            self._step = step
        # active sensing: the first unknown route point, else along the route
        if replan or look_due:
            look = self._look_target(P, guard())
            self._look_unknown = look is not None
            self._aims += 1
            self._look = look if look is not None else self._along(P, cfg.fan_lookahead)
        self._tick += 1
        # progress (the distance advanced along the route) and the time rules
        cost = self._trim(self._route, P)[2][-1]
        self._advanced(before, P, cost)
        if t_now is not None:
            if self._advance > self._best + cfg.stuck_progress:
                self._best, self._best_t = self._advance, t_now
            held = self._held_since
            if held is not None and _on(cfg.unseen_time) and t_now - held > cfg.unseen_time:
                return self._stuck(
                    P,
                    PlanReason.UNSEEN,
                    "the way on leads through space the sensors have not seen "
                    f"(held {t_now - held:.1f} s)",
                )
            if (
                _on(cfg.stuck_time)
                and self._best_t is not None
                and t_now - self._best_t > cfg.stuck_time
            ):
                return self._stuck(
                    P,
                    PlanReason.NO_PROGRESS_TIME,
                    f"no progress: the load advanced less than {cfg.stuck_progress} m along "
                    f"its route in {cfg.stuck_time:g} s ({cost:.3f} m to go)",
                )
        assert self._step is not None
        return self._step

    def _gains(self, Q: np.ndarray, why: str) -> bool:
        """Q leads beyond the best advance so far along the route by more than
        ``stuck_progress`` (the goal and a hoist always do): only such a step (of at
        least ``held_step_min``) interrupts the way to a viewpoint or lets viewpoints
        already chosen be chosen again. A step back to where the load was held
        before is not progress."""
        if self._togo is None or why.startswith("hoist") or np.linalg.norm(Q - self.goal) < 1e-9:
            return True
        assert self._route is not None
        togo_q = float(self._trim(self._route, Q)[2][-1])
        return self._advance + self._togo - togo_q > self._best + self.config.stuck_progress

    def _advanced(self, before: Route | None, P: np.ndarray, cost: float) -> None:
        """Add the period's advance along the route the load followed to ``_advance``.

        The advance is the decrease of the distance to go along the route of
        the previous period (``before``), from where the load was then to P:
        a route replaced in this period (a newly recognised obstacle lengthens
        it, or a search finds a shorter one) counts neither way; ``cost`` (the
        distance to go along the current route) is the next period's reference.
        """
        if self._togo is not None and before is not None and before.found:
            now = cost if self._route is before else float(self._trim(before, P)[2][-1])
            self._advance += self._togo - now
        self._togo = cost

    def _stuck(self, P: np.ndarray, code: PlanReason, why: str) -> PlanStep:
        return self._finish(PlanStep(P.copy(), PlanStatus.STUCK, 0.0, None, why, int(code)))
