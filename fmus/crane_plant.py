"""CranePlant.fmu: the 3-axis crane with a swinging load (core: crane_components.plant)."""

from __future__ import annotations

from typing import Any

from crane_cosim.crane_components.params import CraneParameters
from crane_cosim.crane_components.plant import CranePlant as PlantCore
from crane_cosim.fmus._common import crane_parameter_vars
from crane_cosim.fmus._slave import CraneSlave, Var

__all__ = ["CranePlant"]

_OUTPUTS = (  # name, unit, description; value references 100.. in this order
    ("x_t", "m", "trolley position along the girder (X)"),
    ("y_t", "m", "trolley (cart) position (Y)"),
    ("vx_t", "m/s", "trolley velocity X"),
    ("vy_t", "m/s", "trolley velocity Y"),
    ("alpha", "rad", "swing angle in X, positive when the load trails the trolley"),
    ("beta", "rad", "swing angle in Y, positive when the load trails the trolley"),
    ("dalpha", "rad/s", "swing rate in X"),
    ("dbeta", "rad/s", "swing rate in Y"),
    ("L", "m", "rope length, suspension point to load centre of mass"),
    ("x_load", "m", "load x (centre of its bottom face)"),
    ("y_load", "m", "load y (centre of its bottom face)"),
    ("z_load", "m", "load z (bottom face above the floor)"),
)

_NAMES = tuple(n for n, _, _ in _OUTPUTS)  # = the field order of the core's PlantOutputs


class CranePlant(CraneSlave):
    """FMI adapter of :class:`crane_cosim.crane_components.plant.CranePlant` (no physics here)."""

    DESCRIPTION = "Overhead crane: X/Y/Z velocity servos with a swinging load (eq. 12)"
    STEP_SIZE = 1e-3
    STOP_TIME = 40.0
    VARIABLES = (
        Var("u_x", 0, "Real", "input", 0.0, "V", "girder X servo voltage"),
        Var("u_y", 1, "Real", "input", 0.0, "V", "cart Y servo voltage"),
        Var("u_z", 2, "Real", "input", 0.0, "V", "hoist servo voltage (up > 0)"),
        *(Var(n, 100 + i, "Real", "output", None, u, d) for i, (n, u, d) in enumerate(_OUTPUTS)),
        *crane_parameter_vars(200),
        Var("linear", 230, "Boolean", "parameter", True, "", "true: eq. (12), constant-L swing"),
        Var("max_substep", 231, "Real", "parameter", 1e-3, "s", "longest RK4 sub-step (nonlinear)"),
    )

    def make_core(self, p: dict[str, Any]) -> PlantCore:
        params = CraneParameters(**{n: p[n] for n in CraneParameters.names()})
        return PlantCore(params, linear=p["linear"], max_substep=p["max_substep"])

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        self.core.step(h, u["u_x"], u["u_y"], u["u_z"])

    def read_outputs(self) -> dict[str, Any]:
        return dict(zip(_NAMES, self.core.output_values(), strict=True))
