"""Declarations shared by the sensor and the planner: sensor config, workspace, obstacles."""

from __future__ import annotations

import math
from typing import Any

from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.uss import SensorConfig

from ._slave import Var

__all__ = [
    "N_SLOTS",
    "SENSOR_PARAMETERS",
    "obstacles",
    "sensor_config",
    "sensor_vars",
    "slot_vr",
    "workspace",
]

# ---- sensor configuration, workspace and obstacle slots (sensor and planner) -------
_SENSOR = SensorConfig()
#: (name, vr, type, start, unit, description) of the SensorConfig parameters (angles in rad).
_S, _H, _rad = _SENSOR, DEFAULT_PARAMETERS.suspension_height, math.radians
SENSOR_PARAMETERS: tuple[tuple[str, int, str, Any, str, str], ...] = (
    ("heading", 200, "Real", _S.heading, "rad", "bearing of the middle sensor, 0 = facing +x"),
    ("spacing", 201, "Real", _rad(_S.spacing_deg), "rad", "bearing step between sensors"),
    ("beam_width", 202, "Real", _rad(_S.beam_deg), "rad", "full cone angle of a sensor"),
    ("r_min", 203, "Real", _S.r_min, "m", "shortest range (nearer echoes read r_min)"),
    ("r_max", 204, "Real", _S.r_max, "m", "longest range; no echo or dropout reads r_max"),
    ("resolution", 205, "Real", _S.resolution, "m", "range quantisation step (0: off)"),
    ("noise_std", 206, "Real", _S.noise_std, "m", "standard deviation of range noise"),
    ("dropout_prob", 207, "Real", _S.dropout_prob, "", "probability that a reading is lost"),
    ("seed", 208, "Integer", _S.seed, "", "seed of the noise and dropout generator"),
    ("depression", 209, "Real", _rad(_S.depression_deg), "rad", "cone axis below horizontal"),
    ("mount_height", 210, "Real", _H, "m", "sensor height above the floor"),
    ("mount_offset", 211, "Real", _S.mount_offset, "m", "array offset ahead of the trolley axis"),
    (
        "spurious_prob",
        212,
        "Real",
        _S.spurious_prob,
        "",
        "probability of a spurious early echo per reading",
    ),
    ("dead_mask", 213, "Integer", _S.dead_mask, "", "bit k set: sensor k+1 is dead"),
)
WORKSPACE_PARAMETERS = (
    ("x_size", 220, "workspace extent in x"),
    ("y_size", 221, "workspace extent in y"),
    ("z_size", 222, "workspace extent in z"),
)
#: Obstacle slots of the sensor and the planner. Slots 1-8 keep their value
#: references 300 + 10 (k - 1) + j; slots 9-32 use 1000 + 10 (k - 9) + j (the
#: planner's own parameters occupy 400-599).
N_SLOTS = 32
_BOX_FIELDS = ("x_min", "x_max", "y_min", "y_max", "height")


def sensor_vars() -> tuple[Var, ...]:
    """Sensor-configuration, workspace and obstacle-slot parameter declarations."""
    ws = Workspace()
    out = [Var(n, vr, t, "parameter", s, u, d) for n, vr, t, s, u, d in SENSOR_PARAMETERS]
    out += [
        Var(n, vr, "Real", "parameter", getattr(ws, n), "m", d) for n, vr, d in WORKSPACE_PARAMETERS
    ]
    out.append(Var("obstacle_count", 230, "Integer", "parameter", 0, "", "obstacle slots in use"))
    for k in range(1, N_SLOTS + 1):
        for j, f in enumerate(_BOX_FIELDS):
            what = "top height" if f == "height" else f"footprint {f}"
            out.append(
                Var(
                    f"obstacle[{k}].{f}",
                    slot_vr(k, j),
                    "Real",
                    "parameter",
                    0.0,
                    "m",
                    f"obstacle slot {k}: {what}",
                )
            )
    return tuple(out)


def slot_vr(k: int, j: int) -> int:
    """Value reference of field ``j`` (x_min, x_max, y_min, y_max, height) of slot ``k``."""
    return 300 + 10 * (k - 1) + j if k <= 8 else 1000 + 10 * (k - 9) + j


def _deg(rad: float) -> float:
    """Radians -> degrees for the core, snapped to 1e-9 deg (radians(15) -> 15.0 exactly)."""
    return round(math.degrees(rad), 9)


#: SensorConfig fields that are FMU parameters of the same name and unit.
_AS_IS = (
    "heading",
    "r_min",
    "r_max",
    "resolution",
    "noise_std",
    "dropout_prob",
    "seed",
    "mount_height",
    "mount_offset",
    "spurious_prob",
    "dead_mask",
)


def sensor_config(p: dict[str, Any]) -> SensorConfig:
    """The core's SensorConfig (count 7) from the FMU parameter values ``p``."""
    angles = {"spacing_deg": "spacing", "beam_deg": "beam_width", "depression_deg": "depression"}
    return SensorConfig(
        count=7,
        **{field: _deg(p[name]) for field, name in angles.items()},
        **{name: p[name] for name in _AS_IS},
    )


def workspace(p: dict[str, Any]) -> Workspace:
    """The Workspace from the FMU parameter values."""
    return Workspace(p["x_size"], p["y_size"], p["z_size"])


def obstacles(p: dict[str, Any]) -> list[Box]:
    """The boxes in the first ``obstacle_count`` slots (ParameterError names the slot)."""
    n = p["obstacle_count"]
    if not 0 <= n <= N_SLOTS:
        raise ParameterError("obstacle_count", n, f"must be in 0..{N_SLOTS}")
    boxes = []
    for k in range(1, n + 1):
        try:
            boxes.append(Box(*(p[f"obstacle[{k}].{f}"] for f in _BOX_FIELDS)))
        except ParameterError as e:
            raise ParameterError(f"obstacle[{k}].{e.name}", e.value, e.reason) from None
    return boxes
