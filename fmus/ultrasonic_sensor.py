"""UltrasonicSensor.fmu: 7 ultrasonic range sensors on the trolley (core: crane_components.uss)."""

from __future__ import annotations

from typing import Any

from crane_components.params import DEFAULT_PARAMETERS
from crane_components.uss import UltrasonicArray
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
        *(
            Var(
                n, 100 + k, "Real", "output", None, "m", f"range of sensor {k + 1}, r_max = no echo"
            )
            for k, n in enumerate(_R)
        ),
        *sensor_vars(),
    )

    def make_core(self, p: dict[str, Any]) -> UltrasonicArray:
        core = UltrasonicArray(obstacles(p), workspace(p), sensor_config(p), DEFAULT_PARAMETERS)
        self.memo["r"] = core.measure(self.values["x_t"], self.values["y_t"])  # initial reading
        return core

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        self.memo["r"] = self.core.measure(u["x_t"], u["y_t"])  # sampled at t, held until t + h

    def read_outputs(self) -> dict[str, Any]:
        return {n: float(r) for n, r in zip(_R, self.memo["r"], strict=True)}
