"""Run a crane scenario end to end: validate, simulate, rate, plot.

This is the library behind ``crane-cosim run`` and ``crane-cosim validate``;
the CLI only parses arguments. Results are streamed to ``results.csv`` while
the run goes; ``summary.json`` is written however the run ends (completed,
planner finished, or an FMU failure), so nothing computed is lost.
"""

from __future__ import annotations

import errno
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .engine import Execution, RunResult, Slave
from .errors import ConfigError, MasterError, OutputError, ValidationError
from .generic_report import generic_summary
from .guards import NONFINITE_ACTIONS, NonFiniteGuard
from .limits import Limits
from .observers import CsvObserver
from .outdir import OutputFolder, atomic_write, check_stop, signals_interrupt
from .resources import build_dir, find_scenario
from .ssp import open_system
from .summary import (
    is_crane_system,
    layout_from_parameters,
    read_results_csv,
    transport_summary,
)
from .system import Component, SystemSpec

__all__ = [
    "DEFAULT_SCENARIO",
    "SCENARIO_DIR",
    "RunOptions",
    "RunReport",
    "run_scenario",
    "slave_factory",
    "validate_file",
]

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_DIR = ROOT / "scenarios"
DEFAULT_SCENARIO = SCENARIO_DIR / "paper_2dof_case2"
BUILD_DIR = ROOT / "fmus" / "build"
OUR_FMUS = ("CranePlant.fmu", "UltrasonicSensor.fmu", "PathPlanner.fmu", "AntiSwayController.fmu")
PLANNER_STATUS = {0: "moving", 1: "reached", 2: "stuck", 3: "too_close"}
#: Files a run writes into its folder (a rerun removes them first; see crane_cosim.master.outdir).
RUN_FILES = (
    "results.csv",
    "results.csv.part",
    "summary.json",
    "path_xy.png",
    "path_xz.png",
    "swing.png",
    "signals.png",
)


@dataclass(frozen=True)
class RunOptions:
    """Options of :func:`run_scenario` (all optional).

    Parameters
    ----------
    out_dir : Path, optional
        Output folder; default ``results/<scenario name>`` in the working directory.
    algorithm : {"jacobi", "gauss-seidel"}, optional
        Overrides the scenario's algorithm.
    swaps : tuple of str
        ``"INSTANCE=FILE.fmu"`` replacements.
    stop_time, step : float, optional
        Override the stop time and the base step [s].
    progress : bool
        Show a progress bar on a terminal for runs longer than a second.
    plots : bool
        Write the PNG figures.
    on_discard : {"stop", "continue"}
        What to do when an FMU returns fmi2Discard.
    settle_after_s : float, optional
        Stop this long [s] after the planner reports reached / stuck / too
        close, instead of running to the stop time.
    interval : float, optional
        Recording interval [s] of ``results.csv``; default every base tick.
    on_nonfinite : {"stop", "continue"}
        What to do when an FMU reports a NaN or infinite Real output: stop the
        run (an error naming component, variable and time) or log it once per
        variable and go on.
    isolate : bool or tuple of str
        Run FMUs out of process (:class:`~crane_cosim.master.isolation.IsolatedSlave`):
        True for all components, or the instance names to isolate. A crash
        of an isolated FMU is reported instead of killing the master.
    step_timeout : float, optional
        Wall-time limit of one ``do_step`` [s]. Enforced by killing the FMU's
        process, so it isolates every component not already isolated.
    strict_order : bool
        Gauss-Seidel: refuse an algebraic loop instead of cutting it.
    layout : Path, optional
        A layout file (:mod:`crane_cosim.master.layout_file`): its boxes replace the
        obstacle slots of ``sensor`` and ``planner``, its goal the planner's,
        its start the plant's.
    limits : Limits
        Resource bounds checked before the run (:class:`~crane_cosim.master.limits.Limits`;
        ``crane_cosim.master.limits.NO_LIMITS`` lifts them all).
    real_time : float, optional
        Pace the run to the wall clock, ``real_time`` simulated seconds per
        wall-clock second (1 = real time; :class:`~crane_cosim.master.engine.pacing.Pacer`);
        None: as fast as possible. The figures go to ``summary["real_time"]``.
    real_time_tolerance : float
        Largest lateness of a step [s] for which a paced run still keeps up.
    """

    out_dir: Path | None = None
    algorithm: str | None = None
    swaps: tuple[str, ...] = ()
    stop_time: float | None = None
    step: float | None = None
    progress: bool = True
    plots: bool = True
    on_discard: str = "stop"
    settle_after_s: float | None = None
    interval: float | None = None
    on_nonfinite: str = "stop"
    isolate: bool | tuple[str, ...] = False
    step_timeout: float | None = None
    strict_order: bool = False
    layout: Path | None = None
    limits: Limits = field(default_factory=Limits)
    real_time: float | None = None
    real_time_tolerance: float = 0.1


