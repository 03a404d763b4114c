"""UltrasonicSensor.fmu: 7 ultrasonic range sensors on the trolley (core: crane_components.uss)."""

from __future__ import annotations

import math
from typing import Any

from crane_cosim.crane_components._checks import positive
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.uss import UltrasonicArray, turn_toward, wrap_angle
from crane_cosim.fmus._sensing import obstacles, sensor_config, sensor_vars, workspace
from crane_cosim.fmus._slave import CraneSlave, Var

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
        self.memo["rate"] = positive("fan_rate", p["fan_rate"])
        self.memo["steer"] = bool(p["fan_steering"])
        # the fan's bearing: a plain float, so that every state copy holds it
        self.memo["h"] = wrap_angle(p["heading"]) if self.memo["steer"] else float(p["heading"])
        x, y = self.values["x_t"], self.values["y_t"]  # the initial reading
        self.memo["r"] = (
            core.measure(x, y, self.memo["h"]) if self.memo["steer"] else core.measure(x, y)
        )
        return core

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        if not self.memo["steer"]:  # the paper's fixed fan: sampled at t, held until t + h
            self.memo["r"] = self.core.measure(u["x_t"], u["y_t"])
            return
        m = self.memo
        m["r"] = self.core.measure(u["x_t"], u["y_t"], m["h"])  # the bearing of this reading ...
        m["h_out"] = m["h"]
        m["h"] = turn_toward(m["h"], u["heading_cmd"], m["rate"], h)  # ... then the turn

    def read_outputs(self) -> dict[str, Any]:
        m = self.memo
        out = {n: float(r) for n, r in zip(_R, m["r"], strict=True)}
        out["fan_heading"] = float(m.get("h_out", m["h"]))
        return out
