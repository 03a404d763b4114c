"""Parameter sweeps and Monte Carlo studies of crane scenarios on Dask.

A *sweep file* (TOML or JSON, see ``docs/sweeps.md``) names a base scenario and
the parameters to vary: grids (Cartesian products), zipped lists, explicit
cases and seeded random samples. :func:`expand` turns it into a list of
:class:`RunPoint`; :func:`sweep` runs them on a Dask cluster and gathers each
run's ``summary.json`` figures into one table, ``DIR/sweep.csv`` (and
``DIR/sweep.parquet`` when pyarrow is importable), plus PNG plots.

How a run executes (:func:`execute_run`, on a Dask worker):

1. build the :class:`~crane_cosim.app.scenario.CraneScenario` of the point and its
   :class:`~master.system.SystemSpec` (:func:`~master.scenario.crane_system`),
   and write its SSD into the run folder ``DIR/runs/<run id>/``;
2. run it with :func:`~crane_cosim.app.run.run_scenario` in another process: by default
   a *warm worker* of the Dask worker (:mod:`crane_cosim.app.warm`: one long-lived
   process per run in flight, each FMU extracted and instantiated once and
   ``fmi2Reset`` between runs), else (``RunTask.warm = False`` or a custom
   ``command``) a FRESH subprocess (``python -m crane_cosim.app.sweep --run-one
   RUN_DIR``). pythonfmu FMUs run inside the host interpreter, so a process
   never hosts two runs at once (a crash would kill the worker; a worker asked
   for a different FMU under a module name it has imported is replaced); the
   process is killed at the per-run time limit;
3. read the run's ``summary.json`` and return one table row.

Failures are rows, not exceptions: a run that fails (``status = "failed"``,
with the error) or exceeds its time limit (``status = "timeout"``) does not
stop the sweep. Each finished row is appended to the journal ``DIR/runs.jsonl``
as it arrives; a restarted sweep skips every run already in the journal, so an
interrupted sweep resumes where it stopped. Run ids are hashes of the run's
full parameters, so the same sweep file and seed always give the same runs and
the same table (apart from the wall-time columns).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from itertools import product
from pathlib import Path
from typing import Any

from crane_cosim.crane_components.controller import CASE1, CASE2, LqrWeights
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.numbers import json_loads, number
from crane_cosim.master.outdir import lock_folder

from .resources import ROOT
from .scenario import FMU_FILES, VARIANTS, CraneScenario

__all__ = [
    "FIGURES",
    "RunPoint",
    "RunTask",
    "SweepResult",
    "SweepSpec",
    "execute_run",
    "expand",
    "load_sweep",
    "main",
    "parse_sweep",
    "scenario_for",
    "sweep",
    "sweep_command",
]

BUILD_DIR = ROOT / "fmus" / "build"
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
#: Columns that differ between identical runs (everything else is reproducible).
WALL_COLUMNS = ("wall_time_s", "run_wall_time_s")
STATUSES = ("ok", "failed", "timeout")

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
_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")
_TOP_KEYS = {
    "name",
    "description",
    "seed",
    "base",
    "grid",
    "zip",
    "case",
    "random",
    "layout",
    "keep_runs",
    "run_plots",
    "timeout_s",
    "settle_after_s",
    "interval",
    "retry_failed",
    "plot",
}


# ---------------------------------------------------------------------------
# Sweep files


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep file.

    Parameters
    ----------
    name : str
        Sweep name (default output folder ``results/<name>``).
    base : dict
        Parameters shared by every run (``variant`` and any parameter name).
    grid : dict
        ``{parameter: [values]}``: every combination is run.
    zip : dict
        ``{parameter: [values]}`` of equal lengths, varied together.
    cases : list of dict
        Explicit points ``{parameter: value}``.
    random : dict
        ``{parameter: {distribution: arguments}}`` drawn per sample.
    samples : int
        Random samples per grid/zip/case point (1 without ``random``).
    seed : int
        Master seed of the random samples.
    layout : dict
        Keyword arguments of :func:`crane_cosim.app.layouts.random_layout` for
        ``layout_seed``.
    keep_runs : bool
        Keep each run's folder (results.csv, summary.json, SSD).
    run_plots : bool
        Write each kept run's PNG figures too.
    timeout_s : float
        Wall-time limit of one run [s].
    settle_after_s : float or None
        Stop a run this long [s] after the planner is done.
    interval : float or None
        Recording interval of each run's ``results.csv`` [s].
    retry_failed : bool
        On resume, rerun journaled failed and timed-out runs.
    plots : list of (str, str, str or None)
        ``(x, y, by)``: figure ``y`` against varied parameter ``x``, one line
        per value of parameter ``by`` (None: one line).
    source : Path or None
        The sweep file.
    """

    name: str = "sweep"
    base: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    zip: dict[str, list[Any]] = field(default_factory=dict)
    cases: list[dict[str, Any]] = field(default_factory=list)
    random: dict[str, dict[str, Any]] = field(default_factory=dict)
    samples: int = 1
    seed: int = 0
    layout: dict[str, Any] = field(default_factory=dict)
    keep_runs: bool = False
    run_plots: bool = False
    timeout_s: float = 600.0
    settle_after_s: float | None = 1.0
    interval: float | None = 0.01
    retry_failed: bool = False
    plots: list[tuple[str, str, str | None]] = field(default_factory=list)
    source: Path | None = None

    @property
    def varied(self) -> list[str]:
        """Names of the varied parameters, in file order (the table's columns)."""
        names: list[str] = []
        for group in (
            [k for c in self.cases for k in c],
            list(self.zip),
            list(self.grid),
            list(self.random),
        ):
            for k in group:
                if k not in names:
                    names.append(k)
        return names


