"""On-line 3-D Srinivas path planner: feasible sphere and next position (paper §3).

At each planning instant the load T, the goal G and the nearest recognised
obstacle point O give the next position

    d  = (G - T) - P_o (O - T),     P_o = C_o / D_ot,   D_ot = |O - T|
    NP = T + r_fc d / |d|                                   (eqs. (5)-(7), C = |d| / r_fc)

which minimises ``F = D_gn^2 - P_o D_on^2`` (eq. (1)) on the sphere
``|NP - T| = r_fc`` (eq. (2)): on that sphere F equals ``const - 2 r_fc u.d``
for the unit step direction u, so the minimiser is ``u = d/|d|`` and the
opposite direction is the maximiser. The radius of the feasible sphere is the
clearance between the load column and the recognised obstacles minus an
explicit safety margin, capped at ``r_fc_max``; the straight segment T -> NP
therefore stays clear of every recognised obstacle by at least that margin.

:class:`SrinivasPlanner` wraps this in the paper's stop-and-go loop (Fig. 5):
keep the current NP until the load has arrived and settled, then read the
obstacle grid and compute the next NP. The equations, margins, degenerate cases
and status logic are documented in ``docs/model/planner.md``.

Conventions: T and G are the centre of the load column's BOTTOM face [m]
(world frame, z up from the floor). The obstacle point O and D_ot are measured
from the load's centre ``T + (0, 0, load_height/2)``; ``G - T`` is the same
vector for either reference.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from ._checks import finite_input
from .errors import InputError, ParameterError
from .geometry import Workspace
from .grid import HeightGrid
from .params import DEFAULT_PARAMETERS, CraneParameters
from .plan_types import (
    REASON_TEXT,
    OnlinePlanner,
    PlannerConfig,
    PlanReason,
    PlanStatus,
    PlanStep,
)
from .planner_polytope import PolytopeSteps
from .planner_unknown import GuardedUnknown
from .search import CoarseSearch
from .srinivas import grid_from_boxes, load_clearance, srinivas_direction, srinivas_objective

__all__ = [
    "REASON_TEXT",
    "PlanReason",
    "PlanStatus",
    "PlanStep",
    "PlannerConfig",
    "SrinivasPlanner",
    "grid_from_boxes",
    "load_clearance",
    "srinivas_direction",
    "srinivas_objective",
]

_DEFAULT_CONFIG = PlannerConfig()


class SrinivasPlanner(OnlinePlanner, GuardedUnknown, PolytopeSteps):
    """On-line 3-D Srinivas planner with the paper's stop-and-go loop.

    Parameters
    ----------
    goal : ndarray, shape (3,)
        Goal G [m], centre of the load's bottom face; must lie in the load's
        reachable box ``[R, X-R] x [R, Y-R] x [0, Z-h]`` (R, h: load radius and
        height; X, Y, Z: workspace size).
    workspace : Workspace, optional
        Defaults to the paper's 1.2 x 0.75 x 0.35 m.
    config : PlannerConfig, optional
    params : CraneParameters, optional
        Supplies the load radius/height and the rope length L0.
    start : ndarray, shape (2,) or (3,), optional
        The load's start (X-Y used) [m]: centre of the guarded policy's start
        zone. Default: the rest position given to the first :meth:`update`.

    Notes
    -----
    Call order: :meth:`update` once per planner period with the measured load
    position and speed and the current grid; :meth:`next_position` is the history-free
    one-step rule and may be called at any time. :meth:`get_state` /
    :meth:`set_state` save and restore everything (the object is also
    ``copy.deepcopy``-able). :meth:`reset` returns to the state after
    construction.
    """

    def __init__(
        self,
        goal: np.ndarray,
        workspace: Workspace | None = None,
        config: PlannerConfig = _DEFAULT_CONFIG,
        params: CraneParameters = DEFAULT_PARAMETERS,
        start: np.ndarray | None = None,
    ) -> None:
        if not isinstance(config, PlannerConfig):
            raise ParameterError("config", config, "must be a PlannerConfig")
        if not isinstance(params, CraneParameters):
            raise ParameterError("params", params, "must be a CraneParameters")
        self.workspace = workspace or Workspace()
        self.config = config
        self.params = params
        R, h = params.load_radius, params.load_height
        ws = self.workspace
        self.lower_bound = np.array([R, R, 0.0])
        self.upper_bound = np.array([ws.x_size - R, ws.y_size - R, ws.z_size - h])
        if np.any(self.upper_bound < self.lower_bound):
            raise ParameterError("workspace", ws, "too small for the load column")
        g = np.asarray(goal, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ParameterError("goal", goal, "must be a finite 3-vector [m]")
        if np.any(g < self.lower_bound - 1e-9) or np.any(g > self.upper_bound + 1e-9):
            raise ParameterError(
                "goal",
                tuple(g),
                f"outside the load's reachable box {tuple(self.lower_bound)}"
                f" .. {tuple(self.upper_bound)} [m]",
            )
        # keep G exact (0.35 - 0.03 != 0.32 in binary): widen the box by the rounding
        self.lower_bound = np.minimum(self.lower_bound, g)
        self.upper_bound = np.maximum(self.upper_bound, g)
        self.goal = g.copy()
        self.margin = config.margin(params)
        self._half_h = np.array([0.0, 0.0, 0.5 * h])
        self._unknown_h = (
            (ws.z_size if config.unknown_height is None else config.unknown_height)
            if config.unknown_as_obstacle
            else None
        )
        self._start0: np.ndarray | None = None
        if start is not None:
            st = np.asarray(start, dtype=float).ravel()
            if st.shape[0] not in (2, 3) or not np.all(np.isfinite(st)):
                raise ParameterError("start", start, "must be a finite 2- or 3-vector [m]")
            self._start0 = st[:2].copy()
        self._search = None
        if config.escape:
            self._search = CoarseSearch(
                self.lower_bound,
                self.upper_bound,
                self.goal,
                R,
                h,
                self.margin,
                dz=config.search_dz,
            )
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the current NP, the step count and the status."""
        self._step: PlanStep | None = None
        self._steps = 0
        self._best = math.inf
        self._best_at = 0
        self._terminal = False
        self._grid_state: np.ndarray | None = None
        self._grid_height: np.ndarray | None = None
        self._cost = math.inf
        self._start = None if self._start0 is None else self._start0.copy()
        self._eff_cache: tuple[tuple, HeightGrid] | None = None
        self._col_cache: tuple[tuple, tuple[np.ndarray, np.ndarray]] | None = None
        self._last_eff: HeightGrid | None = None
        self._look: np.ndarray | None = None
        self._t0: float | None = None
        self._now: float | None = None
        self._best_t: float | None = None

    def get_state(self) -> dict[str, Any]:
        """Return a deep copy of the whole mutable state (for FMU state saving)."""
        return copy.deepcopy(
            {
                "step": self._step,
                "steps": self._steps,
                "best": self._best,
                "best_at": self._best_at,
                "terminal": self._terminal,
                "grid_state": self._grid_state,
                "grid_height": self._grid_height,
                "cost": self._cost,
                "start": self._start,
                "look": self._look,
                "t0": self._t0,
                "now": self._now,
                "best_t": self._best_t,
            }
        )

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        try:
            s = copy.deepcopy(state)
            self._step = s["step"]
            self._steps = int(s["steps"])
            self._best = float(s["best"])
            self._best_at = int(s["best_at"])
            self._terminal = bool(s["terminal"])
            self._grid_state = s["grid_state"]
            self._grid_height = s["grid_height"]
            self._cost = float(s.get("cost", math.inf))
            self._start = s.get("start", self._start0)
            self._look = s.get("look")
            self._t0 = s.get("t0")
            self._now = s.get("now")
            self._best_t = s.get("best_t")
            self._eff_cache = None
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(
                "state", type(state).__name__, f"not a planner state ({exc})"
            ) from exc

    # ------------------------------------------------------------------ checks
    def _check_grid(self, grid: HeightGrid) -> None:
        if not isinstance(grid, HeightGrid):
            raise InputError("grid", type(grid).__name__, "must be a HeightGrid")
        if grid.workspace != self.workspace:
            raise InputError("grid", grid.workspace, "workspace differs from the planner's")

    # ------------------------------------------------------------------ one step
    def next_position(self, T: np.ndarray, grid: HeightGrid) -> PlanStep:
        """One application of eqs. (5)-(7): the next position from T (no history).

        Parameters
        ----------
        T : ndarray, shape (3,)
            Load position [m] (centre of the bottom face).
        grid : HeightGrid
            Recognised obstacles.

        Returns
        -------
        PlanStep
            Status ``REACHED`` (NP = G), ``TOO_CLOSE`` (NP = T) or ``MOVING``;
            never ``STUCK`` (that needs the history, see :meth:`update`).

        Notes
        -----
        Pure but for two caches: the point a steered sensor fan should look at
        (:meth:`fan_heading`) and the progress measure of the STUCK rules.
        """
        T = self._vec("T", T)
        self._search_ahead: np.ndarray | None = None
        step = self._next_position(T, grid)
        if self._search_ahead is not None:
            self._look = self._search_ahead
        else:
            s = step.np - T
            s[2] = 0.0
            n = math.hypot(s[0], s[1])
            if n < 1e-3:  # no horizontal step: look toward the goal
                s = self.goal - T
                s[2] = 0.0
                n = math.hypot(s[0], s[1])
            if n >= 1e-3:
                self._look = T + s * (self.config.fan_lookahead / n)
        return step

    def _next_position(self, T: np.ndarray, grid: HeightGrid) -> PlanStep:
        self._check_grid(grid)
        grid = self._effective(grid)
        self._last_eff = grid
        cfg = self.config
        G = self.goal
        to_goal = G - T
        dist_goal = math.sqrt(float(to_goal @ to_goal))
        gap, normal, obs = self._obstacles(T, grid)
        g_min = float(gap.min()) if gap.size else math.inf
        r_fc = min(g_min - self.margin, cfg.r_fc_max)
        self._cost = dist_goal
        if dist_goal < cfg.goal_tol:
            return PlanStep(G.copy(), PlanStatus.REACHED, r_fc, obs, "goal reached", 1)
        if g_min <= 0.0 or r_fc < -cfg.tracking_margin:
            return PlanStep(
                T.copy(),
                PlanStatus.TOO_CLOSE,
                r_fc,
                obs,
                f"load inside the safety margin: clearance {g_min:.4f} m < "
                f"{self.margin - cfg.tracking_margin:.4f} m (margin without tracking)",
                int(PlanReason.INSIDE_MARGIN),
            )
        code = int(PlanReason.STEP)
        note = ""
        if self._search is not None:
            res = self._search.subgoal(T, getattr(grid, "_guide", grid), cfg.fan_lookahead)
            self._search_ahead = res.ahead
            if res.subgoal is None:
                c4, why = self._stuck_code(
                    T,
                    int(PlanReason.NO_PATH),
                    f"no path to the goal on the known map ({res.reason}, margin "
                    f"{self.margin:.4f} m)",
                )
                return PlanStep(T.copy(), PlanStatus.STUCK, r_fc, obs, why, c4)
            self._cost = res.cost_to_go
            if float(np.linalg.norm(res.subgoal - G)) > 1e-9:
                G = res.subgoal
                to_goal = G - T
                dist_goal = math.sqrt(float(to_goal @ to_goal))
                code = int(PlanReason.SUBGOAL)
                note = f" toward subgoal ({G[0]:.3f}, {G[1]:.3f}, {G[2]:.3f})"
            if dist_goal < 1e-9:
                return PlanStep(
                    T.copy(),
                    PlanStatus.MOVING,
                    r_fc,
                    obs,
                    "at the subgoal",
                    int(PlanReason.HOLDING),
                )
        if r_fc >= cfg.slide_below or not cfg.slide:
            r = max(r_fc, 0.0)
            if dist_goal <= r:
                np_ = self._clip_step(T, G, r)
                return PlanStep(
                    np_, PlanStatus.MOVING, r_fc, obs, "goal inside the free sphere" + note, code
                )
            if obs is None or g_min > cfg.influence_range:
                np_ = self._clip_step(T, T + to_goal * (r / dist_goal), r)
                return PlanStep(
                    np_,
                    PlanStatus.MOVING,
                    r_fc,
                    None,
                    "no obstacle detected: step toward the goal" + note,
                    code,
                )
        c = T + self._half_h
        if obs is None or g_min > cfg.influence_range:
            d, O_used = to_goal, None
        else:
            d, _ = srinivas_direction(c, G + self._half_h, obs, cfg.C_o)
            O_used = obs
            if self._search is not None:
                nd = math.sqrt(float(d @ d))
                # the subgoal is in sight: a repulsion that turns the step by more
                # than 60 deg from it (goal next to an obstacle, local minimum) is
                # dropped and the step aims straight at the subgoal
                if nd < cfg.d_tol or float(d @ to_goal) < 0.5 * nd * dist_goal:
                    d = to_goal
                    note += " (repulsion dropped: subgoal in sight)"
        if r_fc < cfg.slide_below and cfg.slide:
            res2 = self._slide(T, d, to_goal, gap, normal, G)
            if res2 is None:
                return PlanStep(
                    T.copy(),
                    PlanStatus.MOVING,
                    r_fc,
                    O_used,
                    "no safe step: holding position",
                    int(PlanReason.HOLDING),
                )
            c2 = int(PlanReason.LOCAL_MINIMUM) if "escape" in res2[1] else code
            return PlanStep(res2[0], PlanStatus.MOVING, r_fc, O_used, res2[1] + note, c2)
        r = max(r_fc, 0.0)
        nd = math.sqrt(float(d @ d))
        if nd < cfg.d_tol:
            np_, side = self._escape(T, to_goal, r)
            return PlanStep(
                np_,
                PlanStatus.MOVING,
                r_fc,
                O_used,
                f"local minimum (|d| ~ 0): escape {side}",
                int(PlanReason.LOCAL_MINIMUM),
            )
        np_ = self._clip_step(T, T + d * (r / nd), r)
        return PlanStep(
            np_, PlanStatus.MOVING, r_fc, O_used, "Srinivas step, eqs. (5)-(7)" + note, code
        )

    # ------------------------------------------------------------------ on-line loop
    def _check_map(self, recognised: Any) -> None:
        self._check_grid(recognised)

    def _period(
        self, T: np.ndarray, v: float, grid: Any, P: np.ndarray, swinging: bool, t: Any
    ) -> PlanStep:
        """:meth:`update` after its checks: keep NP until arrival, then re-plan."""
        grid = self._effective(grid)
        cfg = self.config
        t_now = None if t is None else float(finite_input("t", t))
        if swinging:
            gap = self._contact_gap(T, grid)  # clearance(T, grid)[0]
            if gap <= 0.0:
                return self._finish(
                    PlanStep(
                        P.copy(),
                        PlanStatus.TOO_CLOSE,
                        gap - self.margin,
                        None,
                        f"the swinging load touches a recognised obstacle (gap {gap:.4f} m)",
                        int(PlanReason.LOAD_CONTACT),
                    )
                )
        if t_now is not None:
            late = self._time_rules(P, t_now)
            if late is not None:
                return late
        cur = self._step
        if cur is not None:
            rest_len = float(np.linalg.norm(P - cur.np))
            arrived = rest_len < cfg.arrive_tol and v < cfg.settle_speed
            if not arrived:
                if self._must_replan(P, cur, grid):
                    return self._plan(P, grid)
                if cfg.mode == 1 and rest_len < cfg.lookahead and cur.status == PlanStatus.MOVING:
                    ahead = self._plan_ahead(P, cur, grid)
                    if ahead is not None:
                        return ahead
                return cur
        return self._plan(P, grid)

    def _time_rules(self, P: np.ndarray, t: float) -> PlanStep | None:
        """STUCK by time (codes 12, 13) or None; starts the clocks at the first call."""
        cfg = self.config
        if self._t0 is None:
            self._t0 = t
        if self._best_t is None:
            self._best_t = t
        self._now = t
        code, why = 0, ""
        if 0.0 < cfg.time_limit < math.inf and t - self._t0 > cfg.time_limit:
            code = int(PlanReason.TIME_LIMIT)  # kept as 13 even beside unseen cells
            why = f"time_limit = {cfg.time_limit:g} s exceeded at t = {t:.2f} s"
        elif 0.0 < cfg.stuck_time < math.inf and t - self._best_t > cfg.stuck_time:
            code = int(PlanReason.NO_PROGRESS_TIME)
            why = (
                f"no progress: best distance to goal {self._best:.3f} m not improved by "
                f"{cfg.stuck_progress} m in {cfg.stuck_time:g} s (since t = {self._best_t:.2f} s)"
            )
            # as for the step rule: unseen cells that bound the way on are the reason
            code, why = self._stuck_code(P, code, why)
        if not code:
            return None
        r_fc = self._step.r_fc if self._step is not None else 0.0
        return self._finish(PlanStep(P.copy(), PlanStatus.STUCK, r_fc, None, why, code))

    def _plan(self, T: np.ndarray, grid: HeightGrid) -> PlanStep:
        self._grid_state = grid.state.copy()
        self._grid_height = grid.height.copy()
        step = self.next_position(T, grid)
        return self._commit(step, T)

    def _commit(self, step: PlanStep, T: np.ndarray) -> PlanStep:
        """Count a planning step, apply the STUCK rules and make it current."""
        cfg = self.config
        self._steps += 1
        if step.status != PlanStatus.MOVING:
            return self._finish(step)
        # progress: the distance to the goal from where this step was planned
        # (escape mode: the length of the coarse path, which a detour shortens)
        dist = self._cost
        if dist < self._best - cfg.stuck_progress:
            self._best = dist
            self._best_at = self._steps
            self._best_t = self._now
        if self._steps - self._best_at >= cfg.stuck_window:
            code, why = self._stuck_code(
                T,
                int(PlanReason.NO_PROGRESS),
                f"no progress: best distance to goal {self._best:.3f} m not improved by "
                f"{cfg.stuck_progress} m in {cfg.stuck_window} steps",
            )
            return self._finish(
                PlanStep(T.copy(), PlanStatus.STUCK, step.r_fc, step.obstacle, why, code)
            )
        if self._steps >= cfg.max_steps:
            code, why = self._stuck_code(
                T, int(PlanReason.MAX_STEPS), f"max_steps = {cfg.max_steps} exceeded"
            )
            return self._finish(
                PlanStep(T.copy(), PlanStatus.STUCK, step.r_fc, step.obstacle, why, code)
            )
        self._step = step
        return step
