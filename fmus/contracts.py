"""Write ``fmus/contracts/<Block>.json``: the contract a replacement FMU must meet, per block.

Generated from the same declarations (``VARIABLES`` of the adapters) that produce
the FMUs' ``modelDescription.xml`` and ``docs/interfaces.md``. Run
``python -m crane_cosim.fmus.contracts`` after changing a declaration or the required sets
below; a test checks that the committed files are up to date. The checker is
``crane_cosim.master.contracts`` (``crane-cosim validate FMU --against BLOCK``, ``--swap``).

Required or optional (the choice, stated in ``docs/interfaces.md``):

* **required**: every input and output that the paper scenarios connect, the
  planner's ``status`` (the run loop reads it), the parameters the paper scenarios
  set, and the obstacle slots 1 to 8 (the generated layouts use 1 to 4, the paper 2). A
  replacement without one of them is refused.
* **optional**: everything else: diagnostics (the controller's reference
  ``x_r``, ``y_r``, ``z_r``, ``vx_r``, ``vy_r``; the planner's ``r_fc``,
  ``reason_code``, ``sensor_faults``), the steered-fan signals of the beyond-paper
  scenario, the tuning parameters and the obstacle slots beyond 8 (a layout that
  sets one is refused by the parameter check). A replacement without one is reported and
  runs; what needs it is left out (``if_missing`` says what). A replacement that
  lacks an optional parameter must behave as with the contract's start value.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
from pathlib import Path
from typing import Any

from crane_cosim.fmus._slave import UNITS
from crane_cosim.fmus.build import ADAPTERS, HERE

__all__ = ["CONTRACT_DIR", "FORMAT", "OPTIONAL_EFFECT", "REQUIRED", "contract", "main", "render"]

CONTRACT_DIR = HERE / "contracts"
FORMAT = "crane-cosim-contract-1"

_OBSTACLES = "obstacle["
#: Obstacle slots 1.._REQUIRED_SLOTS are required (the generated layouts use 1 to 4, the paper 2);
#: the further slots are optional: a layout that sets one is refused by the
#: parameter check when the FMU lacks it.
_REQUIRED_SLOTS = 8
_RANGES_SENSOR = " ".join(f"r[{k}]" for k in range(1, 8))

#: Block -> names a replacement must have (plus every ``obstacle[...]`` parameter).
REQUIRED: dict[str, frozenset[str]] = {
    "CranePlant": frozenset(
        "u_x u_y u_z x_t y_t vx_t vy_t alpha beta dalpha dbeta L x_load y_load z_load "
        "linear x0 y0 z0".split()
    ),
    "UltrasonicSensor": frozenset(
        f"x_t y_t {_RANGES_SENSOR} obstacle_count noise_std dropout_prob seed".split()
    ),
    "PathPlanner": frozenset(
        f"{_RANGES_SENSOR} x_t y_t vx_t vy_t x_load y_load z_load x_n y_n z_n status "
        "x_g y_g z_g slide_below obstacle_count noise_std dropout_prob seed".split()
    ),
    "AntiSwayController": frozenset(
        "x_n y_n z_n x_t y_t vx_t vy_t alpha beta dalpha dbeta L z_load u_x u_y u_z "
        "Q[1] Q[2] Q[3] Q[4] R mode".split()
    ),
}

#: (block, variable) -> what the master leaves out when an optional output is missing.
OPTIONAL_EFFECT: dict[tuple[str, str], str] = {
    **{
        ("AntiSwayController", n): "the trajectory figures draw no reference curve; "
        "results.csv has no such column"
        for n in ("x_r", "y_r", "z_r")
    },
    ("PathPlanner", "reason_code"): "summary.json has no planner_reason_code / planner_reason",
    ("PathPlanner", "sensor_faults"): "summary.json has no sensor_faults",
    ("PathPlanner", "r_fc"): "results.csv has no such column",
    ("PathPlanner", "heading_cmd"): "no steered fan (scenarios that connect it are refused)",
    ("UltrasonicSensor", "fan_heading"): "no steered fan (scenarios that connect it are refused)",
}

#: (block or "*", variable) -> [min, max] the users of the block rely on (None: open).
_RANGES: dict[tuple[str, str], tuple[float | None, float | None]] = {
    ("*", "L"): (0.0, None),
    ("*", "alpha"): (-math.pi / 2, math.pi / 2),
    ("*", "beta"): (-math.pi / 2, math.pi / 2),
    ("PathPlanner", "status"): (0, 3),
    ("PathPlanner", "sensor_faults"): (0, 127),
    ("*", "dead_mask"): (0, 127),
    ("*", "obstacle_count"): (0, None),
    ("*", "dropout_prob"): (0.0, 1.0),
    ("*", "spurious_prob"): (0.0, 1.0),
    ("*", "noise_std"): (0.0, None),
    ("AntiSwayController", "mode"): (0, 1),
    ("AntiSwayController", "shaper"): (0, 4),
    ("PathPlanner", "mode"): (0, 1),
    ("PathPlanner", "unknown_policy"): (0, 1),
    **{("*", f"r[{k}]"): (0.0, None) for k in range(1, 8)},
}


def _range(block: str, name: str) -> list[float | None] | None:
    r = _RANGES.get((block, name)) or _RANGES.get(("*", name))
    return None if r is None else list(r)


def _unit(name: str) -> dict[str, Any] | None:
    if not name:
        return None
    base = {k: e for k, e in UNITS[name].items() if e}
    return {"name": name, "base": base, "factor": 1.0, "offset": 0.0}


def _start_text(v: Any) -> str:
    return str(v.start).lower() if isinstance(v.start, bool) else repr(v.start)


def _required(block: str, name: str, causality: str) -> bool:
    if causality == "calculatedParameter":
        return False
    if causality == "parameter" and name.startswith(_OBSTACLES):
        return int(name[len(_OBSTACLES) :].split("]")[0]) <= _REQUIRED_SLOTS
    return name in REQUIRED[block]


def contract(block: str) -> dict[str, Any]:
    """The contract of one block (``"CranePlant"``, ...) as a JSON-ready dict."""
    cls = getattr(importlib.import_module(f"fmus.{ADAPTERS[block]}"), block)
    names = {v.name for v in cls.VARIABLES}
    unknown = REQUIRED[block] - names
    if unknown:
        raise RuntimeError(f"{block}: REQUIRED names no declared variable: {sorted(unknown)}")
    variables = []
    for v in sorted(cls.VARIABLES, key=lambda v: v.vr):
        req = _required(block, v.name, v.causality)
        entry: dict[str, Any] = {
            "name": v.name,
            "required": req,
            "causality": v.causality,
            "variability": v.variability,
            "type": v.type,
            "unit": _unit(v.unit),
            "start": v.start,
            "range": _range(block, v.name),
            "description": v.description,
        }
        if not req:
            if v.causality == "parameter" and v.name.startswith(_OBSTACLES):
                effect = "layouts that use this slot are refused"
            elif v.causality == "parameter":
                effect = f"the block must behave as with {v.name} = {_start_text(v)}"
            else:
                effect = OPTIONAL_EFFECT.get((block, v.name), "results.csv has no such column")
                if v.causality == "input":
                    effect = f"the block must behave as with {v.name} held at {_start_text(v)}"
            entry["if_missing"] = effect
        variables.append(entry)
    return {
        "format": FORMAT,
        "block": block,
        "description": cls.DESCRIPTION,
        "reference_fmu": f"{block}.fmu",
        "default_experiment": {"step_size": cls.STEP_SIZE, "stop_time": cls.STOP_TIME},
        "unit_rule": "units compare by base-unit exponents, factor and offset; "
        "a different factor or offset is refused (the master does not convert)",
        "variables": variables,
    }


def render(block: str) -> str:
    """The text of ``fmus/contracts/<block>.json`` (one line per variable)."""
    c = contract(block)
    variables = c.pop("variables")
    head = json.dumps(c, indent=1)[:-2]  # without the closing "\n}"
    rows = ",\n".join("  " + json.dumps(v) for v in variables)
    return f'{head},\n "variables": [\n{rows}\n ]\n}}\n'


def main(argv: list[str] | None = None) -> int:
    """Write every block's contract into :data:`CONTRACT_DIR` (or the folder given)."""
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else CONTRACT_DIR
    out.mkdir(parents=True, exist_ok=True)
    for block in ADAPTERS:
        path = out / f"{block}.json"
        path.write_text(render(block), encoding="utf-8")
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