@dataclass
class RunReport:
    """What a run produced: its folder, its summary, the engine's result and the error."""

    out_dir: Path
    summary: dict[str, Any]
    result: RunResult | None = None
    files: list[Path] = field(default_factory=list)
    error: MasterError | None = None


def _check_options(opts: RunOptions) -> None:
    if opts.on_discard not in ("stop", "continue"):
        raise ConfigError(f"on_discard = {opts.on_discard!r}: must be 'stop' or 'continue'")
    if opts.on_nonfinite not in NONFINITE_ACTIONS:
        raise ConfigError(
            f"on_nonfinite = {opts.on_nonfinite!r}: must be one of {', '.join(NONFINITE_ACTIONS)}"
        )
    t = opts.step_timeout
    if t is not None and not (isinstance(t, int | float) and math.isfinite(t) and t > 0):
        raise ConfigError(f"--step-timeout {t!r}: must be a finite number of seconds > 0")
    _pacer(opts)  # a bad --real-time factor or tolerance: refused before anything runs


def _isolated(spec: SystemSpec, opts: RunOptions) -> set[str]:
    """Names of the components to run out of process (ConfigError for unknown ones)."""
    names = [c.name for c in spec.components]
    if opts.isolate is True or opts.step_timeout is not None:
        return set(names)
    if not opts.isolate:
        return set()
    unknown = [n for n in opts.isolate if n not in names]
    if unknown:
        raise ConfigError(
            f"--isolate {unknown[0]}: no component named {unknown[0]!r} "
            f"(known: {', '.join(sorted(names))})"
        )
    return set(opts.isolate)


def slave_factory(
    spec: SystemSpec, opts: RunOptions, fmu_slave: Callable[[Component], Slave] | None = None
) -> Any:
    """The ``factory(component) -> Slave`` that :func:`run_scenario` uses.

    Each FMU is an :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` (FMI 2.0) or an
    :class:`~crane_cosim.master.engine.fmpy_slave3.Fmpy3Slave` (FMI 3.0) in process
    (``fmu_slave(component)`` instead when given, e.g. a warm worker's kept
    instance, :mod:`master.warm`) or an :class:`~master.isolation.IsolatedSlave`
    (``opts.isolate`` / ``opts.step_timeout``), wrapped in a
    :class:`~crane_cosim.master.guards.NonFiniteGuard`.
    """
    isolated = _isolated(spec, opts)

    def make(c: Component) -> Slave:
        if c.name in isolated:
            from .isolation import IsolatedSlave

            inner: Slave = IsolatedSlave(c.fmu, c.name, step_timeout=opts.step_timeout)
        elif fmu_slave is not None:
            inner = fmu_slave(c)
        else:
            from .engine.fmpy_slave3 import open_fmu_slave  # FMI 2.0 or 3.0

            inner = open_fmu_slave(c.fmu, c.name)
        return NonFiniteGuard(inner, opts.on_nonfinite)

    return make


def _writable_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".crane-cosim-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO):  # a fault, not bad input
            raise OutputError(path, exc) from None
        raise ConfigError(
            f"output directory {path}: cannot be written ({exc.strerror or exc})"
        ) from exc
    return path