def _where(src: Path | None) -> str:
    return f"{src}: " if src else ""


def _check_name(name: str, src: Path | None) -> None:
    if name in _FIELDS or name in _SPECIAL or _WEIGHT_RE.match(name):
        return
    inst, dot, var = name.partition(".")
    if dot and inst in _INSTANCES and var:
        return
    raise ConfigError(
        f"{_where(src)}unknown parameter {name!r}: expected a CraneScenario field "
        f"({', '.join(_FIELDS)}), one of {', '.join(_SPECIAL)}, 'weights.Q[1..4]', "
        f"'weights.R' or '<instance>.<variable>' with instance in {', '.join(_INSTANCES)}"
    )


def _values(name: str, raw: Any, src: Path | None) -> list[Any]:
    """A grid or zip entry as a list of values (lists, ranges, linspace, geomspace)."""
    if isinstance(raw, list):
        if not raw:
            raise ConfigError(f"{_where(src)}{name}: empty list of values")
        return raw
    if isinstance(raw, dict) and len(raw) == 1:
        ((kind, args),) = raw.items()
        if kind == "range" and isinstance(args, list) and 1 <= len(args) <= 3:
            vals: list[Any] = list(range(*(_num(f"{name}.range", a, True) for a in args)))
        elif kind in ("linspace", "geomspace") and isinstance(args, list) and len(args) == 3:
            a, b = (float(_num(f"{name}.{kind}", v)) for v in args[:2])
            n = int(_num(f"{name}.{kind}", args[2], True))
            if n < 1 or (kind == "geomspace" and (a <= 0 or b <= 0)):
                raise ConfigError(f"{_where(src)}{name}: bad {kind} {args!r}")
            if n == 1:
                vals = [a]
            elif kind == "linspace":
                vals = [a + (b - a) * k / (n - 1) for k in range(n)]
            else:
                vals = [a * (b / a) ** (k / (n - 1)) for k in range(n)]
        else:
            raise ConfigError(
                f"{_where(src)}{name}: expected a list, {{range = [start, stop, step]}}, "
                f"{{linspace = [a, b, n]}} or {{geomspace = [a, b, n]}}, got {raw!r}"
            )
        if not vals:
            raise ConfigError(f"{_where(src)}{name}: {raw!r} gives no values")
        return vals
    raise ConfigError(f"{_where(src)}{name}: expected a list of values, got {raw!r}")


def _check_distribution(name: str, raw: Any, src: Path | None) -> dict[str, Any]:
    if not (isinstance(raw, dict) and len(raw) == 1 and next(iter(raw)) in _DISTRIBUTIONS):
        raise ConfigError(
            f"{_where(src)}random.{name}: expected one of "
            + ", ".join(f"{{{d} = [...]}}" for d in _DISTRIBUTIONS)
            + f", got {raw!r}"
        )
    ((kind, args),) = raw.items()
    ok = isinstance(args, list) and (len(args) >= 1 if kind == "choice" else len(args) == 2)
    if ok and kind != "choice":
        a, b = (float(_num(f"random.{name}.{kind}", v, kind == "integers")) for v in args)
        ok = (
            (kind == "uniform" and a <= b)
            or (kind == "loguniform" and 0 < a <= b)
            or (kind == "normal" and b >= 0)
            or (kind == "integers" and int(a) < int(b))
        )
    if not ok:
        raise ConfigError(f"{_where(src)}random.{name}: bad arguments {args!r} for {kind}")
    return {kind: args}


def _num(what: str, v: Any, integer: bool = False) -> int | float:
    """A number of the sweep file (JSON / TOML grammar: a string such as "1_0" is refused)."""
    return number(v, what, integer=integer)


def _as_bool(src: Path | None, key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"{_where(src)}{key}: expected true or false, got {v!r}")
    return v


def _opt_float(src: Path | None, key: str, v: Any) -> float | None:
    if v is None or v is False:
        return None
    x = float(_num(f"{_where(src)}{key}", v))
    if not math.isfinite(x) or x <= 0:
        raise ConfigError(f"{_where(src)}{key}: expected a number > 0, got {v!r}")
    return x


