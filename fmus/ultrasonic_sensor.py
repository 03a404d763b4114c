"""UltrasonicSensor.fmu: 7 ultrasonic range sensors on the trolley (core: crane_components.uss)."""

from __future__ import annotations

import math
from typing import Any

from crane_components.params import DEFAULT_PARAMETERS
from crane_components.uss import FanTurret, UltrasonicArray
from fmus._sensing import obstacles, sensor_config, sensor_vars, workspace
from fmus._slave import CraneSlave, Var

__all__ = ["UltrasonicSensor"]

_R = tuple(f"r[{k}]" for k in range(1, 8))


class UltrasonicSensor(CraneSlave):
    """FMI adapter of :class:`crane_components.uss.UltrasonicArray` (no physics here)."""

    DESCRIPTION = "Seven ultrasonic range sensors (cone, first echo) on the crane trolley"
    STEP_SIZE = 0.05
    STOP_TIME = 40.0
    VARIABLES = (
        Var("x_t", 0, "Real", "input", DEFAULT_PARAMETERS.x0, "m", "trolley position X"),
        Var("y_t", 1, "Real", "input", DEFAULT_PARAMETERS.y0, "m", "trolley position Y"),
        Var(
            "heading_cmd",
            2,
            "Real",
            "input",
            0.0,
            "rad",
            "commanded fan bearing (used when fan_steering is true)",
        ),
        *(
            Var(
                n, 100 + k, "Real", "output", None, "m", f"range of sensor {k + 1}, r_max = no echo"
            )
            for k, n in enumerate(_R)
        ),
        Var(
            "fan_heading",
            107,
            "Real",
            "output",
            None,
            "rad",
            "bearing of the middle sensor for the ranges r[k] of this step",
        ),
        *sensor_vars(),
        Var(
            "fan_steering",
            214,
            "Boolean",
            "parameter",
            False,
            "",
            "false: fixed bearing `heading` (paper); true: turn toward heading_cmd",
        ),
        Var("fan_rate", 215, "Real", "parameter", math.pi, "rad/s", "largest fan turn rate"),
    )

    def make_core(self, p: dict[str, Any]) -> UltrasonicArray:
        core = UltrasonicArray(obstacles(p), workspace(p), sensor_config(p), DEFAULT_PARAMETERS)
        turret = FanTurret(p["heading"], p["fan_rate"])
        self.memo["turret"] = turret if p["fan_steering"] else None
        self.memo["h"] = turret.heading
        # initial reading
        self.memo["r"] = core.measure(self.values["x_t"], self.values["y_t"], turret.heading)
        return core

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        turret = self.memo["turret"]
        if turret is None:  # sampled at t, held until t + h
            self.memo["r"] = self.core.measure(u["x_t"], u["y_t"])
            return
        self.memo["h"] = turret.heading
        self.memo["r"] = self.core.measure(u["x_t"], u["y_t"], turret.heading)
        turret.step(u["heading_cmd"], h)  # the bearing of the next reading

    def read_outputs(self) -> dict[str, Any]:
        out = {n: float(r) for n, r in zip(_R, self.memo["r"], strict=True)}
        out["fan_heading"] = float(self.memo["h"])
        return out
