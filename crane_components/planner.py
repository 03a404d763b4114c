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
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from ._checks import finite_input, nonnegative, positive
from .errors import InputError, ParameterError
from .geometry import Box, Workspace
from .grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from .params import DEFAULT_PARAMETERS, CraneParameters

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


class PlanStatus(IntEnum):
    """Planner status (an integer output of the planner FMU)."""

    MOVING = 0
    REACHED = 1
    STUCK = 2
    TOO_CLOSE = 3


class PlanReason(IntEnum):
    """Why the planner did what it did (the planner FMU's Integer ``reason_code``).

    The text of each code is :data:`REASON_TEXT`; the free-text
    :attr:`PlanStep.reason` adds the numbers.
    """

    STEP = 0
    REACHED = 1
    NO_PROGRESS = 2
    MAX_STEPS = 3
    NO_PATH = 4
    INSIDE_MARGIN = 5
    LOAD_CONTACT = 6
    HOLDING = 7
    SUBGOAL = 8
    LOCAL_MINIMUM = 9
    CONTINUOUS = 10
    UNSEEN = 11
    NO_PROGRESS_TIME = 12
    TIME_LIMIT = 13


#: Code -> short text (docs/results.md, "Beyond the paper", has the table).
REASON_TEXT: dict[int, str] = {
    0: "moving: Srinivas / polytope step toward the goal",
    1: "goal reached",
    2: "stuck: no progress toward the goal within stuck_window steps",
    3: "stuck: max_steps planning steps exceeded",
    4: "stuck: no path to the goal on the known map (coarse search)",
    5: "stopped: the load is inside the safety margin of a recognised obstacle",
    6: "stopped: the swinging load touches a recognised obstacle",
    7: "holding: no safe step from here (waiting for the map to change)",
    8: "moving: step toward a subgoal of the coarse search (escape)",
    9: "moving: local-minimum escape step perpendicular to the goal direction",
    10: "moving: next position planned ahead while moving (continuous mode)",
    11: "stuck: the way on leads through space the sensors have not seen (guarded unknown)",
    12: "stuck: no progress toward the goal within stuck_time seconds",
    13: "stuck: time_limit exceeded before the goal was reached",
}


@dataclass(frozen=True)
class PlanStep:
    """One planning result.

    Parameters
    ----------
    np : ndarray, shape (3,)
        Next position NP [m] (centre of the load's bottom face).
    status : PlanStatus
        Planner status after this step.
    r_fc : float
        Radius of the feasible sphere used [m] (clearance minus margin, capped at
        ``r_fc_max``); may be <= 0 when the status is ``TOO_CLOSE``.
    obstacle : ndarray, shape (3,), or None
        Obstacle point O used in eqs. (5)-(7) [m]; None when no obstacle was
        within the influence range.
    reason : str
        Short human-readable explanation of the decision.
    code : int
        The :class:`PlanReason` of the decision.
    """

    np: np.ndarray
    status: PlanStatus
    r_fc: float
    obstacle: np.ndarray | None
    reason: str
    code: int = 0


