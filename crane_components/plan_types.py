"""Results and tuning of the planners: status and reason codes, PlanStep, PlannerConfig.

The planners themselves are :class:`crane_components.planner.SrinivasPlanner`
and :class:`crane_components.route_policy.RoutePlanner`; both derive from
:class:`OnlinePlanner` (the on-line loop's input checks and latches). These
names are also importable from :mod:`crane_components.planner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from ._checks import nonnegative, positive
from .errors import InputError, ParameterError
from .params import DEFAULT_PARAMETERS, CraneParameters

__all__ = [
    "REASON_TEXT",
    "OnlinePlanner",
    "PlanReason",
    "PlanStatus",
    "PlanStep",
    "PlannerConfig",
]


class PlanStatus(IntEnum):
    """Planner status (an integer output of the planner FMU)."""

    MOVING = 0
    REACHED = 1
    STUCK = 2
    TOO_CLOSE = 3


class PlanReason(IntEnum):
    """Why the planner did what it did (the planner FMU's Integer ``reason_code``).

    Each member is its code with a short text (:attr:`text`, also
    :data:`REASON_TEXT`); the free-text :attr:`PlanStep.reason` adds the numbers.
    """

    text: str

    def __new__(cls, code: int, text: str) -> PlanReason:
        member = int.__new__(cls, code)
        member._value_ = code
        member.text = text
        return member

    STEP = 0, "moving: Srinivas / polytope step toward the goal"
    REACHED = 1, "goal reached"
    NO_PROGRESS = 2, "stuck: no progress toward the goal within stuck_window steps"
    MAX_STEPS = 3, "stuck: max_steps planning steps exceeded"
    NO_PATH = 4, "stuck: no path to the goal on the known map (coarse search)"
    INSIDE_MARGIN = 5, "stopped: the load is inside the safety margin of a recognised obstacle"
    LOAD_CONTACT = 6, "stopped: the swinging load touches a recognised obstacle"
    HOLDING = 7, "holding: no safe step from here (waiting for the map to change)"
    SUBGOAL = 8, "moving: step toward a subgoal of the coarse search (escape)"
    LOCAL_MINIMUM = 9, "moving: local-minimum escape step perpendicular to the goal direction"
    CONTINUOUS = 10, "moving: next position planned ahead while moving (continuous mode)"
    UNSEEN = (
        11,
        "stuck: the way on leads through space the sensors have not seen (guarded unknown)",
    )
    NO_PROGRESS_TIME = 12, "stuck: no progress toward the goal within stuck_time seconds"
    TIME_LIMIT = 13, "stuck: time_limit exceeded before the goal was reached"


#: Code -> short text (docs/results.md, "Beyond the paper", has the table).
REASON_TEXT: dict[int, str] = {int(r): r.text for r in PlanReason}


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


class OnlinePlanner:
    """What the on-line planners share: :meth:`update`'s checks, the plan count and latch.

    A subclass sets ``workspace``, ``goal``, ``_start``, ``_step``, ``_steps`` and
    ``_terminal`` and implements ``_check_map(recognised)`` (raises
    :class:`~crane_components.errors.InputError` for a map of the wrong kind) and
    ``_period(T, speed, recognised, P, swinging, t)`` (one planner period from the
    checked inputs, once neither a latched plan nor the goal answers: ``P`` is the
    position planned from, ``rest`` or ``T``; ``swinging``: ``rest`` was given).
    """

    workspace: Any
    config: Any
    goal: np.ndarray
    _look: np.ndarray | None
    _start: np.ndarray | None
    _step: PlanStep | None
    _steps: int
    _terminal: bool

    @property
    def steps(self) -> int:
        """Next positions planned so far."""
        return self._steps

    def update(
        self,
        T: np.ndarray,
        speed: float,
        recognised: Any,
        rest: np.ndarray | None = None,
        t: float | None = None,
    ) -> PlanStep:
        """One planner period (paper Fig. 5, stop-and-go): the current plan.

        Parameters
        ----------
        T : ndarray, shape (3,)
            Measured load position [m]; the next NP is planned from it.
        speed : float
            Measured speed of the crane [m/s] (>= 0): the trolley speed in the
            crane system.
        recognised : HeightGrid or OccupancyRecognizer
            What the planner plans on: the current recognised obstacles
            (:class:`SrinivasPlanner`: a HeightGrid) or the recognizer updated with
            this period's reading (:class:`RoutePlanner`).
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
            until ``reset()``.
        """
        T = self._vec("T", T)
        v = float(speed)
        if not math.isfinite(v) or v < 0.0:
            raise InputError("speed", speed, "must be finite and >= 0 [m/s]")
        self._check_map(recognised)
        P = T if rest is None else self._vec("rest", rest)
        if self._start is None:
            self._start = P[:2].copy()
        if self._terminal:
            assert self._step is not None
            return self._step
        if float(np.linalg.norm(P - self.goal)) < self.config.goal_tol:
            code = int(PlanReason.REACHED)
            return self._finish(
                PlanStep(self.goal.copy(), PlanStatus.REACHED, 0.0, None, "goal reached", code)
            )
        return self._period(T, v, recognised, P, rest is not None, t)

    def fan_heading(self, x_t: float, y_t: float, current: float) -> float:
        """Bearing a steered sensor fan should face [rad], in (-pi, pi].

        The fan looks at the look point of the last planning step:
        :class:`SrinivasPlanner` the point ``fan_lookahead`` along the way on
        (escape: along the coarse path, the cells the load will need next;
        otherwise along the step, or toward the goal when the step is vertical),
        :class:`RoutePlanner` the route's next unseen point or ``fan_lookahead``
        along the route.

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

    def _check_map(self, recognised: Any) -> None:
        raise NotImplementedError

    def _period(
        self, T: np.ndarray, v: float, recognised: Any, P: np.ndarray, swinging: bool, t: Any
    ) -> PlanStep:
        raise NotImplementedError

    def _vec(self, name: str, x: np.ndarray) -> np.ndarray:
        """``x`` as a finite 3-vector within 0.05 m of the workspace [m] (else InputError)."""
        a = np.asarray(x, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise InputError(name, x, "must be a finite 3-vector [m]")
        if not self.workspace.contains(a, tol=0.05):
            raise InputError(name, tuple(a), "more than 0.05 m outside the workspace [m]")
        return a

    def _finish(self, step: PlanStep) -> PlanStep:
        """Latch ``step`` as the terminal plan."""
        self._step = step
        self._terminal = True
        return step
