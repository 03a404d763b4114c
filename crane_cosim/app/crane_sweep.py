"""The crane application of the sweeps: crane parameters, scenarios and summary columns.

:data:`APP` is the :class:`~crane_cosim.app.sweep_app.SweepApp` that ``crane-cosim
sweep`` uses (the default application, :data:`~crane_cosim.app.sweep_app.DEFAULT_APP`):

- the parameter names: every scalar :class:`~crane_cosim.app.scenario.CraneScenario`
  field, ``variant``, ``obstacles``, ``start``, ``goal``, ``weights`` (and
  ``weights.Q[k]``, ``weights.R``), ``layout_seed``, ``rope_length_error`` and
  ``"<instance>.<variable>"`` parameter bindings (:func:`scenario_for`);
- a run's system: the crane scenario of its parameters, written as an SSD that
  points at the four FMUs in the FMU folder, by default
  :func:`crane_cosim.app.resources.build_dir` (``fmus/build`` in a source checkout, the
  user cache of an installed package), built there on first use;
- the table's columns (:data:`FIGURES`: the crane transport summary), the
  ``success`` rule (the run's own verdict, issue 13) and the default plots;
- the default settle time :data:`SETTLE_AFTER_S`.
"""

from __future__ import annotations

import fcntl
import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from crane_cosim.crane_components.controller import CASE1, CASE2, LqrWeights
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.numbers import number

from .scenario import FMU_FILES, VARIANTS, CraneScenario
from .sweep_app import SweepApp

__all__ = ["APP", "FIGURES", "SETTLE_AFTER_S", "scenario_for"]

#: Figures copied from each run's ``summary.json`` into the sweep table.
FIGURES = (
    "ended",
    "planner_status",
    "reached_goal",
    "success",
    "outcome",
    "transport_time_s",
    "transport_time_strict_s",
    "max_swing_deg",
    "max_rope_angle_deg",
    "residual_swing_deg",
    "final_error_mm",
    "min_clearance_mm",
    "collisions",
    "bound_violations",
    "n_obstacles",
    "sim_time_s",
)
#: Default ``settle_after_s`` of a crane sweep [s]: as ``crane-cosim run
#: --settle-after`` asks (>= 3 s): the residual swing is measured from 2 s after
#: arrival (:func:`crane_cosim.app.summary.transport_summary`), and the run also waits for
#: the trolley to rest (:func:`crane_cosim.app.outcome.settled`), so a strict arrival is
#: judged on a record that ends at rest.
SETTLE_AFTER_S = 3.0


#: Scalar CraneScenario fields, with the type of their default (read from the
#: dataclass, so a new scalar field is sweepable without a change here).
_FIELDS: dict[str, type] = {
    f.name: type(f.default)
    for f in fields(CraneScenario)
    if f.name not in ("name", "obstacles", "start", "goal", "weights", "extra")
    and type(f.default) in (bool, int, float, str)
}
_INSTANCES = tuple(FMU_FILES)
_SPECIAL = ("variant", "obstacles", "start", "goal", "weights", "layout_seed", "rope_length_error")
_WEIGHT_RE = re.compile(r"^weights\.(Q\[([1-4])\]|R)$")
#: Keys of the ``[layout]`` table (:func:`crane_cosim.app.layouts.random_layout` arguments).
LAYOUT_KEYS = frozenset(
    ("n_boxes", "min_boxes", "max_boxes", "load_radius", "margin", "min_gap", "size", "path_spread")
)


def _num(what: str, v: Any, integer: bool = False) -> int | float:
    return number(v, what, integer=integer)


def check_name(name: str, where: str = "") -> None:
    """Refuse a parameter name a crane run does not know (:class:`~.errors.ConfigError`)."""
    if name in _FIELDS or name in _SPECIAL or _WEIGHT_RE.match(name):
        return
    inst, dot, var = name.partition(".")
    if dot and inst in _INSTANCES and var:
        return
    raise ConfigError(
        f"{where}unknown parameter {name!r}: expected a CraneScenario field "
        f"({', '.join(_FIELDS)}), one of {', '.join(_SPECIAL)}, 'weights.Q[1..4]', "
        f"'weights.R' or '<instance>.<variable>' with instance in {', '.join(_INSTANCES)}"
    )