def parse_sweep(data: Mapping[str, Any], source: Path | None = None) -> SweepSpec:
    """Check a sweep given as a mapping (the content of a sweep file).

    Parameters
    ----------
    data : mapping
        As read from TOML or JSON (see ``docs/sweeps.md``).
    source : Path, optional
        File name for error messages.

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        Unknown keys or parameters, malformed values or distributions.
    """
    src = source
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"{_where(src)}unknown keys {unknown}; allowed: {sorted(_TOP_KEYS)}")
    base = dict(data.get("base", {}))
    if "extra" in base:  # [base.extra] "plant.L0" = ... is allowed for readability
        extra = base.pop("extra")
        if not isinstance(extra, dict):
            raise ConfigError(f"{_where(src)}base.extra: expected a table")
        base.update(extra)
    for k in base:
        _check_name(k, src)
    if "variant" in base and base["variant"] not in VARIANTS:
        raise ConfigError(
            f"{_where(src)}base.variant = {base['variant']!r}: expected one of "
            f"{', '.join(VARIANTS)}"
        )
    grid = {k: _values(k, v, src) for k, v in dict(data.get("grid", {})).items()}
    zipped = {k: _values(k, v, src) for k, v in dict(data.get("zip", {})).items()}
    if len({len(v) for v in zipped.values()}) > 1:
        lengths = {k: len(v) for k, v in zipped.items()}
        raise ConfigError(f"{_where(src)}zip: lists of different lengths {lengths}")
    cases = data.get("case", [])
    if not isinstance(cases, list) or not all(isinstance(c, dict) for c in cases):
        raise ConfigError(f"{_where(src)}case: expected an array of tables ([[case]])")
    rnd = dict(data.get("random", {}))
    samples = rnd.pop("samples", 1)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise ConfigError(f"{_where(src)}random.samples: expected an integer >= 1, got {samples!r}")
    rnd = {k: _check_distribution(k, v, src) for k, v in rnd.items()}
    for k in [*grid, *zipped, *rnd, *(k for c in cases for k in c)]:
        _check_name(k, src)
    groups = [set(grid), set(zipped), set(rnd), {k for c in cases for k in c}]
    for i, a in enumerate(groups):
        for b in groups[i + 1 :]:
            if a & b:
                raise ConfigError(f"{_where(src)}{sorted(a & b)} varied in two sections")
    layout = dict(data.get("layout", {}))
    allowed = {
        "n_boxes",
        "min_boxes",
        "max_boxes",
        "load_radius",
        "margin",
        "min_gap",
        "size",
        "path_spread",
    }
    if set(layout) - allowed:
        raise ConfigError(f"{_where(src)}layout: unknown keys {sorted(set(layout) - allowed)}")
    plots = []
    for p in data.get("plot", []):
        if not isinstance(p, dict) or set(p) - {"x", "y", "by"} or "x" not in p or "y" not in p:
            raise ConfigError(
                f"{_where(src)}plot: expected tables with keys x, y (and by), got {p!r}"
            )
        plots.append((str(p["x"]), str(p["y"]), str(p["by"]) if "by" in p else None))
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f"{_where(src)}seed: expected an integer, got {seed!r}")
    timeout = _opt_float(src, "timeout_s", data.get("timeout_s", 600.0))
    return SweepSpec(
        name=str(data.get("name") or (source.stem if source else "sweep")),
        base=base,
        grid=grid,
        zip=zipped,
        cases=[dict(c) for c in cases],
        random=rnd,
        samples=samples,
        seed=seed,
        layout=layout,
        keep_runs=_as_bool(src, "keep_runs", data.get("keep_runs", False)),
        run_plots=_as_bool(src, "run_plots", data.get("run_plots", False)),
        timeout_s=timeout if timeout is not None else 600.0,
        settle_after_s=_opt_float(src, "settle_after_s", data.get("settle_after_s", 1.0)),
        interval=_opt_float(src, "interval", data.get("interval", 0.01)),
        retry_failed=_as_bool(src, "retry_failed", data.get("retry_failed", False)),
        plots=plots,
        source=source,
    )


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and check a sweep file (``.toml`` or ``.json``).

    Raises
    ------
    ConfigError
        The file is missing, unreadable or invalid (the message names it).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot be read ({exc.strerror or exc})") from exc
    try:
        if p.suffix.lower() == ".json":
            data = json_loads(raw)  # JSON numbers only: no NaN / Infinity
        else:
            data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not a valid sweep file ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a table at the top level")
    return parse_sweep(data, p)