def _ensure_our_fmus(spec: SystemSpec) -> None:
    """Build our FMUs if the scenario points at a missing one in ``fmus/build``."""
    build = build_dir()  # fmus/build, or the user cache of an installed package
    for folder, fmi in ((build, 2), (build / "fmi3", 3)):  # FMI 3.0: build --fmi 3
        missing = [
            c.fmu
            for c in spec.components
            if not c.fmu.exists() and c.fmu.parent == folder and c.fmu.name in OUR_FMUS
        ]
        if missing:
            from crane_cosim.fmus.build import build_all

            print(f"crane-cosim: building the FMUs into {folder} ...", file=sys.stderr)
            build_all(folder, fmi=fmi)


def _swap_contracts(peek: SystemSpec | None, swaps: tuple[str, ...]) -> list[str]:
    """Check ``--swap`` FMUs against their block contracts (raises on a refusal).

    The reported deviations (e.g. a missing optional output) go to stderr, one
    line each, and are returned for ``summary.json``.
    """
    if peek is None or not swaps:
        return []
    from .contracts import check_swaps

    notes = check_swaps(peek, swaps)
    for line in notes:
        print(f"crane-cosim: note: {line}", file=sys.stderr)
    return notes


def _peek_spec(path: Path) -> SystemSpec | None:
    from .ssp import load_system

    try:
        with load_system(path) as loaded:
            return loaded.spec
    except MasterError:
        return None


class _Progress:
    """A one-line progress bar on stderr, shown on a terminal after 1 s of wall time."""

    def __init__(self, t0: float, t1: float, enabled: bool) -> None:
        self.t0, self.t1 = t0, t1
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.shown = False

    def update(self, t: float) -> None:
        if not self.enabled or time.perf_counter() - self.start < 1.0:
            return
        frac = min(1.0, (t - self.t0) / (self.t1 - self.t0)) if self.t1 > self.t0 else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f}%  t = {t:8.3f} s")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


def _pacer(opts: RunOptions) -> Any:
    """The :class:`~crane_cosim.master.engine.pacing.Pacer` of ``--real-time`` (None without it)."""
    if opts.real_time is None:
        return None
    from .engine.pacing import Pacer

    return Pacer(opts.real_time, tolerance=opts.real_time_tolerance)


def _params(spec: SystemSpec, name: str) -> dict[str, Any]:
    try:
        return dict(spec.component(name).parameters)
    except KeyError:
        return {}


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def run_scenario(
    path: Path | None = None,
    options: RunOptions | None = None,
    *,
    fmu_slave: Callable[[Component], Slave] | None = None,
) -> RunReport:
    """Run a scenario and write ``results.csv``, ``summary.json`` and figures.

    Parameters
    ----------
    path : Path, optional
        An ``.ssp`` archive, an ``.ssd`` file or a folder holding
        ``SystemStructure.ssd``; default: the paper's 2-DOF experiment.
    options : RunOptions, optional
    fmu_slave : callable, optional
        ``fmu_slave(component) -> Slave`` for the FMUs run in process, instead
        of a new :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` each (see
        :func:`slave_factory`).

    Returns
    -------
    RunReport
        ``summary["ended"]`` is ``"completed"``, ``"planner_done"`` or ``"error"``.

        Once the scenario has validated, ``summary.json`` is written however
        the run ends; an error is in ``RunReport.error`` and in the summary
        (``error``, ``error_kind``, ``failed_component``, ``failed_time_s``,
        ``fmu_log``), and ``results.csv`` holds every row up to it.

    Raises
    ------
    MasterError
        The scenario or an option is invalid (nothing has run), or the output
        folder cannot be written.
    """
    opts = options or RunOptions()
    path = find_scenario(path)  # default / shipped scenarios also from an installed wheel
    name = path.stem if path.suffix in (".ssp", ".ssd") else path.name
    if path.name == "SystemStructure.ssd":
        name = path.parent.name
    _check_options(opts)
    out = _writable_dir(Path(opts.out_dir) if opts.out_dir else Path("results") / name)
    # one run at a time per folder, never two runs' files mixed; SIGTERM/SIGHUP as Ctrl-C
    with OutputFolder(out, "run", RUN_FILES) as folder, signals_interrupt():
        return _run_in_folder(path, name, opts, out, folder, fmu_slave)