def check_base(base: Mapping[str, Any], where: str = "") -> None:
    """Refuse an unknown ``base.variant``."""
    if "variant" in base and base["variant"] not in VARIANTS:
        raise ConfigError(
            f"{where}base.variant = {base['variant']!r}: expected one of {', '.join(VARIANTS)}"
        )


def _box(name: str, raw: Any) -> Box:
    if isinstance(raw, Box):
        return raw
    if isinstance(raw, Mapping):
        return Box(**{k: float(_num(f"{name}.{k}", v)) for k, v in raw.items()})
    if isinstance(raw, Sequence) and len(raw) == 5:
        return Box(*(float(_num(name, v)) for v in raw))
    raise ConfigError(
        f"{name}: a box is [x_min, x_max, y_min, y_max, height] or a table, got {raw!r}"
    )


def _triple(name: str, raw: Any) -> tuple[float, float, float]:
    if isinstance(raw, Sequence) and not isinstance(raw, str) and len(raw) == 3:
        return (float(_num(name, raw[0])), float(_num(name, raw[1])), float(_num(name, raw[2])))
    raise ConfigError(f"{name}: expected [x, y, z] in metres, got {raw!r}")


def scenario_for(
    params: Mapping[str, Any], name: str = "run", layout: Mapping[str, Any] | None = None
) -> CraneScenario:
    """The crane scenario of one set of sweep parameters.

    Parameters
    ----------
    params : mapping
        ``{parameter: value}``: ``variant`` (a paper variant name, default
        ``paper_2dof_case2``), CraneScenario fields (``stop_time``,
        ``sensor_noise_std``, ...), ``weights`` (``"case1"``/``"case2"`` or
        ``{Q = [...], R = ...}``), ``weights.Q[k]``, ``weights.R``,
        ``obstacles`` (list of ``[x_min, x_max, y_min, y_max, height]`` [m]),
        ``layout_seed`` (obstacles from :func:`crane_cosim.app.layouts.random_layout`),
        ``start``/``goal`` ``[x, y, z]`` [m], ``rope_length_error`` (plant
        ``L0`` minus the controller's design ``L0`` [m]) and
        ``"<instance>.<variable>"`` parameter bindings.
    name : str
        Scenario (system) name.
    layout : mapping, optional
        Keyword arguments of :func:`~crane_cosim.app.layouts.random_layout`.

    Returns
    -------
    CraneScenario

    Raises
    ------
    ConfigError
        An unknown parameter or a malformed value.
    ParameterError
        A value out of range (from the geometry and layout code).
    """
    variant = params.get("variant", "paper_2dof_case2")
    if variant not in VARIANTS:
        raise ConfigError(f"variant = {variant!r}: expected one of {', '.join(VARIANTS)}")
    sc = replace(VARIANTS[variant], name=name)
    changes: dict[str, Any] = {}
    extra: dict[str, Any] = dict(sc.extra or {})
    q = list(sc.weights.Q)
    r = float(sc.weights.R)
    for key, value in params.items():
        if key == "variant":
            continue
        if key in _FIELDS:
            kind = _FIELDS[key]
            if kind is bool and not isinstance(value, bool):
                raise ConfigError(f"{key}: expected true or false, got {value!r}")
            changes[key] = kind(_num(key, value, kind is int) if kind in (int, float) else value)
        elif key == "weights":
            if isinstance(value, str) and value.lower() in ("case1", "case2"):
                w = CASE1 if value.lower() == "case1" else CASE2
            elif isinstance(value, Mapping) and set(value) == {"Q", "R"}:
                w = LqrWeights(
                    Q=tuple(float(_num("weights.Q", v)) for v in value["Q"]),
                    R=float(_num("weights.R", value["R"])),
                )
            else:
                raise ConfigError(f"weights: expected 'case1', 'case2' or {{Q, R}}, got {value!r}")
            q, r = list(w.Q), float(w.R)
        elif m := _WEIGHT_RE.match(key):
            if m.group(2):
                q[int(m.group(2)) - 1] = float(_num(key, value))
            else:
                r = float(_num(key, value))
        elif key == "obstacles":
            if not isinstance(value, Sequence) or isinstance(value, str):
                raise ConfigError(f"obstacles: expected a list of boxes, got {value!r}")
            changes["obstacles"] = tuple(_box(f"obstacles[{i}]", b) for i, b in enumerate(value))
        elif key == "layout_seed":
            from .layouts import random_layout

            changes["obstacles"] = random_layout(int(value), **dict(layout or {}))
        elif key in ("start", "goal"):
            changes[key] = _triple(key, value)
        elif key == "rope_length_error":
            continue  # applied below, after every binding of controller.L0
        else:
            inst, dot, var = key.partition(".")
            if not dot or inst not in _INSTANCES or not var:
                check_name(key)
            extra[key] = value
    if "rope_length_error" in params:
        design = float(extra.get("controller.L0", DEFAULT_PARAMETERS.L0))
        extra["plant.L0"] = design + float(_num("rope_length_error", params["rope_length_error"]))
    changes["weights"] = LqrWeights(Q=tuple(q), R=r)  # type: ignore[arg-type]
    changes["extra"] = extra or None
    return replace(sc, **changes)


