"""PathPlanner.fmu: obstacle recognition + on-line planner (paper: uss + planner; route mode)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.grid import MAX_GRID_CELLS, check_grid_size
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.crane_components.planner import (
    PlannerConfig,
    PlanStatus,
    SrinivasPlanner,
    grid_from_boxes,
)
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.route_config import RouteConfig
from crane_cosim.crane_components.route_policy import RoutePlanner  # eager: docs/performance.md
from crane_cosim.fmus._common import crane_parameter_vars
from crane_cosim.fmus._sensing import obstacles, sensor_config, sensor_vars, workspace
from crane_cosim.fmus._slave import CraneSlave, Var

__all__ = ["PathPlanner"]

_C = PlannerConfig()
_P = DEFAULT_PARAMETERS
_CONFIG = (  # PlannerConfig fields exposed: name, vr, type, unit, description
    ("C_o", 403, "Real", "m", "obstacle weight coefficient (paper: 300 mm)"),
    ("r_fc_max", 404, "Real", "m", "largest step (cap on the feasible-sphere radius)"),
    ("swing_angle_max", 405, "Real", "rad", "largest rope swing allowed (swing margin)"),
    ("tracking_margin", 406, "Real", "m", "allowed deviation from the segment T -> NP"),
    ("sensor_margin", 407, "Real", "m", "allowed error of the recognised obstacles"),
    ("goal_tol", 408, "Real", "m", "goal reached when |T - G| < goal_tol"),
    ("arrive_tol", 409, "Real", "m", "arrived at NP when |T - NP| < arrive_tol ..."),
    ("settle_speed", 410, "Real", "m/s", "... and the trolley speed is below this"),
    ("max_steps", 411, "Integer", "", "planning steps before giving up (STUCK)"),
    ("stuck_window", 412, "Integer", "", "STUCK without progress over this many steps"),
    ("stuck_progress", 413, "Real", "m", "progress required within stuck_window steps"),
    ("influence_range", 414, "Real", "m", "obstacles farther than this do not repel"),
    ("unknown_as_obstacle", 415, "Boolean", "", "treat unknown cells as obstacles"),
    ("slide", 416, "Boolean", "", "slide along obstacles when the sphere collapses"),
    ("slide_below", 419, "Real", "m", "sphere radius below which steps use the free polytope"),
    ("mode", 420, "Integer", "", "0 paper stop-and-go, 1 continuous (plan while moving)"),
    ("escape", 421, "Boolean", "", "steer by a coarse global search (local-minimum escape)"),
    ("lookahead", 422, "Real", "m", "continuous: plan the next NP this far before NP"),
    ("continuous_margin", 423, "Real", "m", "continuous: extra slack of the NP hand-over"),
    (
        "unknown_policy",
        424,
        "Integer",
        "",
        "0 unknown cells free (paper), 1 guarded: unknown = column as tall as could hide there",
    ),
    ("start_zone", 425, "Real", "m", "guarded: radius of the start zone around the start axis"),
    ("start_zone_height", 426, "Real", "m", "guarded: tallest obstacle allowed in the start zone"),
    ("fan_lookahead", 428, "Real", "m", "steered fan: look this far along the way on"),
    ("stuck_time", 429, "Real", "s", "STUCK (code 12) without progress for this long"),
    ("time_limit", 430, "Real", "s", "STUCK (code 13) when the goal is not reached by then"),
)
#: PlannerConfig fields that also tune the route mode (same meaning there)
_ROUTE_SHARED = (
    "swing_angle_max",
    "tracking_margin",
    "sensor_margin",
    "goal_tol",
    "arrive_tol",
    "settle_speed",
    "lookahead",
    "fan_lookahead",
    "start_zone",
    "start_zone_height",
    "stuck_time",
    "time_limit",
    "stuck_progress",
)
_RC = RouteConfig()
_R = tuple(f"r[{k}]" for k in range(1, 8))
_RI = tuple(enumerate(_R))
_POSE = (
    ("x_t", 10, "m", "trolley position X", _P.x0),
    ("y_t", 11, "m", "trolley position Y", _P.y0),
    ("vx_t", 12, "m/s", "trolley velocity X", 0.0),
    ("vy_t", 13, "m/s", "trolley velocity Y", 0.0),
    ("x_load", 14, "m", "load position x (bottom-face centre), T", _P.x0),
    ("y_load", 15, "m", "load position y, T", _P.y0),
    ("z_load", 16, "m", "load position z, T", _P.z0),
    ("fan_heading", 17, "rad", "bearing of the sensor fan for r[k] (when fan_steering)", 0.0),
)


class PathPlanner(CraneSlave):
    """FMI adapter of ObstacleRecognizer + SrinivasPlanner (no planning logic here)."""

    DESCRIPTION = "On-line 3-D Srinivas path planner with ultrasonic obstacle recognition"
    STEP_SIZE = 0.05
    STOP_TIME = 40.0
    VARIABLES = (
        *(
            Var(n, k, "Real", "input", 4.0, "m", f"range of sensor {k + 1}")
            for k, n in enumerate(_R)
        ),
        *(Var(n, vr, "Real", "input", s, u, d) for n, vr, u, d, s in _POSE),
        Var("x_n", 100, "Real", "output", None, "m", "next position NP, x"),
        Var("y_n", 101, "Real", "output", None, "m", "next position NP, y"),
        Var("z_n", 102, "Real", "output", None, "m", "next position NP, z"),
        Var(
            "status",
            103,
            "Integer",
            "output",
            None,
            "",
            "0 moving, 1 reached, 2 stuck, 3 close",
        ),
        Var("r_fc", 104, "Real", "output", None, "m", "radius of the feasible sphere used"),
        Var(
            "reason_code",
            105,
            "Integer",
            "output",
            None,
            "",
            "why: crane_components.planner.REASON_TEXT (0 step, 1 reached, 2 no progress, ...)",
        ),
        Var(
            "sensor_faults",
            106,
            "Integer",
            "output",
            None,
            "",
            "bit k: sensor k+1 silent for 1 s with the floor in range (dead or blind)",
        ),
        Var(
            "heading_cmd",
            107,
            "Real",
            "output",
            None,
            "rad",
            "bearing the sensor fan should face (fan_steering; else the parameter heading)",
        ),
        Var("x_g", 400, "Real", "parameter", 1.05, "m", "goal G, x (paper: 1050 mm)"),
        Var("y_g", 401, "Real", "parameter", 0.65, "m", "goal G, y (paper: 650 mm)"),
        Var("z_g", 402, "Real", "parameter", 0.32, "m", "goal G, z (paper: 320 mm)"),
        *(Var(n, vr, t, "parameter", getattr(_C, n), u, d) for n, vr, t, u, d in _CONFIG),
        Var("cell", 417, "Real", "parameter", 0.05, "m", "grid cell edge"),
        Var("known_map", 418, "Boolean", "parameter", False, "", "plan on the obstacle slots"),
        Var(
            "max_grid_cells",
            490,
            "Integer",
            "parameter",
            MAX_GRID_CELLS,
            "",
            "bound of the grid's cells, checked before it is built (raise it for a finer grid)",
        ),
        Var(
            "fan_steering",
            427,
            "Boolean",
            "parameter",
            False,
            "",
            "true: read r[k] at the input fan_heading and steer the fan (heading_cmd)",
        ),
        Var(
            "algorithm",
            431,
            "Integer",
            "parameter",
            0,
            "",
            "0 paper Srinivas planner (with mode/escape/guarded options), 1 route mode: "
            "occupancy recognition, global 3-D route search, active sensing (docs/route_mode.md)",
        ),
        Var("route_step", 432, "Real", "parameter", _RC.step, "m", "route mode: longest step"),
        Var(
            "route_shadow",
            433,
            "Real",
            "parameter",
            _RC.shadow,
            "m",
            "route mode: unseen band beside a recognised column taken as free",
        ),
        *crane_parameter_vars(500, ("L0", "load_radius", "load_height")),
        *sensor_vars(),
    )

    def make_core(self, p: dict[str, Any]) -> SrinivasPlanner | RoutePlanner:
        params = CraneParameters(**{n: p[n] for n in ("L0", "load_radius", "load_height")})
        ws = workspace(p)
        if p["algorithm"] not in (0, 1):
            raise ParameterError(
                "algorithm", p["algorithm"], "must be 0 (paper Srinivas) or 1 (route mode)"
            )
        self.memo["steer"] = bool(p["fan_steering"])
        self.memo["heading_cmd"] = float(p["heading"])
        self.memo["step"] = None
        self.memo["route"] = p["algorithm"] == 1
        if p["algorithm"] == 1:
            if p["known_map"]:
                raise ParameterError("known_map", True, "is not supported with algorithm = 1")
            rc = RouteConfig(
                step=p["route_step"],
                shadow=p["route_shadow"],
                **{n: p[n] for n in _ROUTE_SHARED},
            )
            rec = OccupancyRecognizer(ws, p["cell"], sensor_config(p), params)
            self.memo["recognizer"], self.memo["grid"] = rec, None
            goal = np.array([p["x_g"], p["y_g"], p["z_g"]])
            return RoutePlanner(goal, ws, rc, params, fine=rec.fine)
        if not 0 <= p["mode"] <= 1:
            raise ParameterError("mode", p["mode"], "must be 0 (stop-and-go) or 1 (continuous)")
        if not 0 <= p["unknown_policy"] <= 1:
            raise ParameterError(
                "unknown_policy", p["unknown_policy"], "must be 0 (free) or 1 (guarded)"
            )
        config = PlannerConfig(**{n: p[n] for n, *_ in _CONFIG})
        check_grid_size(ws, p["cell"], p["max_grid_cells"])  # before any array is allocated
        if p["known_map"]:
            self.memo["grid"] = grid_from_boxes(obstacles(p), ws, p["cell"])
            self.memo["recognizer"] = None
        else:
            rec = ObstacleRecognizer(ws, p["cell"], sensor_config(p), params)
            self.memo["recognizer"], self.memo["grid"] = rec, rec.grid
        self.memo["step"] = None
        self.memo["steer"] = bool(p["fan_steering"])
        self.memo["heading_cmd"] = float(p["heading"])
        # the guarded policy's start zone is centred where the load rests at the first step
        return SrinivasPlanner(np.array([p["x_g"], p["y_g"], p["z_g"]]), ws, config, params)

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        rec = self.memo["recognizer"]
        steer = self.memo["steer"]
        if self.memo["route"]:
            h_fan = u["fan_heading"] if steer else None
            rec.update(np.array([u[n] for n in _R]), u["x_t"], u["y_t"], h_fan)
            T = np.array([u["x_load"], u["y_load"], u["z_load"]])
            rest = np.array([u["x_t"], u["y_t"], u["z_load"]])
            speed = math.hypot(u["vx_t"], u["vy_t"])
            self.memo["step"] = self.core.update(T, speed, rec, rest, t)
            if steer:
                self.memo["heading_cmd"] = self.core.fan_heading(
                    u["x_t"], u["y_t"], u["fan_heading"]
                )
            return
        if rec is not None:
            h_fan = u["fan_heading"] if steer else None
            r = np.array([u[n] for n in _R])
            self.memo["grid"] = rec.update(r, u["x_t"], u["y_t"], h_fan)
        T = np.array([u["x_load"], u["y_load"], u["z_load"]])
        speed = math.hypot(u["vx_t"], u["vy_t"])
        rest = np.array([u["x_t"], u["y_t"], u["z_load"]])  # where the load hangs at rest
        self.memo["step"] = self.core.update(T, speed, self.memo["grid"], rest, t)
        if steer:
            self.memo["heading_cmd"] = self.core.fan_heading(u["x_t"], u["y_t"], u["fan_heading"])

    def read_outputs(self) -> dict[str, Any]:
        s = self.memo["step"]
        if s is None:  # before the first step: hold the load where it is
            v = self.values
            return dict(
                x_n=v["x_load"],
                y_n=v["y_load"],
                z_n=v["z_load"],
                status=0,
                r_fc=0.0,
                reason_code=0,
                sensor_faults=0,
                heading_cmd=self.memo["heading_cmd"],
            )
        x, y, z = (float(c) for c in s.np)
        rec = self.memo["recognizer"]
        faults = rec.silent_mask(20) if rec is not None else 0
        return dict(
            x_n=x,
            y_n=y,
            z_n=z,
            status=int(PlanStatus(s.status)),
            r_fc=float(s.r_fc),
            reason_code=int(s.code),
            sensor_faults=int(faults),
            heading_cmd=float(self.memo["heading_cmd"]),
        )

    def snapshot(self) -> Any:
        return self._get_fmu_state()  # whole copy: the recognizer's grid changes in place