def _run_in_folder(
    path: Path,
    name: str,
    opts: RunOptions,
    out: Path,
    folder: OutputFolder,
    fmu_slave: Callable[[Component], Slave] | None = None,
) -> RunReport:
    """The body of :func:`run_scenario`, once ``out`` is locked and cleaned."""
    peek = _peek_spec(path)
    if peek is not None:  # swapped-out FMUs get built too: harmless, and simpler
        _ensure_our_fmus(peek)
    world = None
    if opts.layout is not None:
        from .layout_file import load_layout

        world = load_layout(opts.layout)
    deviations = _swap_contracts(peek, opts.swaps)
    wall0 = time.perf_counter()
    loaded = open_system(
        path,
        stop_time=opts.stop_time,
        base_step=opts.step,
        algorithm=opts.algorithm,
        swaps=opts.swaps or None,
    )
    if world is not None:
        from .layout_file import apply_layout

        try:
            loaded.spec = loaded.check(apply_layout(loaded.spec, world))
        except BaseException:
            loaded.close()
            raise
    try:
        _check_swapped_files(opts)
    except BaseException:
        loaded.close()
        raise
    error: MasterError | None = None
    result: RunResult | None = None
    ended = "completed"
    planner_status = None
    interrupted: KeyboardInterrupt | None = None
    slaves: dict[str, Slave] = {}
    with loaded:
        spec = loaded.spec
        factory = slave_factory(spec, opts, fmu_slave)
        ticks = opts.limits.check_spec(spec)  # resource bounds, before any FMU is loaded
        folder.add("results.csv.part", "results.csv", "summary.json")
        csv = CsvObserver(out / "results.csv", None, interval=opts.interval, partial=True)

        def make(c: Component) -> Slave:
            slaves[c.name] = factory(c)
            return slaves[c.name]

        progress = _Progress(spec.start_time, spec.stop_time, opts.progress)
        pacer = _pacer(opts)
        has_planner = any(c.name == "planner" for c in spec.components)
        try:
            ex = Execution.from_spec(
                spec,
                observers=[csv] if pacer is None else [csv, pacer],  # the pacer last
                slave_factory=make,
                on_discard=opts.on_discard,
                strict_order=opts.strict_order,
            )
        except MasterError as exc:
            ex, error, ended = None, exc, "error"
        if ex is not None:
            with ex:
                try:  # a bad --interval is reported by the CSV observer, as before
                    every = ex.ticks(opts.interval, "--interval") if opts.interval else 1
                except ConfigError:
                    every = 1
                opts.limits.check_results(
                    ticks // max(1, every) + 1, len(ex.output_names()), "results.csv"
                )
                try:
                    ex.initialize()
                    chunk = max(1, round(0.05 / spec.base_step))  # progress every ~50 ms
                    done_at = None
                    while ex.tick < ex.stop_tick:
                        check_stop()  # SIGINT / SIGTERM / SIGHUP, between steps
                        ex.step(min(chunk, ex.stop_tick - ex.tick))
                        progress.update(ex.time)
                        if has_planner and opts.settle_after_s is not None:
                            status = int(ex.get("planner", "status"))
                            if status != 0 and done_at is None:
                                done_at = ex.time
                            if done_at is not None and ex.time >= done_at + opts.settle_after_s:
                                ended = "planner_done"
                                break
                    if has_planner:
                        planner_status = PLANNER_STATUS.get(int(ex.get("planner", "status")))
                except MasterError as exc:
                    error = exc
                    ended = "error"
                except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (RunInterrupted)
                    ended, interrupted = "interrupted", exc
                finally:
                    progress.close()
                result = ex.result(results=csv.path)
    wall = time.perf_counter() - wall0

    summary: dict[str, Any] = {"scenario": name, "source": str(path), "ended": ended}
    if opts.layout is not None:
        summary["layout"] = str(opts.layout)
    if interrupted is not None:
        summary["signal"] = getattr(interrupted, "signal", "SIGINT")
    if error is not None:
        summary["error"] = str(error)
        summary["error_kind"] = type(error).__name__
        summary["failed_component"] = getattr(error, "component", None)
        summary["failed_time_s"] = getattr(error, "time", None)
        summary["fmu_log"] = getattr(error, "log", None) or None
    nonfinite = {
        n: {"reads": s.nonfinite_reads, "variables": s.nonfinite_variables}
        for n, s in slaves.items()
        if isinstance(s, NonFiniteGuard) and s.nonfinite_reads
    }
    if nonfinite:
        summary["nonfinite_outputs"] = nonfinite
    summary["planner_status"] = planner_status
    if deviations:
        summary["contract_deviations"] = deviations
    crane = any(c.name == "plant" for c in spec.components)  # if results.csv is unreadable
    try:
        cols = read_results_csv(out / "results.csv")
        crane = is_crane_system(cols)  # the crane app's figures only for a crane system
        layout = (
            layout_from_parameters(
                _params(spec, "sensor"), _params(spec, "planner"), _params(spec, "plant")
            )
            if crane
            else None
        )
        if crane and cols["time"].size:
            summary.update(transport_summary(cols, layout))
    except (OSError, KeyError, ValueError) as exc:
        what = "transport figures" if crane else "end state"
        summary["summary_error"] = f"{what} not computed: {exc}"
        cols, layout = None, None
    if not crane and planner_status is None:
        summary.pop("planner_status")
    summary.update(
        {
            "sim_time_s": result.time - spec.start_time if result else 0.0,
            "wall_time_s": wall,
            "steps": result.ticks if result else 0,
            "algorithm": result.algorithm if result else spec.algorithm,
            "base_step_s": spec.base_step,
            "real_time_factor": result.real_time_factor if result else None,
            "components": {
                n: {"steps": s.steps, "wall_time_s": s.wall_time}
                for n, s in (result.components.items() if result else ())
            },
            "system_kind": "crane" if crane else "generic",
            **generic_summary(spec, cols, result),
        }
    )
    if pacer is not None:
        summary["real_time"] = pacer.report()
    try:
        atomic_write(out / "summary.json", json.dumps(_json_safe(summary), indent=2) + "\n")
    except OutputError as exc:
        error = error or exc
    files = [out / "results.csv", out / "summary.json"]
    if interrupted is not None:
        raise interrupted
    if opts.plots and cols is not None and layout is not None and cols["time"].size > 1:
        from .plots import PLOT_FILES, plot_run

        folder.add(*PLOT_FILES)
        try:
            files += plot_run(cols, layout, out, title=name)
        except OutputError as exc:
            error = error or exc
    elif opts.plots and cols is not None and not crane:
        from .generic_report import SIGNAL_FILES, plot_signals

        folder.add(*SIGNAL_FILES)
        try:
            files += plot_signals(spec, cols, out, title=name)
        except OutputError as exc:
            error = error or exc
    return RunReport(out_dir=out, summary=summary, result=result, files=files, error=error)


def _check_swapped_files(opts: RunOptions) -> None:
    """``--swap`` files pass what ``validate X.fmu`` checks (ValidationError otherwise)."""
    from .fmucheck import fmu_problems
    from .ssp import parse_swaps

    for inst, fmu in parse_swaps(opts.swaps or None).items():
        problems = fmu_problems(fmu)
        if problems:
            err = ValidationError(problems, fmu)
            more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
            err.message = f"--swap {inst}={fmu} refused: {problems[0]}{more}"
            err.args = (err.message,)
            raise err


def validate_file(path: Path) -> list[str]:
    """Every problem of an FMU or an SSP system, one line each (empty: valid).

    Parameters
    ----------
    path : Path
        An ``.fmu``, an ``.ssp``, an ``.ssd`` or a folder holding one.
    """
    path = Path(path)
    if not path.exists():
        return [f"{path}: no such file or directory"]
    if path.suffix.lower() == ".fmu":
        from .fmucheck import fmu_problems

        return fmu_problems(path)
    from .ssp import load_system

    try:
        with load_system(path) as loaded:
            loaded.resolve_defaults()  # steps from the FMUs' DefaultExperiment
            return loaded.validate()
    except MasterError as exc:
        return exc.problems or [str(exc)]
