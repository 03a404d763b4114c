"""Kinematic drives: the planner, the sensor model and the recognizer on an ideal trolley.

A fast stand-in for the co-simulation when only the planning and sensing
matter (tests, quick layout studies such as ``benchmarks/kinematic_layouts.py``):
no plant dynamics, no swing, no controller. Each period ``dt`` the sensor
reads at the trolley, the recognizer fuses the reading, the planner updates,
and the load moves straight toward the planner's NP by at most
``speed * dt`` horizontally and ``hoist_speed * dt`` vertically (both scaled
together, so it stays on the segment). The load hangs below the trolley
(no swing), so the trolley position is the load's X-Y. The true clearance of
the load column to every box is recorded after each move.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import positive
from .geometry import Box, cylinder_box_clearance
from .occupancy import OccupancyRecognizer
from .params import DEFAULT_PARAMETERS, CraneParameters
from .planner import PlannerConfig, PlanStatus, PlanStep, SrinivasPlanner
from .recognition import ObstacleRecognizer
from .route_policy import RouteConfig, RoutePlanner
from .uss import FanTurret, SensorConfig, UltrasonicArray

__all__ = ["DriveResult", "kinematic_drive", "kinematic_route_drive"]


@dataclass
class DriveResult:
    """Outcome of :func:`kinematic_drive`.

    Parameters
    ----------
    step : PlanStep
        The planner's last step (terminal unless ``timed_out``).
    min_clearance : float
        Smallest true clearance of the load column to a box over the drive [m]
        (negative: contact; ``inf`` without boxes).
    time : float
        Time at the end [s].
    timed_out : bool
        ``t_max`` was reached with the planner still moving.
    headings : list of float
        Fan bearing of every reading [rad].
    cpu_s : float
        Process time spent in recognition and planning [s].
    steps : int
        Planner periods run.
    """

    step: PlanStep
    min_clearance: float
    time: float
    timed_out: bool
    headings: list[float] = field(default_factory=list)
    cpu_s: float = 0.0
    steps: int = 0


def kinematic_drive(
    boxes: Sequence[Box],
    start: Sequence[float],
    goal: Sequence[float],
    planner: PlannerConfig | RouteConfig | None = None,
    sensor: SensorConfig | None = None,
    *,
    steer: bool | None = None,
    fan_rate: float = math.pi,
    speed: float = 0.1,
    hoist_speed: float = 0.05,
    dt: float = 0.05,
    t_max: float = 400.0,
    params: CraneParameters = DEFAULT_PARAMETERS,
) -> DriveResult:
    """Drive the load from ``start`` to ``goal`` with on-line sensing and planning.

    The planner configuration selects the mode: a :class:`PlannerConfig` (or
    None) drives the paper's :class:`SrinivasPlanner` on an
    :class:`ObstacleRecognizer`; a :class:`RouteConfig` the route mode, a
    :class:`~crane_cosim.crane_components.route_policy.RoutePlanner` fed by an
    :class:`~crane_cosim.crane_components.occupancy.OccupancyRecognizer`.

    Parameters
    ----------
    boxes : sequence of Box
        True obstacles [m].
    start, goal : sequence of float
        Load bottom-face centre at the start and the goal [m].
    planner : PlannerConfig or RouteConfig, optional
        Planner configuration (default: the paper's ``PlannerConfig()``).
    sensor : SensorConfig, optional
        Sensor configuration (default: the paper's fixed fan, no noise).
    steer : bool, optional
        Steer the fan through a :class:`~crane_cosim.crane_components.uss.FanTurret`
        with the planner's ``fan_heading`` (:meth:`SrinivasPlanner.fan_heading`;
        the route mode's looks toward the route's unknown cells). Default: False
        with a :class:`PlannerConfig`, True with a :class:`RouteConfig`.
    fan_rate : float
        Turret rate [rad/s].
    speed, hoist_speed : float
        Largest horizontal and vertical load speeds [m/s].
    dt : float
        Period of sensor, planner and motion [s].
    t_max : float
        Give up after this long [s] (``timed_out``).
    params : CraneParameters
        Load radius and height, rope length.

    Returns
    -------
    DriveResult
    """
    scfg = sensor or SensorConfig()
    target = np.asarray(goal, dtype=float)
    fuse: Callable[..., object]
    if isinstance(planner, RouteConfig):
        occ = OccupancyRecognizer(config=scfg, params=params)
        pl: object = RoutePlanner(target, config=planner, params=params, fine=occ.fine)

        def fuse(r: np.ndarray, x: float, y: float, h: float) -> OccupancyRecognizer:
            occ.update(r, x, y, h)
            return occ

        steer = True if steer is None else steer
    else:
        rec = ObstacleRecognizer(config=scfg, params=params)
        pl = SrinivasPlanner(target, config=planner or PlannerConfig(), params=params)
        fuse = rec.update
        steer = bool(steer)
    return _drive(
        boxes, start, scfg, pl, fuse, steer, fan_rate, speed, hoist_speed, dt, t_max, params
    )


def _drive(
    boxes: Sequence[Box],
    start: Sequence[float],
    scfg: SensorConfig,
    pl: object,
    fuse: Callable[..., object],
    steer: bool,
    fan_rate: float,
    speed: float,
    hoist_speed: float,
    dt: float,
    t_max: float,
    params: CraneParameters,
) -> DriveResult:
    """The drive loop: ``fuse(ranges, x, y, heading)`` returns what ``pl.update`` plans on."""
    import time

    for name, v in (("speed", speed), ("hoist_speed", hoist_speed), ("dt", dt)):
        positive(name, v)
    positive("t_max", t_max)
    arr = UltrasonicArray(boxes, config=scfg, params=params)
    turret = FanTurret(scfg.heading, fan_rate)
    R, h_load = params.load_radius, params.load_height
    T = np.asarray(start, dtype=float).copy()
    v, worst, t, cpu = 0.0, math.inf, 0.0, 0.0
    headings: list[float] = []
    for b in boxes:
        worst = min(worst, cylinder_box_clearance(T, R, h_load, b))
    step: PlanStep | None = None
    timed_out = True
    while t < t_max:
        h = turret.heading
        headings.append(h)
        r = arr.measure(T[0], T[1], h)
        c0 = time.process_time()
        m = fuse(r, T[0], T[1], h)
        step = pl.update(T, v, m, t=t)  # type: ignore[attr-defined]
        cpu += time.process_time() - c0
        if steer:
            turret.step(pl.fan_heading(T[0], T[1], h), dt)  # type: ignore[attr-defined]
        if step.status != PlanStatus.MOVING:
            timed_out = False
            break
        s = step.np - T
        k = min(
            1.0,
            speed * dt / max(math.hypot(s[0], s[1]), 1e-12),
            hoist_speed * dt / max(abs(s[2]), 1e-12),
        )
        T, v, t = T + k * s, (0.0 if k >= 1.0 else speed), t + dt
        for b in boxes:
            worst = min(worst, cylinder_box_clearance(T, R, h_load, b))
    assert step is not None  # t_max > 0: at least one period ran
    return DriveResult(step, worst, t, timed_out, headings, cpu, len(headings))


def kinematic_route_drive(
    boxes: Sequence[Box],
    start: Sequence[float],
    goal: Sequence[float],
    config: RouteConfig | None = None,
    sensor: SensorConfig | None = None,
    **motion: Any,
) -> DriveResult:
    """:func:`kinematic_drive` in the route mode (default ``RouteConfig()``).

    Parameters
    ----------
    boxes, start, goal, sensor
        As in :func:`kinematic_drive`.
    config : RouteConfig, optional
        Route-mode configuration (default: ``RouteConfig()``).
    **motion
        ``steer`` (default True), ``fan_rate``, ``speed``, ``hoist_speed``, ``dt``,
        ``t_max``, ``params``: as in :func:`kinematic_drive`.

    Returns
    -------
    DriveResult
    """
    return kinematic_drive(boxes, start, goal, config or RouteConfig(), sensor, **motion)