# ---------------------------------------------------------------------------
# Expansion


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep.

    Parameters
    ----------
    index : int
        Position in the expansion (the table's order).
    run_id : str
        Stable id: a hash of the run's full parameters.
    varied : dict
        Values of the varied parameters.
    params : dict
        Base parameters updated with ``varied``: everything the run needs.
    sample : int
        Random sample number (0 without ``random``).
    """

    index: int
    run_id: str
    varied: dict[str, Any]
    params: dict[str, Any]
    sample: int = 0


def _draw(seed: int, sample: int, name: str, dist: Mapping[str, Any]) -> Any:
    """One seeded draw; independent per (sweep seed, sample, parameter)."""
    rng = random.Random(f"crane-cosim-sweep:{seed}:{sample}:{name}")
    ((kind, args),) = dist.items()
    if kind == "choice":
        return args[min(int(rng.random() * len(args)), len(args) - 1)]
    a, b = float(args[0]), float(args[1])
    if kind == "uniform":
        return a + (b - a) * rng.random()
    if kind == "loguniform":
        return a * (b / a) ** rng.random()
    if kind == "normal":
        return rng.gauss(a, b)
    lo, hi = int(args[0]), int(args[1])
    return min(lo + int(rng.random() * (hi - lo)), hi - 1)


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def expand(spec: SweepSpec) -> list[RunPoint]:
    """Every run of a sweep, in a fixed order.

    Cases (outermost), then the zipped lists, then the grid (last key fastest),
    then the random samples (innermost). Sample ``k`` draws the same values at
    every grid point (common random numbers), so differences between grid
    points are not blurred by different draws.

    Parameters
    ----------
    spec : SweepSpec

    Returns
    -------
    list of RunPoint
    """
    cases = spec.cases or [{}]
    n_zip = len(next(iter(spec.zip.values()))) if spec.zip else 1
    zips = [{k: v[i] for k, v in spec.zip.items()} for i in range(n_zip)]
    keys = list(spec.grid)
    grid = [dict(zip(keys, combo, strict=True)) for combo in product(*spec.grid.values())]
    samples = spec.samples if spec.random else 1
    options = {
        "layout": spec.layout,
        "settle_after_s": spec.settle_after_s,
        "interval": spec.interval,
    }
    points: list[RunPoint] = []
    seen: dict[str, int] = {}
    for case in cases:
        for z in zips:
            for g in grid:
                for s in range(samples):
                    varied = {**case, **z, **g}
                    for name, dist in spec.random.items():
                        varied[name] = _draw(spec.seed, s, name, dist)
                    params = {**spec.base, **varied}
                    key: dict[str, Any] = {"params": params, "options": options}
                    if spec.random:
                        key["sample"] = s
                    digest = hashlib.sha256(_canonical(key).encode()).hexdigest()[:12]
                    seen[digest] = seen.get(digest, 0) + 1
                    run_id = digest if seen[digest] == 1 else f"{digest}-{seen[digest]}"
                    ordered = {k: varied[k] for k in spec.varied if k in varied}
                    points.append(RunPoint(len(points), run_id, ordered, params, s))
    return points


# ---------------------------------------------------------------------------
# Building a run's scenario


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
                _check_name(key, None)
            extra[key] = value
    if "rope_length_error" in params:
        design = float(extra.get("controller.L0", DEFAULT_PARAMETERS.L0))
        extra["plant.L0"] = design + float(_num("rope_length_error", params["rope_length_error"]))
    changes["weights"] = LqrWeights(Q=tuple(q), R=r)  # type: ignore[arg-type]
    changes["extra"] = extra or None
    return replace(sc, **changes)


# ---------------------------------------------------------------------------
# One run, on a worker


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to execute one run (picklable).

    Parameters
    ----------
    point : RunPoint
    run_dir : str
        The run folder (created, and deleted afterwards unless ``keep``).
    layout : dict
        :func:`~crane_cosim.app.layouts.random_layout` keyword arguments.
    timeout_s : float
        Wall-time limit of the run's subprocess [s].
    settle_after_s, interval : float or None
        :class:`~crane_cosim.master.run.RunOptions` of the run.
    keep : bool
        Keep the run folder.
    plots : bool
        Write the run's PNG figures (only useful with ``keep``).
    command : tuple of str, optional
        Command that runs a prepared run folder (its path is appended);
        default ``(<worker python>, "-m", "crane_cosim.app.sweep", "--run-one")``.
    fmu_dir : str, optional
        Folder of the four FMUs on the worker (default ``fmus/build``).
    warm : bool
        Without ``command``: run in a warm worker of this process
        (:func:`crane_cosim.app.warm.shared_pool`: FMUs loaded once, reset between
        runs) instead of a fresh ``--run-one`` subprocess. Same results.
    """

    point: RunPoint
    run_dir: str
    layout: dict[str, Any] = field(default_factory=dict)
    timeout_s: float = 600.0
    settle_after_s: float | None = 1.0
    interval: float | None = 0.01
    keep: bool = False
    plots: bool = False
    command: tuple[str, ...] | None = None
    fmu_dir: str | None = None
    warm: bool = True


def _ensure_fmus(fmu_dir: Path) -> None:
    """Build the four FMUs into ``fmu_dir`` if one is missing (once, under a file lock)."""
    if all((fmu_dir / f).exists() for f in FMU_FILES.values()):
        return
    fmu_dir.mkdir(parents=True, exist_ok=True)
    with open(fmu_dir / ".sweep-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not all((fmu_dir / f).exists() for f in FMU_FILES.values()):
            subprocess.run(
                [sys.executable, "-m", "crane_cosim.app.cli", "build", "--out", str(fmu_dir)],
                check=True,
                capture_output=True,
                timeout=600,
            )


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:500] if lines else ""


def _row(point: RunPoint, status: str, error: str = "", **values: Any) -> dict[str, Any]:
    return {
        "run": point.run_id,
        "index": point.index,
        "sample": point.sample,
        "varied": point.varied,
        "status": status,
        "error": error,
        **values,
    }


def _run_fresh(task: RunTask, run_dir: Path) -> tuple[int | None, str]:
    """Run a prepared run folder in a fresh subprocess: (exit code or None on timeout, stderr)."""
    default = (sys.executable, "-m", "crane_cosim.app.sweep", "--run-one")
    cmd = [*(task.command or default), str(run_dir)]
    tmp = run_dir / "tmp"
    tmp.mkdir(exist_ok=True)
    env = {
        **os.environ,
        "TMPDIR": str(tmp),
        "CRANE_SWEEP_PARENT": str(os.getpid()),
    }  # FMU extraction dies with the run folder
    with subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    ) as proc:
        try:
            _, err = proc.communicate(timeout=task.timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return None, ""
    return proc.returncode, err


def execute_run(task: RunTask) -> dict[str, Any]:
    """Execute one run in a warm worker or a fresh subprocess and return its table row.

    Never raises for a failing run: the row's ``status`` is ``"ok"``,
    ``"failed"`` (with ``error``) or ``"timeout"``.

    Parameters
    ----------
    task : RunTask

    Returns
    -------
    dict
        ``run``, ``index``, ``sample``, ``varied``, ``status``, ``error``, the
        :data:`FIGURES` and ``wall_time_s`` (the whole task) and
        ``run_wall_time_s`` (the simulation, from ``summary.json``) [s].
    """
    from .scenario import crane_system, write_scenario

    t0 = time.perf_counter()
    point = task.point
    run_dir = Path(task.run_dir)
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(task.fmu_dir) if task.fmu_dir else BUILD_DIR
    try:
        try:
            scenario = scenario_for(point.params, name=point.run_id, layout=task.layout)
            spec = crane_system(scenario, fmu_dir)
            write_scenario(spec, run_dir, fmu_dir)
            (run_dir / "run.json").write_text(
                json.dumps(
                    {
                        "settle_after_s": task.settle_after_s,
                        "interval": task.interval,
                        "plots": task.plots,
                        "params": point.params,
                        "n_obstacles": len(scenario.obstacles),
                    },
                    indent=2,
                    default=str,
                )
            )
            if task.command is None:
                _ensure_fmus(fmu_dir)
        except Exception as exc:  # a bad point is a failed row, never a crash
            return _row(
                point,
                "failed",
                f"scenario: {type(exc).__name__}: {exc}",
                wall_time_s=time.perf_counter() - t0,
            )
        if task.command is None and task.warm:
            from .warm import shared_pool

            res = shared_pool().run(run_dir, task.timeout_s)
            returncode, err = res.returncode, res.stderr
        else:
            returncode, err = _run_fresh(task, run_dir)
        if returncode is None:
            return _row(
                point,
                "timeout",
                f"no result after {task.timeout_s:g} s (killed)",
                wall_time_s=time.perf_counter() - t0,
            )
        summary_path = run_dir / "summary.json"
        summary: dict[str, Any] = {}
        if summary_path.exists():
            try:
                summary = json.loads(summary_path.read_text())
            except json.JSONDecodeError:
                summary = {}
        figures = {k: summary.get(k) for k in FIGURES}
        if summary:
            # the run's own verdict (issue 13: strict arrival, no collision, no bound
            # violation); summaries from before it: arrived and no collision
            success = summary.get("success")
            if success is None:
                success = bool(summary.get("reached_goal")) and not summary.get("collisions")
            figures["success"] = bool(success)
        try:
            figures["n_obstacles"] = json.loads((run_dir / "run.json").read_text())["n_obstacles"]
        except (OSError, KeyError, json.JSONDecodeError):
            figures["n_obstacles"] = None
        values = {
            **figures,
            "wall_time_s": time.perf_counter() - t0,
            "run_wall_time_s": summary.get("wall_time_s"),
        }
        if returncode != 0 or not summary or summary.get("ended") == "error":
            reason = summary.get("error") or _last_line(err) or f"exit code {returncode}"
            return _row(point, "failed", str(reason), **values)
        return _row(point, "ok", **values)
    finally:
        if not task.keep:
            shutil.rmtree(run_dir, ignore_errors=True)
        else:
            shutil.rmtree(run_dir / "tmp", ignore_errors=True)


def _die_with_parent() -> None:
    """Linux: get SIGKILL when the worker that started us dies (no orphaned runs)."""
    parent = os.environ.get("CRANE_SWEEP_PARENT")
    if not parent or not sys.platform.startswith("linux"):
        return
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    if os.getppid() != int(parent):  # the worker died before prctl took effect
        os._exit(3)


def _run_one(run_dir: Path, fmu_slave: Any = None) -> int:
    """``python -m crane_cosim.app.sweep --run-one RUN_DIR``: run a prepared run folder.

    ``fmu_slave``: see :func:`~crane_cosim.app.run.run_scenario` (a warm worker's FMU
    instances, :mod:`crane_cosim.app.warm`).
    """
    _die_with_parent()
    from crane_cosim.master.errors import MasterError
    from crane_cosim.master.run import RunOptions

    from .run import run_scenario

    cfg = json.loads((run_dir / "run.json").read_text())
    opts = RunOptions(
        out_dir=run_dir,
        progress=False,
        plots=bool(cfg.get("plots", False)),
        settle_after_s=cfg.get("settle_after_s"),
        interval=cfg.get("interval"),
    )
    try:
        report = run_scenario(run_dir, opts, fmu_slave=fmu_slave)
    except MasterError as exc:
        print(f"crane-cosim sweep --run-one: error: {exc}", file=sys.stderr)
        return 2
    return 1 if report.summary.get("ended") == "error" else 0


# ---------------------------------------------------------------------------
# The sweep, on the client


@dataclass
class SweepResult:
    """What a sweep produced.

    Parameters
    ----------
    out_dir : Path
    rows : list of dict
        One flat row per run, in expansion order (the content of ``sweep.csv``).
    columns : list of str
    table : Path
        ``sweep.csv``.
    parquet : Path or None
        ``sweep.parquet`` (None without pyarrow).
    plots : list of Path
    resumed : int
        Runs taken from the journal instead of being run again.
    """

    out_dir: Path
    rows: list[dict[str, Any]]
    columns: list[str]
    table: Path
    parquet: Path | None = None
    plots: list[Path] = field(default_factory=list)
    resumed: int = 0

    def count(self, status: str) -> int:
        """Number of runs with ``status`` (``"ok"``, ``"failed"`` or ``"timeout"``)."""
        return sum(1 for r in self.rows if r["status"] == status)


def _read_journal(path: Path) -> dict[str, dict[str, Any]]:
    """Finished rows by run id; the last line of a run wins; a torn last line is ignored."""
    rows: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by an interruption
        if isinstance(row, dict) and row.get("status") in STATUSES and "run" in row:
            rows[row["run"]] = row
    return rows


def _rewrite_journal(path: Path, rows: Mapping[str, Mapping[str, Any]]) -> None:
    """Rewrite the journal with one complete line per finished run (atomic)."""
    if not path.exists():
        return
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(r, default=str) + "\n" for r in rows.values()))
    tmp.replace(path)