# ---------------------------------------------------------------------------
# The SweepApp hooks


def prepare(
    params: Mapping[str, Any],
    run_id: str,
    layout: Mapping[str, Any],
    run_dir: Path,
    fmu_dir: Path,
) -> dict[str, Any]:
    """Write the crane scenario of ``params`` into ``run_dir``; the run's ``n_obstacles``."""
    from .scenario import crane_system, write_scenario

    scenario = scenario_for(params, name=run_id, layout=layout)
    write_scenario(crane_system(scenario, fmu_dir), run_dir, fmu_dir)
    return {"n_obstacles": len(scenario.obstacles)}


def fmu_dir(given: str | None) -> Path:
    """``given``, else where ``crane-cosim run`` finds our FMUs."""
    if given:
        return Path(given)
    from .resources import build_dir

    return build_dir()


def ensure_fmus(folder: Path) -> None:
    """Build the four FMUs into ``folder`` if one is missing (once, under a file lock)."""
    if all((folder / f).exists() for f in FMU_FILES.values()):
        return
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".sweep-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not all((folder / f).exists() for f in FMU_FILES.values()):
            subprocess.run(
                [sys.executable, "-m", f"{__package__}.cli", "build", "--out", str(folder)],
                check=True,
                capture_output=True,
                timeout=600,
            )


def success(summary: Mapping[str, Any]) -> bool:
    """The run's own verdict (issue 13: strict arrival, no collision, no bound violation).

    Summaries from before it have none: arrived and no collision.
    """
    ok = summary.get("success")
    if ok is None:
        ok = bool(summary.get("reached_goal")) and not summary.get("collisions")
    return bool(ok)


def _numeric(v: Any) -> bool:
    if isinstance(v, bool):
        return True
    return isinstance(v, int | float) and v == v and abs(v) != float("inf")


def default_plots(
    varied: Sequence[str], rows: Sequence[Mapping[str, Any]]
) -> list[tuple[str, str, str | None]]:
    """Transport time and success rate against the first three numeric varied parameters."""
    xs = [k for k in varied if "seed" not in k and any(_numeric(r.get(k)) for r in rows)]
    if "layout_seed" in varied:
        xs.append("n_obstacles")
    return [(x, y, None) for x in xs[:3] for y in ("transport_time_s", "success_rate")]


APP = SweepApp(
    name="crane",
    check_name=check_name,
    check_base=check_base,
    layout_keys=LAYOUT_KEYS,
    prepare=prepare,
    fmu_dir=fmu_dir,
    ensure_fmus=ensure_fmus,
    figures=FIGURES,
    success=success,
    default_plots=default_plots,
    settle_after_s=SETTLE_AFTER_S,
)
