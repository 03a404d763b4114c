"""Sweep files: parse and check them (:func:`load_sweep`) and expand them into runs.

A *sweep file* (TOML or JSON, ``docs/sweeps.md``) names the parameters shared
by every run (``[base]``) and the ones to vary: grids (Cartesian products),
zipped lists, explicit cases and seeded random samples. :func:`parse_sweep`
checks it into a :class:`SweepSpec`; :func:`expand` turns that into the list of
:class:`RunPoint`, each with a stable id (a hash of its full parameters).
Which parameter names exist is the sweep application's business
(:class:`~crane_cosim.app.sweep_app.SweepApp`, default the crane application).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import random
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

from crane_cosim.master.errors import ConfigError
from crane_cosim.master.numbers import json_loads, number
from crane_cosim.master.schema import read_input

from .sweep_app import DEFAULT_APP, get_app
from .sweep_schema import check_sweep_shape

__all__ = ["RunPoint", "SweepSpec", "expand", "load_sweep", "parse_sweep"]

_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")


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
        Settle time of each run [s] (:class:`~crane_cosim.master.run.RunOptions`; None: run
        to the stop time). Default: the application's
        (:attr:`~crane_cosim.app.sweep_app.SweepApp.settle_after_s`).
    interval : float or None
        Recording interval of each run's ``results.csv`` [s].
    retry_failed : bool
        On resume, rerun journaled failed and timed-out runs.
    plots : list of (str, str, str or None)
        ``(x, y, by)``: figure ``y`` against varied parameter ``x``, one line
        per value of parameter ``by`` (None: one line).
    source : Path or None
        The sweep file.
    app : str
        Import name of the sweep application's module
        (:func:`~crane_cosim.app.sweep_app.get_app`).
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
    settle_after_s: float | None = None
    interval: float | None = 0.01
    retry_failed: bool = False
    plots: list[tuple[str, str, str | None]] = field(default_factory=list)
    source: Path | None = None
    app: str = DEFAULT_APP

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


def parse_sweep(
    data: Mapping[str, Any], source: Path | None = None, app: str | None = None
) -> SweepSpec:
    """Check a sweep given as a mapping (the content of a sweep file).

    Parameters
    ----------
    data : mapping
        As read from TOML or JSON (see ``docs/sweeps.md``).
    source : Path, optional
        File name for error messages.
    app : str, optional
        The sweep application (default: the file's ``app`` key, else
        :data:`~crane_cosim.app.sweep_app.DEFAULT_APP`).

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        Unknown keys or parameters, malformed values or distributions.
    """
    src = source
    check_sweep_shape(data, src)  # sections, keys and kinds (app.sweep_schema)
    app_name = app or data.get("app") or DEFAULT_APP
    try:
        the_app = get_app(str(app_name))
    except (ImportError, TypeError) as exc:
        raise ConfigError(f"{_where(src)}app = {app_name!r}: no sweep application ({exc})") from exc
    base = dict(data.get("base", {}))
    if "extra" in base:  # [base.extra] "plant.L0" = ... is allowed for readability
        extra = base.pop("extra")
        if not isinstance(extra, dict):
            raise ConfigError(f"{_where(src)}base.extra: expected a table")
        base.update(extra)
    for k in base:
        the_app.check_name(k, _where(src))
    the_app.check_base(base, _where(src))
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
        the_app.check_name(k, _where(src))
    groups = [set(grid), set(zipped), set(rnd), {k for c in cases for k in c}]
    for i, a in enumerate(groups):
        for b in groups[i + 1 :]:
            if a & b:
                raise ConfigError(f"{_where(src)}{sorted(a & b)} varied in two sections")
    layout = dict(data.get("layout", {}))
    allowed = the_app.layout_keys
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
        settle_after_s=_opt_float(
            src, "settle_after_s", data.get("settle_after_s", the_app.settle_after_s)
        ),
        interval=_opt_float(src, "interval", data.get("interval", 0.01)),
        retry_failed=_as_bool(src, "retry_failed", data.get("retry_failed", False)),
        plots=plots,
        source=source,
        app=str(app_name),
    )


def load_sweep(path: str | os.PathLike[str], app: str | None = None) -> SweepSpec:
    """Read and check a sweep file (``.toml`` or ``.json``).

    Raises
    ------
    ConfigError
        The file is missing, unreadable or invalid (the message names it).
    """
    p = Path(path)
    raw = read_input(p)
    try:
        if p.suffix.lower() == ".json":
            data = json_loads(raw)  # JSON numbers only: no NaN / Infinity
        else:
            data = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not a valid sweep file ({exc})") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a table at the top level")
    return parse_sweep(data, p, app)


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


def canonical(obj: Any) -> str:
    """Compact, key-sorted JSON (the run ids hash it)."""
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
                    digest = hashlib.sha256(canonical(key).encode()).hexdigest()[:12]
                    seen[digest] = seen.get(digest, 0) + 1
                    run_id = digest if seen[digest] == 1 else f"{digest}-{seen[digest]}"
                    ordered = {k: varied[k] for k in spec.varied if k in varied}
                    points.append(RunPoint(len(points), run_id, ordered, params, s))
    return points