def _append(path: Path, row: Mapping[str, Any]) -> None:
    with open(path, "a") as fh:
        fh.write(json.dumps(row, default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _cell(v: Any) -> Any:
    if isinstance(v, list | tuple | dict):
        return _canonical(v)
    return v


def _flat(row: Mapping[str, Any], varied: Sequence[str]) -> dict[str, Any]:
    out = {"run": row["run"], "index": row["index"], "sample": row.get("sample", 0)}
    out.update({k: _cell(row.get("varied", {}).get(k)) for k in varied})
    out["status"] = row["status"]
    out["error"] = row.get("error", "")
    out.update({k: row.get(k) for k in FIGURES})
    out.update({k: row.get(k) for k in WALL_COLUMNS})
    return out


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    import csv

    def fmt(v: Any) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        if isinstance(v, float):
            return repr(v)
        return str(v)

    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([fmt(r.get(c)) for c in columns])
    tmp.replace(path)


def _write_parquet(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> Path | None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    data = {}
    for c in columns:
        vals = [r.get(c) for r in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {int, float} and float in kinds:
            vals = [None if v is None else float(v) for v in vals]
        elif len(kinds) > 1:
            vals = [None if v is None else str(v) for v in vals]
        data[c] = vals
    pq.write_table(pa.table(data), path)
    return path


class _Bar:
    """Progress over runs on stderr (a terminal only)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done = total, done
        self.counts = dict.fromkeys(STATUSES, 0)
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.draw()

    def add(self, status: str) -> None:
        self.done += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        self.draw()

    def draw(self) -> None:
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        counts = "  ".join(f"{k} {v}" for k, v in self.counts.items())
        wall = time.perf_counter() - self.t0
        rate = 60.0 * sum(self.counts.values()) / wall if wall > 0 else 0.0
        sys.stderr.write(
            f"\r[{'#' * int(30 * frac):<30}] {self.done}/{self.total} runs  {counts}  "
            f"{wall:6.0f} s  {rate:5.1f} runs/min"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int | None, n_runs: int) -> Iterator[Any]:
    """A Dask client: on ``scheduler``, or on a LocalCluster of worker processes we own."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    n = workers or min(os.cpu_count() or 1, max(1, n_runs))
    if n < 1:
        raise ConfigError(f"workers = {n}: need at least one worker")
    cluster = LocalCluster(
        n_workers=n,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,  # no dashboard; its HTTP routes on a free loopback port:
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    fd = lock_folder(out, ".sweep.lock", "sweep")  # names the holder's PID
    try:
        yield
    finally:
        os.close(fd)


def sweep(
    spec_or_path: SweepSpec | Mapping[str, Any] | str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    *,
    keep_runs: bool | None = None,
    progress: bool = True,
    plots: bool = True,
    run_command: Sequence[str] | None = None,
    fmu_dir: str | os.PathLike[str] | None = None,
) -> SweepResult:
    """Run a sweep on Dask and write its table, journal and plots.

    Parameters
    ----------
    spec_or_path : SweepSpec, mapping or path
        A parsed sweep, its content as a mapping, or a sweep file.
    out_dir : path, optional
        Output folder; default ``results/<sweep name>``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``); default:
        start a LocalCluster of worker processes for this sweep and shut it down.
    workers : int, optional
        Local worker processes (default: the CPU count, at most the run count).
    keep_runs : bool, optional
        Keep every run folder (overrides the sweep file's ``keep_runs``).
    progress : bool
        Progress bar on a terminal.
    plots : bool
        Write the sweep's PNG plots.
    run_command : sequence of str, optional
        Command run on the worker for each prepared run folder (default
        ``python -m crane_cosim.app.sweep --run-one``), e.g. to wrap it in ``nice``.
    fmu_dir : path, optional
        FMU folder on the workers (default ``fmus/build``).

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        The sweep file is invalid, or the output folder is in use by another sweep.
    """
    if isinstance(spec_or_path, SweepSpec):
        spec = spec_or_path
    elif isinstance(spec_or_path, Mapping):
        spec = parse_sweep(spec_or_path)
    else:
        spec = load_sweep(spec_or_path)
    out = Path(out_dir) if out_dir is not None else Path("results") / spec.name
    out.mkdir(parents=True, exist_ok=True)
    keep = spec.keep_runs if keep_runs is None else bool(keep_runs)
    points = expand(spec)
    with _locked(out):
        journal = out / "runs.jsonl"
        done = _read_journal(journal)
        _rewrite_journal(journal, done)  # drop a torn last line before appending to it
        if spec.retry_failed:
            done = {k: v for k, v in done.items() if v["status"] == "ok"}
        pending = [p for p in points if p.run_id not in done]
        resumed = len(points) - len(pending)
        (out / "sweep.json").write_text(
            json.dumps(
                {
                    "name": spec.name,
                    "source": str(spec.source) if spec.source else None,
                    "seed": spec.seed,
                    "runs": len(points),
                    "varied": spec.varied,
                    "points": [
                        {"index": p.index, "run": p.run_id, "params": p.params} for p in points
                    ],
                },
                indent=1,
                default=str,
            )
            + "\n"
        )
        if pending:
            tasks = [
                RunTask(
                    point=p,
                    run_dir=str((out / "runs" / p.run_id).resolve()),
                    layout=dict(spec.layout),
                    timeout_s=spec.timeout_s,
                    settle_after_s=spec.settle_after_s,
                    interval=spec.interval,
                    keep=keep,
                    plots=keep and spec.run_plots,
                    command=tuple(run_command) if run_command else None,
                    fmu_dir=str(Path(fmu_dir).resolve()) if fmu_dir else None,
                )
                for p in pending
            ]
            _run_tasks(tasks, journal, done, scheduler, workers, progress, len(points))
        if not keep:
            with contextlib.suppress(OSError):
                (out / "runs").rmdir()  # only when empty
        rows = [_flat(done[p.run_id], spec.varied) for p in points if p.run_id in done]
        columns = ["run", "index", "sample", *spec.varied, "status", "error", *FIGURES]
        columns += list(WALL_COLUMNS)
        table = out / "sweep.csv"
        _write_csv(table, rows, columns)
        parquet = _write_parquet(out / "sweep.parquet", rows, columns)
        figs = _plots(spec, rows, out / "plots") if plots and rows else []
    return SweepResult(out, rows, columns, table, parquet, figs, resumed)


def _run_tasks(
    tasks: list[RunTask],
    journal: Path,
    done: dict[str, dict[str, Any]],
    scheduler: str | None,
    workers: int | None,
    progress: bool,
    total: int,
) -> None:
    from distributed import as_completed

    bar = _Bar(total, total - len(tasks), progress)
    try:
        with _client(scheduler, workers, len(tasks)) as client:
            futures = {
                client.submit(
                    execute_run, t, key=f"crane-run-{t.point.run_id}-{time.time_ns()}", pure=False
                ): t
                for t in tasks
            }
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # e.g. KilledWorker: record it, go on
                    row = _row(task.point, "failed", f"dask: {type(exc).__name__}: {exc}")
                done[row["run"]] = row
                _append(journal, row)
                bar.add(row["status"])
    finally:
        bar.close()


# ---------------------------------------------------------------------------
# Plots


def _numeric(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(float(v)):
        return float(v)
    return None


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def _plots(spec: SweepSpec, rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """Figure ``y`` against varied parameter ``x`` for each requested (or default) plot."""
    triples = list(spec.plots)
    if not triples:
        xs = [
            k
            for k in spec.varied
            if "seed" not in k and any(_numeric(r.get(k)) is not None for r in rows)
        ]
        if "layout_seed" in spec.varied:
            xs.append("n_obstacles")
        triples = [(x, y, None) for x in xs[:3] for y in ("transport_time_s", "success_rate")]
    if not triples:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    ok = [r for r in rows if r["status"] == "ok"]
    excluded = len(rows) - len(ok)
    for x, y, by in triples:
        lines: dict[str, dict[float, list[float]]] = {}
        for r in ok:
            xv = _numeric(r.get(x))
            yv = _numeric(r.get("success") if y == "success_rate" else r.get(y))
            if xv is None or yv is None:
                continue
            label = "" if by is None else f"{by} = {r.get(by)}"
            lines.setdefault(label, {}).setdefault(xv, []).append(yv)
        if not lines:
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        all_x: list[float] = []
        for label, groups in sorted(lines.items()):
            keys = sorted(groups)
            all_x += keys
            means = [sum(groups[k]) / len(groups[k]) for k in keys]
            if y != "success_rate":
                for k in keys:
                    ax.plot([k] * len(groups[k]), groups[k], ".", color="0.6")
            ax.plot(keys, means, "o-", label=label or "mean")
            if y == "success_rate":
                for k, m in zip(keys, means, strict=True):
                    ax.annotate(
                        f"n={len(groups[k])}", (k, m), textcoords="offset points", xytext=(0, 6)
                    )
        if y == "success_rate":
            ax.set_ylim(-0.05, 1.1)
            ax.set_ylabel("success rate (reached goal, no collision)")
        else:
            ax.set_ylabel(y)
        lo, hi = min(all_x), max(all_x)
        if len(set(all_x)) > 2 and lo > 0 and hi / lo > 100:
            ax.set_xscale("log")
        ax.legend(fontsize=8)
        ax.set_xlabel(x)
        note = f" ({excluded} failed/timed-out runs excluded)" if excluded else ""
        ax.set_title(f"{spec.name}: {y} vs {x}{note}", fontsize=9)
        ax.grid(True, alpha=0.3)
        suffix = f"_by_{_slug(by)}" if by else ""
        path = folder / f"{_slug(y)}_vs_{_slug(x)}{suffix}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        files.append(path)
    return files


# ---------------------------------------------------------------------------
# Command line


def sweep_command(args: argparse.Namespace) -> int:
    """``crane-cosim sweep``: run a sweep file; exit code 0 if every run is ok, else 1.

    Parameters
    ----------
    args : argparse.Namespace
        ``sweep_file``, ``scheduler``, ``workers``, ``out`` (and optionally
        ``keep_runs``).
    """
    keep = getattr(args, "keep_runs", None)
    res = sweep(
        Path(args.sweep_file),
        Path(args.out) if args.out else None,
        scheduler=args.scheduler,
        workers=args.workers,
        keep_runs=True if keep else None,
    )
    n = len(res.rows)
    print(f"table: {res.table}")
    if res.parquet:
        print(f"table: {res.parquet}")
    for p in res.plots:
        print(f"plot: {p}")
    print(
        f"{n} runs: {res.count('ok')} ok, {res.count('failed')} failed, "
        f"{res.count('timeout')} timeout ({res.resumed} taken from the journal)"
    )
    for r in res.rows:
        if r["status"] != "ok":
            print(f"  run {r['run']} (#{r['index']}): {r['status']}: {r['error']}")
    return 0 if res.count("ok") == n else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m master.sweep``: ``--run-one RUN_DIR`` (a worker's subprocess) or a sweep."""
    p = argparse.ArgumentParser(prog="python -m crane_cosim.app.sweep")
    p.add_argument("--run-one", metavar="RUN_DIR", help="run one prepared run folder")
    p.add_argument("sweep_file", nargs="?", metavar="SWEEP_FILE")
    p.add_argument("--scheduler", metavar="ADDRESS")
    p.add_argument("--workers", type=int, metavar="N")
    p.add_argument("--out", metavar="DIR")
    p.add_argument("--keep-runs", action="store_true")
    args = p.parse_args(argv)
    if args.run_one:
        return _run_one(Path(args.run_one))
    if not args.sweep_file:
        p.error("SWEEP_FILE or --run-one RUN_DIR is required")
    try:
        return sweep_command(args)
    except ConfigError as exc:
        print(f"crane-cosim sweep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