@dataclass(frozen=True)
class PlannerConfig:
    """Tuning of the Srinivas planner (SI units).

    Parameters
    ----------
    C_o : float
        Obstacle weight coefficient of eq. (9) [m] (paper: 300 mm). With
        ``P_o = C_o / D_ot`` the repulsive term ``P_o (O - T)`` has the constant
        length C_o.
    r_fc_max : float
        Largest step, i.e. cap on the feasible-sphere radius [m]. It bounds the
        step taken on partial knowledge (no obstacle seen): keep it below the
        distance ahead that the sensor fan has mapped.
    swing_angle_max : float
        Largest swing of the rope from the vertical that the controller allows
        [rad] (cone half-angle, alpha and beta combined). The swing margin is the
        chord ``2 L0 sin(swing_angle_max / 2)`` of the longest rope L0.
    tracking_margin : float
        Allowed deviation of the load from the straight segment T -> NP [m]
        (controller tracking error, overshoot at arrival).
    sensor_margin : float
        Allowed error of the recognised obstacle geometry [m] (range error,
        quantisation of the recognised heights).
    goal_tol : float
        The goal is reached when ``|P - G| < goal_tol`` [m], P the load's rest
        position (see :meth:`SrinivasPlanner.update`; T unless given).
    arrive_tol : float
        The load has arrived at NP when ``|P - NP| < arrive_tol`` [m] ...
    settle_speed : float
        ... and the crane's speed is below this value [m/s].
    max_steps : int
        Planning steps allowed before giving up (STUCK).
    stuck_window : int
        STUCK when the best distance to the goal has not improved by at least
        ``stuck_progress`` during this many planning steps.
    stuck_progress : float
        Progress required within ``stuck_window`` steps [m].
    influence_range : float
        Obstacles whose clearance to the load exceeds this distance are "not
        detected" for the direction (paper Fig. 5, step D: step toward the goal)
        [m]. They still bound the feasible sphere.
    unknown_as_obstacle : bool
        Treat unknown grid cells as obstacle columns of height ``unknown_height``
        (pessimistic). Default False: the paper plans on partial information,
        and the cells around the load's own start are never seen by a forward
        sensor fan.
    unknown_height : float or None
        Height of an unknown column [m]; None: the workspace height.
    d_tol : float
        ``|d|`` below this value [m] is a local minimum: take the perpendicular
        escape step instead of dividing by ``|d|``.
    replan_on_new_obstacle : bool
        While moving, re-plan at once when the grid has changed and the rest of
        the current segment is no longer inside the feasible sphere (paper:
        "NP is determined again when obstacle is recognized").
    slide : bool
        When the feasible sphere has collapsed (``r_fc < slide_below``), step
        inside the free polytope instead (sliding along the obstacle, see the
        docs). False: the paper's rule only (it creeps to a halt, then STUCK).
    slide_below : float
        Sphere radius below which sliding takes over [m]. Half-spaces whose
        slack is at most ``arrive_tol`` count as active (the step slides along
        them).
    min_step : float
        Shortest sliding step worth taking [m].
    mode : int
        0: the paper's stop-and-go (Fig. 5). 1: continuous, planning while
        moving: once the rest position is within ``lookahead`` of NP, the next
        NP is planned from the current NP (the point the reference is about to
        reach) and handed over at once, if both NPs lie inside the free
        polytope around the rest position with ``continuous_margin`` to spare;
        otherwise the step ends stop-and-go.
    lookahead : float
        Continuous mode: distance to NP at which the next NP is planned [m]
        (above the reference's braking distance plus its lag).
    continuous_margin : float
        Continuous mode: extra slack the hand-over must keep in the free
        polytope [m] (covers the corner the per-axis trapezoids cut or
        overshoot when the target moves).
    escape : bool
        Steer by a coarse global search (:class:`~crane_components.search.CoarseSearch`):
        the Srinivas step aims at the farthest visible point of the shortest
        lattice path instead of the goal, progress is measured on the path
        length, and "no path on the known map" ends the run as STUCK.
    search_dz : float
        Vertical lattice step of the coarse search [m].
    unknown_policy : int
        0: the paper's rule, unknown cells are free (or the constant columns of
        ``unknown_as_obstacle``). 1: guarded: an unknown cell is an obstacle
        column as tall as the tallest obstacle the sensor could have missed
        there (the grid's ``bound``: the lowest free ray recorded over the cell;
        the workspace height where no ray passed), except in the start zone
        (see ``start_zone``). The load then only moves through space seen to be
        free or above what could hide in unseen space; where that leaves no way
        on it stops as STUCK with reason code 11 (docs/model/planner.md,
        "Guarded unknown").
    start_zone : float
        Guarded policy: radius of the start zone around the load's start axis
        (X-Y) [m]. Unknown cells whose centre lies within it are columns of at
        most ``start_zone_height``; unknown cells that come within the load
        radius plus the margin of the start axis (the load's own pad) are free.
        Precondition: no obstacle in the pad cells, none taller than
        ``start_zone_height`` in the zone cells (the sensor fan cannot see the
        floor within 0.35 m of the trolley; ``crane_cosim.app.layouts.random_layout``
        keeps its boxes out accordingly).
    start_zone_height : float
        Guarded policy: the tallest obstacle allowed in the start zone [m]; the
        load hoists above it (plus the margin) before it leaves the pad.
    stuck_time : float
        STUCK (code 12; code 11 when unseen cells bound the way on) when the
        best distance to the goal (escape: the path length) has not improved by
        ``stuck_progress`` for this long [s]. Needs the time passed to
        :meth:`SrinivasPlanner.update`; 0 or ``inf``: off.
    time_limit : float
        STUCK (code 13) when the goal is not reached this long after the first
        timed :meth:`SrinivasPlanner.update` [s]; 0 or ``inf``: off.
    fan_lookahead : float
        Steered sensor fan: the fan looks at the point this far along the way
        on [m] (escape: along the coarse path; otherwise along the step
        direction). Default 0.43 m, the middle of the fan's floor footprint
        (:meth:`SrinivasPlanner.fan_heading`).
    """

    C_o: float = 0.3
    r_fc_max: float = 0.10
    swing_angle_max: float = math.radians(2.0)
    tracking_margin: float = 0.01
    sensor_margin: float = 0.01
    goal_tol: float = 0.005
    arrive_tol: float = 0.005
    settle_speed: float = 0.01
    max_steps: int = 500
    stuck_window: int = 40
    stuck_progress: float = 0.01
    influence_range: float = 0.3
    unknown_as_obstacle: bool = False
    unknown_height: float | None = None
    d_tol: float = 1e-6
    replan_on_new_obstacle: bool = True
    slide: bool = True
    slide_below: float = 0.02
    min_step: float = 1e-3
    mode: int = 0
    lookahead: float = 0.1
    continuous_margin: float = 0.02
    escape: bool = False
    search_dz: float = 0.04
    unknown_policy: int = 0
    start_zone: float = 0.25
    start_zone_height: float = 0.15
    stuck_time: float = 30.0
    time_limit: float = 300.0
    fan_lookahead: float = 0.43

    def __post_init__(self) -> None:
        nonnegative("C_o", self.C_o)
        for name in (
            "r_fc_max",
            "goal_tol",
            "arrive_tol",
            "settle_speed",
            "influence_range",
            "d_tol",
            "slide_below",
            "min_step",
            "lookahead",
            "search_dz",
        ):
            positive(name, getattr(self, name))
        for name in ("tracking_margin", "sensor_margin", "stuck_progress"):
            nonnegative(name, getattr(self, name))
        a = nonnegative("swing_angle_max", self.swing_angle_max)
        if a >= 0.5 * math.pi:
            raise ParameterError("swing_angle_max", self.swing_angle_max, "must be < pi/2 rad")
        for name in ("max_steps", "stuck_window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(name, v, "must be an integer >= 1")
        if self.unknown_height is not None:
            nonnegative("unknown_height", self.unknown_height)
        nonnegative("continuous_margin", self.continuous_margin)
        if isinstance(self.mode, bool) or self.mode not in (0, 1):
            raise ParameterError("mode", self.mode, "must be 0 (stop-and-go) or 1 (continuous)")
        if isinstance(self.unknown_policy, bool) or self.unknown_policy not in (0, 1):
            raise ParameterError(
                "unknown_policy", self.unknown_policy, "must be 0 (unknown = free) or 1 (guarded)"
            )
        if self.unknown_policy == 1 and self.unknown_as_obstacle:
            raise ParameterError(
                "unknown_as_obstacle", True, "cannot be combined with unknown_policy = 1"
            )
        nonnegative("start_zone", self.start_zone)
        nonnegative("start_zone_height", self.start_zone_height)
        for name in ("stuck_time", "time_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0.0:
                raise ParameterError(name, v, "must be >= 0 [s] (0 or inf: off)")
        positive("fan_lookahead", self.fan_lookahead)

    def margin(self, params: CraneParameters = DEFAULT_PARAMETERS) -> float:
        """Total safety margin subtracted from the load clearance [m].

        Swing chord ``2 L0 sin(swing_angle_max/2)`` + tracking + sensor margins.
        The load geometry is not part of it: the clearance is measured from the
        load column itself (see :func:`load_clearance`).
        """
        swing = 2.0 * params.L0 * math.sin(0.5 * self.swing_angle_max)
        return swing + self.tracking_margin + self.sensor_margin


# --------------------------------------------------------------------------- helpers


def grid_from_boxes(
    boxes: Sequence[Box], workspace: Workspace | None = None, cell: float = 0.05
) -> HeightGrid:
    """Rasterise box obstacles into a fully known :class:`HeightGrid`.

    A cell is ``OCCUPIED`` when a box overlaps its footprint with positive area
    (conservative: the columns contain the boxes); its height is the highest
    such box. Every other cell is ``FREE``. This is the "fully known map" mode.

    Parameters
    ----------
    boxes : sequence of Box
        The obstacles [m]; each must lie inside the workspace.
    workspace : Workspace, optional
        Defaults to the paper's 1.2 x 0.75 x 0.35 m.
    cell : float, optional
        Cell edge [m].
    """
    grid = HeightGrid(workspace, cell)
    grid.state[:] = FREE
    for k, b in enumerate(boxes):
        if not isinstance(b, Box):
            raise ParameterError(f"boxes[{k}]", b, "must be a Box")
        b.check_inside(grid.workspace)
        i0 = max(0, math.floor(b.x_min / grid.cell + 1e-9))
        i1 = min(grid.nx, math.ceil(b.x_max / grid.cell - 1e-9))
        j0 = max(0, math.floor(b.y_min / grid.cell + 1e-9))
        j1 = min(grid.ny, math.ceil(b.y_max / grid.cell - 1e-9))
        if i1 <= i0 or j1 <= j0:
            continue
        sub_h = grid.height[i0:i1, j0:j1]
        grid.height[i0:i1, j0:j1] = np.maximum(sub_h, b.height)
        grid.state[i0:i1, j0:j1] = OCCUPIED
    return grid


def load_clearance(
    T: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gap between the load column and each box [m], and the separation directions.

    The load is the vertical cylinder of ``radius`` and ``height`` whose bottom
    face is centred at ``T``. Where the two are apart the gap is their exact
    Euclidean distance (disc-to-rectangle distance combined with the vertical
    gap) and the direction is the unit vector from the box's nearest point to
    the load's nearest point; moving the load by ``s`` keeps its gap to that
    box at least ``gap + s . n`` (supporting half-space of a convex set). Where
    they overlap the gap is some value <= 0 (not a penetration depth).

    Parameters
    ----------
    T : ndarray, shape (3,)
        Centre of the load's bottom face [m].
    lower, upper : ndarray, shape (n, 3)
        Box corners [m].
    radius, height : float
        Load radius and height [m].

    Returns
    -------
    gap : ndarray, shape (n,)
        [m]
    normal : ndarray, shape (n, 3)
        Unit separation directions, obstacle -> load.
    """
    cx, cy, cz = float(T[0]), float(T[1]), float(T[2])
    ex = np.where(cx > upper[:, 0], cx - upper[:, 0], np.minimum(cx - lower[:, 0], 0.0))
    ey = np.where(cy > upper[:, 1], cy - upper[:, 1], np.minimum(cy - lower[:, 1], 0.0))
    rho = np.hypot(ex, ey)
    horiz = rho - radius
    above = cz - upper[:, 2]
    below = lower[:, 2] - (cz + height)
    vert = np.maximum(above, below)
    both = (horiz > 0.0) & (vert > 0.0)
    gap = np.where(both, np.hypot(horiz, vert), np.maximum(horiz, vert))
    # separation vector: horizontal part along (ex, ey), vertical part up or down
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(rho > 0.0, ex / rho, 0.0)
        uy = np.where(rho > 0.0, ey / rho, 0.0)
    h_part = np.where(horiz > 0.0, horiz, 0.0)
    v_sign = np.where(above >= below, 1.0, -1.0)
    v_part = np.where(vert > 0.0, vert, 0.0) * v_sign
    # overlapping pairs: push sideways if the axis is off the footprint, else up
    overlap = (horiz <= 0.0) & (vert <= 0.0)
    h_part = np.where(overlap & (rho > 0.0), 1.0, h_part)
    v_part = np.where(overlap & (rho == 0.0), 1.0, v_part)
    n = np.column_stack([h_part * ux, h_part * uy, v_part])
    nn = np.hypot(np.hypot(n[:, 0], n[:, 1]), n[:, 2])  # no underflow for tiny gaps
    n = n / np.where(nn > 0.0, nn, 1.0)[:, None]
    return gap, n


def srinivas_objective(
    N: np.ndarray,
    G: np.ndarray,
    O: np.ndarray,  # noqa: E741  (paper notation)
    P_o: float,
) -> np.ndarray:
    """Objective of eq. (1), ``F = D_gn^2 - P_o D_on^2`` [m^2], at points N.

    Parameters
    ----------
    N : ndarray, shape (3,) or (n, 3)
        Candidate next positions [m].
    G, O : ndarray, shape (3,)
        Goal and obstacle point [m].
    P_o : float
        Weight of eq. (9) (dimensionless).
    """
    N = np.asarray(N, dtype=float)
    dg = N - G
    do = N - O
    return np.sum(dg * dg, axis=-1) - P_o * np.sum(do * do, axis=-1)


def srinivas_direction(
    T: np.ndarray,
    G: np.ndarray,
    O: np.ndarray | None,  # noqa: E741  (paper notation)
    C_o: float,
) -> tuple[np.ndarray, float]:
    """The vector ``d`` of eqs. (5)-(8) and ``P_o`` of eq. (9).

    ``d = (G - T) - P_o (O - T)`` with ``P_o = C_o / |O - T|``; ``P_o = 0`` and
    ``d = G - T`` when ``O`` is None. ``NP = T + r d/|d|`` minimises eq. (1) on
    the sphere of radius r around T.

    Parameters
    ----------
    T, G : ndarray, shape (3,)
        Reference point of the load and the goal [m].
    O : ndarray, shape (3,), or None
        Obstacle point [m]; must differ from T.
    C_o : float
        Coefficient of eq. (9) [m].

    Returns
    -------
    d : ndarray, shape (3,)
        [m]
    P_o : float
        Dimensionless weight.
    """
    T = np.asarray(T, dtype=float)
    d = np.asarray(G, dtype=float) - T
    if O is None:
        return d, 0.0
    v = np.asarray(O, dtype=float) - T
    D_ot = math.sqrt(float(v @ v))
    if D_ot == 0.0:
        raise InputError("O", O, "obstacle point coincides with the load (D_ot = 0)")
    P_o = C_o / D_ot
    return d - P_o * v, P_o


# --------------------------------------------------------------------------- planner

_EZ = np.array([0.0, 0.0, 1.0])


class SrinivasPlanner:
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
        config: PlannerConfig = PlannerConfig(),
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
            from .search import CoarseSearch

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

    @property
    def steps(self) -> int:
        """Number of planning steps (NP computations) so far."""
        return self._steps

    @property
    def current(self) -> PlanStep | None:
        """The current plan (None before the first :meth:`update`)."""
        return self._step

    # ------------------------------------------------------------------ checks
    def _check_T(self, T: np.ndarray) -> np.ndarray:
        t = np.asarray(T, dtype=float)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InputError("T", T, "must be a finite 3-vector [m]")
        if not self.workspace.contains(t, tol=0.05):
            raise InputError("T", tuple(t), "more than 0.05 m outside the workspace [m]")
        return t

    def _check_grid(self, grid: HeightGrid) -> None:
        if not isinstance(grid, HeightGrid):
            raise InputError("grid", type(grid).__name__, "must be a HeightGrid")
        if grid.workspace != self.workspace:
            raise InputError("grid", grid.workspace, "workspace differs from the planner's")

    # ------------------------------------------------------------------ guarded unknown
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

    # ------------------------------------------------------------------ geometry
    def _obstacles(
        self, T: np.ndarray, grid: HeightGrid
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Gaps [m] and separation normals of the load to every obstacle column, and O."""
        lo, hi = grid.occupied_columns(self._unknown_h)
        if lo.shape[0] == 0:
            return np.zeros(0), np.zeros((0, 3)), None
        gap, n = load_clearance(T, lo, hi, self.params.load_radius, self.params.load_height)
        c = T + self._half_h
        q = np.clip(c, lo, hi)
        d2 = np.einsum("ij,ij->i", q - c, q - c)
        return gap, n, q[int(np.argmin(d2))].copy()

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
        T = self._check_T(T)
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
        T = self._check_T(T)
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

    def fan_heading(self, x_t: float, y_t: float, current: float) -> float:
        """Bearing a steered sensor fan should face [rad], in (-pi, pi].

        The fan looks at the point ``fan_lookahead`` along the way on, as
        planned at the last planning step (escape: along the coarse path, the
        cells the load will need next; otherwise along the step, or toward the
        goal when the step is vertical).

        Parameters
        ----------
        x_t, y_t : float
            Trolley position [m] (the fan's pivot).
        current : float
            The fan's present bearing [rad]: kept before the first plan and when
            the look point is above the trolley (within 1 cm horizontally).

        Returns
        -------
        float
            [rad]
        """
        look = self._look
        if look is None:
            return float(current)
        dx, dy = float(look[0]) - float(x_t), float(look[1]) - float(y_t)
        if math.hypot(dx, dy) < 0.01:
            return float(current)
        return math.atan2(dy, dx)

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
    def update(
        self,
        T: np.ndarray,
        speed: float,
        grid: HeightGrid,
        rest: np.ndarray | None = None,
        t: float | None = None,
    ) -> PlanStep:
        """On-line stop-and-go (paper Fig. 5): keep NP until arrival, then re-plan.

        Parameters
        ----------
        T : ndarray, shape (3,)
            Measured load position [m]; the next NP is planned from it.
        speed : float
            Measured speed of the crane [m/s] (>= 0): the trolley speed in the
            crane system.
        grid : HeightGrid
            Current recognised obstacles.
        rest : ndarray, shape (3,), optional
            Rest position of the load [m]: the suspension point's ``(x_t, y_t)``
            with the load height ``z``, where the load hangs once its swing has
            died out. When given, the next NP is planned from it and arrival at
            NP and at the goal is judged on it; the swing about it is what the
            swing margin covers, and T (the swinging load) is only checked for
            contact with a recognised obstacle (``TOO_CLOSE``). Two reasons: a
            swinging load passes through NP only twice per period (0.5 deg of
            swing moves it 5.7 mm on a 0.65 m rope; an undamped one, in
            feed-forward mode, may never stay within ``arrive_tol``), and a
            plan made from the swinging load feeds the swing back into the
            trolley command, which pumps an undamped swing up. Default: T
            (plan from the load itself).
        t : float, optional
            Time of the call [s]: enables the time rules ``stuck_time`` and
            ``time_limit`` (codes 12 and 13). Default: no time rules.

        Returns
        -------
        PlanStep
            The current plan. ``REACHED``, ``STUCK`` and ``TOO_CLOSE`` are latched
            until :meth:`reset`.
        """
        T = self._check_T(T)
        v = float(speed)
        if not math.isfinite(v) or v < 0.0:
            raise InputError("speed", speed, "must be finite and >= 0 [m/s]")
        self._check_grid(grid)
        P = T if rest is None else self._check_T(rest)
        if self._start is None:
            self._start = P[:2].copy()
        grid = self._effective(grid)
        if self._terminal:
            assert self._step is not None
            return self._step
        cfg = self.config
        if float(np.linalg.norm(P - self.goal)) < cfg.goal_tol:
            return self._finish(
                PlanStep(self.goal.copy(), PlanStatus.REACHED, 0.0, None, "goal reached", 1)
            )
        t_now = None if t is None else float(finite_input("t", t))
        if rest is not None:
            gap, _ = self.clearance(T, grid)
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

    def _finish(self, step: PlanStep) -> PlanStep:
        self._step = step
        self._terminal = True
        return step
