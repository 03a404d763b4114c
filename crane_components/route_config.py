"""Tuning of the route mode (:class:`RouteConfig`, issue 13; docs/route_mode.md).

Kept apart from :mod:`crane_cosim.crane_components.route_policy` (the policy itself) and
:mod:`crane_cosim.crane_components.route_views` (viewpoints when held) so that each stays
short; :mod:`crane_cosim.crane_components.route_policy` re-exports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._checks import nonnegative, positive
from .errors import ParameterError
from .params import DEFAULT_PARAMETERS, CraneParameters

__all__ = ["RouteConfig"]


@dataclass(frozen=True)
class RouteConfig:
    """Tuning of the route mode (SI units).

    Parameters
    ----------
    swing_angle_max, tracking_margin, sensor_margin : float
        The margin as in :class:`~crane_cosim.crane_components.planner.PlannerConfig`:
        swing chord ``2 L0 sin(swing/2)`` + tracking + sensor [rad, m, m].
    wall_margin : float or None
        Clearance of the load's edge to the side walls [m]; None: swing chord + tracking.
    top_margin : float
        Clearance of the load's top below the workspace top while travelling [m]
        (the goal itself may be higher).
    step : float
        Longest horizontal distance to the next position [m].
    lookahead : float
        Hand-over: plan the next NP when the rest position is this close to NP [m]
        (0: stop-and-go).
    handover_margin : float
        Extra clearance of a hand-over NP's way [m] (the reference turns a corner).
    climb_ratio : float
        Hoist speed over trolley speed assumed in the way check (the hoist lags it).
    goal_tol, arrive_tol, settle_speed : float
        Goal reached / NP arrived: rest position within the tolerance [m] and
        trolley speed below ``settle_speed`` [m/s] (arrival only).
    fan_lookahead : float
        The steered fan looks this far along the route when all is known ahead [m].
    sense_range : float
        Unknown route points farther than this along the route are not looked for [m].
    view_min : float
        A next position keeps this horizontal distance from every route point
        whose surroundings are not yet known; the load backs off to it [m]
        (0.30: the cells within reach of such a point are then at least
        ``view_near`` away).
    view_by_height : bool
        ``view_min`` and ``view_near`` grow with what a route point needs seen:
        a point at planned height ``z`` needs its surroundings free below
        ``z - margin``, which the fan's steepest ray (depression + half the
        beam) reaches only from ``(mount height - (z - margin)) / tan(steepest)``
        away (0.21 m at the travel height, 0.35 m for a goal on the floor); the
        load keeps that far from such a point, backs off to it, and the fan
        looks at the first point beyond it (False: the fixed distances).
    shadow : float
        Unknown cells within this of a recognised column count as free in the
        guard map [m]: the beam-width shadow beside an obstacle's edge, which
        no cone containing the edge can look into. Precondition: no obstacle
        stands closer than this to another (0: off, every cell must be seen).
    hypothesis_cost : float
        Route cost factor per echo naming an unconfirmed hypothesis within
        reach of a node (such cells are free for the route, blocked for the
        guard): the route avoids well-supported echoes (0: off).
    descent_slope : float
        The load travels at the top limit and comes down to a lower goal over
        the last stretch, this many metres down per metre along [-].
    unknown_cost : float
        Route cost factor of nodes with unseen space within reach that would
        block the load at the top height (0: off).
    view_near : float
        The fan cannot see down to 0.26 m (what the load needs at the top of
        the workspace) closer than this to the trolley [m] (0.21, the steepest
        ray); it looks at the first unseen route point beyond it.
    start_zone, start_zone_height : float
        Start-zone precondition (guarded policy): unseen cells within
        ``start_zone`` of the start axis hold at most ``start_zone_height`` [m];
        cells within load radius + margin are free.
    viewpoints : bool
        A held load moves to viewpoints from which the fan is predicted to see
        the cells that hold it (:mod:`crane_cosim.crane_components.route_views`).
    fan_phases_deg : tuple of float
        Offsets added in turn (one per fan re-aim, every 0.2 s) to the steered
        fan's bearing toward unknown cells [deg]. ``(0,)``: a sensor's axis always
        points at the target. Offsets that are not multiples of the sensor
        spacing sweep the cones' boundaries across the target: a cone that
        just misses a tall edge looks into the band beside it.
    view_offsets_deg : tuple of float
        Fan headings a viewpoint candidate is tried with, relative to the bearing
        toward the holding cells [deg].
    held_step_min : float
        On the way to a viewpoint, the load turns to a step along the route only
        if it reaches at least this far horizontally (or is the goal or a hoist);
        shorter steps and back-offs do not interrupt it, no hand-over is planned,
        and only such steps let viewpoints already chosen be chosen again [m]
        (0: off, every way that opens is taken at once).
    every_candidate : bool
        When the ways to the (at most 8) spread candidates for the next position
        are all blocked in the guard map, the other route points ahead within
        ``step`` (at least 2 cm away) are tried too, farthest first: a chord that
        cuts a bend of the route may enter unseen space that the route itself
        keeps clear of. Not in a hand-over (the load goes on to its NP and
        plans from there) (False: only the spread candidates).
    level_first : bool
        When the way to a lower candidate fails only because the load is
        assumed to come down at once (space beside the way seen free only
        higher), the next position is the candidate's X-Y at the load's
        present height, provided that way and the candidate itself keep the
        margin: the load lowers where the route point's surroundings are known
        (False: such candidates are skipped).
    way_cells : bool
        When every route point ahead keeps the margin but the way to the nearest
        is blocked (cells beside the way seen free only higher than needed), those
        cells are the held load's holding cells: the fan looks at them and the
        viewpoints are chosen to see them (False: nothing is looked for).
    route_slack, tight_cost : float
        The route keeps ``route_slack`` more than the margin where it can [m]:
        route nodes within it cost ``tight_cost`` more per unit length [-]. A
        shortest route hugs convex corners at exactly the margin, and the
        straight way to a route point beyond such a corner then cuts inside
        the margin: the guard refuses every next position and the load is
        held in known space. 6 mm keeps the margin on chords of up to 6.7 cm
        around a corner. Narrow passages stay passable (0: off).
    unseen_time : float
        STUCK (code 11) when unseen space has held the load this long [s].
    stuck_time, time_limit : float
        Time rules as in the paper planner (codes 12, 13) [s]; 0 or inf: off.
    stuck_progress : float
        Advance along the route beyond the best so far that resets the stuck
        clock [m] (each period's decrease of the distance to go along the route
        the load followed; a replaced route counts neither way).
    """

    swing_angle_max: float = math.radians(2.0)
    tracking_margin: float = 0.01
    sensor_margin: float = 0.01
    wall_margin: float | None = None
    top_margin: float = 0.01
    step: float = 0.3
    lookahead: float = 0.1
    handover_margin: float = 0.02
    climb_ratio: float = 0.4
    goal_tol: float = 0.005
    arrive_tol: float = 0.005
    settle_speed: float = 0.01
    fan_lookahead: float = 0.43
    sense_range: float = 1.0
    view_min: float = 0.21
    view_by_height: bool = True
    shadow: float = 0.0
    hypothesis_cost: float = 0.2
    descent_slope: float = 1.0
    unknown_cost: float = 1.0
    view_near: float = 0.21
    start_zone: float = 0.25
    start_zone_height: float = 0.15
    viewpoints: bool = True
    fan_phases_deg: tuple[float, ...] = (0.0, 10.0, -10.0, 5.0, -5.0, 15.0, -15.0)
    view_offsets_deg: tuple[float, ...] = (0.0, -10.0, 10.0, -5.0, 5.0, -15.0, 15.0)
    held_step_min: float = 0.05
    every_candidate: bool = True
    level_first: bool = True
    way_cells: bool = True
    route_slack: float = 0.006
    tight_cost: float = 1.0
    unseen_time: float = 20.0
    stuck_time: float = 30.0
    time_limit: float = 300.0
    stuck_progress: float = 0.01

    def __post_init__(self) -> None:
        for name in ("step", "goal_tol", "arrive_tol", "settle_speed", "fan_lookahead"):
            positive(name, getattr(self, name))
        for name in (
            "tracking_margin",
            "sensor_margin",
            "top_margin",
            "lookahead",
            "handover_margin",
            "start_zone",
            "start_zone_height",
            "stuck_progress",
            "sense_range",
            "view_min",
            "view_near",
            "shadow",
            "hypothesis_cost",
            "descent_slope",
            "unknown_cost",
            "held_step_min",
            "route_slack",
            "tight_cost",
        ):
            nonnegative(name, getattr(self, name))
        positive("climb_ratio", self.climb_ratio)
        for name in ("fan_phases_deg", "view_offsets_deg"):
            v = getattr(self, name)
            if (
                not isinstance(v, tuple)
                or not v
                or not all(isinstance(a, (int, float)) and math.isfinite(a) for a in v)
            ):
                raise ParameterError(name, v, "must be a non-empty tuple of finite angles [deg]")
        a = nonnegative("swing_angle_max", self.swing_angle_max)
        if a >= 0.5 * math.pi:
            raise ParameterError("swing_angle_max", a, "must be < pi/2 rad")
        if self.wall_margin is not None:
            nonnegative("wall_margin", self.wall_margin)
        for name in ("unseen_time", "stuck_time", "time_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0.0:
                raise ParameterError(name, v, "must be >= 0 [s] (0 or inf: off)")

    def margin(self, params: CraneParameters = DEFAULT_PARAMETERS) -> float:
        """Clearance to every recognised column [m]: swing chord + tracking + sensor."""
        return self.swing(params) + self.tracking_margin + self.sensor_margin

    def swing(self, params: CraneParameters = DEFAULT_PARAMETERS) -> float:
        """Swing chord ``2 L0 sin(swing_angle_max / 2)`` [m]."""
        return 2.0 * params.L0 * math.sin(0.5 * self.swing_angle_max)

    def wall_clearance(self, params: CraneParameters = DEFAULT_PARAMETERS) -> float:
        """Clearance of the load's edge to the side walls [m]: ``wall_margin``, or
        swing chord + tracking when it is None."""
        if self.wall_margin is not None:
            return float(self.wall_margin)
        return self.swing(params) + self.tracking_margin
