"""Run an SSP system end to end: validate, simulate, summarise, plot.

The generic library behind ``crane-cosim run`` and ``crane-cosim validate``;
the CLI only parses arguments. Results are streamed to ``results.csv`` while
the run goes; ``summary.json`` is written however the run ends (completed,
stopped by a signal variable, or an FMU failure), so nothing computed is lost.

An application adds what it knows of its systems through a :class:`RunProfile`
(the crane application's is ``crane_cosim.app.run.CraneProfile``): building
its FMUs, adapting the system, its summary and its figures. Without one, or
for a system the profile does not recognise, the run gets the generic summary
and figures (:mod:`.generic_report`).
"""

from __future__ import annotations

import errno
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .engine import Execution, ExecutionConfig, RunResult, Slave
from .errors import ConfigError, MasterError, OutputError, ValidationError
from .generic_report import generic_summary, read_results_csv
from .guards import NONFINITE_ACTIONS, NonFiniteGuard
from .observers import CsvObserver
from .outdir import OutputFolder, atomic_write, check_stop, signals_interrupt
from .run_types import RunOptions, RunProfile, RunReport
from .ssp import open_system
from .system import Component, SystemSpec

__all__ = [
    "RUN_FILES",
    "RunOptions",
    "RunProfile",
    "RunReport",
    "peek_spec",
    "run_ssp",
    "slave_factory",
    "validate_file",
]

#: Files a generic run writes into its folder (a rerun removes them first; see
#: :mod:`.outdir`); a profile adds its own (:attr:`RunProfile.files`).
RUN_FILES = ("results.csv", "results.csv.part", "summary.json", "signals.png")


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


def slave_factory(spec: SystemSpec, opts: RunOptions) -> Callable[[Component], Slave]:
    """The ``factory(component) -> Slave`` that :func:`run_ssp` uses.

    Each FMU is an :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` (FMI 2.0) or an
    :class:`~crane_cosim.master.engine.fmpy_slave3.Fmpy3Slave` (FMI 3.0) in process
    (``opts.fmu_slave(component)`` instead when given, e.g. a warm worker's kept
    instance, :mod:`master.warm`) or an :class:`~master.isolation.IsolatedSlave`
    (``opts.isolate`` / ``opts.step_timeout``), wrapped in a
    :class:`~crane_cosim.master.guards.NonFiniteGuard`.
    """
    isolated = _isolated(spec, opts)
    fmu_slave = opts.fmu_slave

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


def swap_contracts(
    peek: SystemSpec | None, swaps: tuple[str, ...], contract_dir: Path | None
) -> list[str]:
    """Check ``--swap`` FMUs against their block contracts (raises on a refusal).

    The reported deviations (e.g. a missing optional output) go to stderr, one
    line each, and are returned for ``summary.json``.
    """
    if peek is None or not swaps or contract_dir is None:
        return []
    from .contracts import check_swaps

    notes = check_swaps(peek, swaps, contract_dir)
    for line in notes:
        print(f"crane-cosim: note: {line}", file=sys.stderr)
    return notes


def peek_spec(path: Path) -> SystemSpec | None:
    """The system of ``path`` as read (no FMU opened); None when it cannot be read."""
    from .ssp import load_system

    try:
        with load_system(path) as loaded:
            return loaded.spec
    except MasterError:
        return None


class _Progress:
    """Simulated time as the project's bar (:func:`master.progress.progress_bar`)."""

    def __init__(self, t0: float, t1: float, enabled: bool) -> None:
        from .progress import progress_bar

        self.t0 = t0
        self.bar = progress_bar(max(t1 - t0, 0.0), unit=" s", desc="run", enabled=enabled)

    def update(self, t: float) -> None:
        self.bar.update(min(t - self.t0, self.bar.total) - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def _pacer(opts: RunOptions) -> Any:
    """The :class:`~crane_cosim.master.engine.pacing.Pacer` of ``--real-time`` (None without it)."""
    if opts.real_time is None:
        return None
    from .engine.pacing import Pacer

    return Pacer(opts.real_time, tolerance=opts.real_time_tolerance)


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def _system_name(path: Path) -> str:
    if path.name == "SystemStructure.ssd":
        return path.parent.name
    return path.stem if path.suffix in (".ssp", ".ssd") else path.name


def run_ssp(
    path: Path,
    options: RunOptions | None = None,
    *,
    profile: RunProfile | None = None,
) -> RunReport:
    """Run an SSP system and write ``results.csv``, ``summary.json`` and figures.

    Parameters
    ----------
    path : Path
        An ``.ssp`` archive, an ``.ssd`` file or a folder holding
        ``SystemStructure.ssd``.
    options : RunOptions, optional
    profile : RunProfile, optional
        The application's additions (its FMUs, summary, figures); None: a
        generic run.

    Returns
    -------
    RunReport
        ``summary["ended"]`` is ``"completed"``, ``"signal_done"`` (stopped
        ``settle_after_s`` after the stop signal), ``"interrupted"`` or ``"error"``.

        Once the system has validated, ``summary.json`` is written however
        the run ends; an error is in ``RunReport.error`` and in the summary
        (``error``, ``error_kind``, ``failed_component``, ``failed_time_s``,
        ``fmu_log``), and ``results.csv`` holds every row up to it.

    Raises
    ------
    MasterError
        The system or an option is invalid (nothing has run), or the output
        folder cannot be written.
    """
    opts = options or RunOptions()
    path = Path(path)
    name = _system_name(path)
    _check_options(opts)
    out = _writable_dir(Path(opts.out_dir) if opts.out_dir else Path("results") / name)
    files = RUN_FILES + (profile.files if profile is not None else ())
    # one run at a time per folder, never two runs' files mixed; SIGTERM/SIGHUP as Ctrl-C
    with OutputFolder(out, "run", files) as folder, signals_interrupt():
        return _run_in_folder(path, name, opts, out, folder, profile)


def _settled(profile: RunProfile | None, ex: Execution, due: float) -> bool:
    """The profile's optional ``settled(ex, due)`` hook; True without one."""
    hook = getattr(profile, "settled", None)
    return True if hook is None else bool(hook(ex, due))


def _open(path: Path, opts: RunOptions, profile: RunProfile | None) -> tuple[Any, list[str]]:
    """Open the system (the profile's preparation and adaptation included)."""
    peek = peek_spec(path)
    if profile is not None:
        profile.prepare(peek)
    deviations = swap_contracts(peek, opts.swaps, profile.contract_dir if profile else None)
    loaded = open_system(
        path,
        stop_time=opts.stop_time,
        base_step=opts.step,
        algorithm=opts.algorithm,
        swaps=opts.swaps or None,
    )
    try:
        if profile is not None:
            loaded.spec = loaded.check(profile.adapt(loaded.spec))
        _check_swapped_files(opts)
    except BaseException:
        loaded.close()
        raise
    return loaded, deviations


def _split_signal(signal: str | None, spec: SystemSpec) -> tuple[str, str] | None:
    if signal is None:
        return None
    inst, _, var = signal.partition(".")
    if not var or inst not in {c.name for c in spec.components}:
        raise ConfigError(f"stop signal {signal!r}: must be 'instance.variable' of the system")
    return inst, var


def _step_to_end(
    ex: Execution,
    spec: SystemSpec,
    opts: RunOptions,
    signal: tuple[str, str] | None,
    profile: RunProfile | None,
    progress: _Progress,
) -> tuple[str, MasterError | None, KeyboardInterrupt | None, int | None]:
    """Initialise, step to the stop time or the settle rule; (ended, error, interrupt, signal)."""
    ended, error, interrupted, value = "completed", None, None, None
    try:
        ex.initialize()
        chunk = max(1, round(0.05 / spec.base_step))  # progress every ~50 ms
        done_at = None
        while ex.tick < ex.stop_tick:
            check_stop()  # SIGINT / SIGTERM / SIGHUP, between steps
            ex.step(min(chunk, ex.stop_tick - ex.tick))
            progress.update(ex.time)
            if signal is None or opts.settle_after_s is None:
                continue
            if done_at is None and int(ex.get(*signal)) != 0:
                done_at = ex.time
            due = None if done_at is None else done_at + opts.settle_after_s
            if due is not None and ex.time >= due and _settled(profile, ex, due):
                ended = profile.signal_ended if profile else "signal_done"
                break
        if signal is not None:
            value = int(ex.get(*signal))
    except MasterError as exc:
        ended, error = "error", exc
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP (RunInterrupted)
        ended, interrupted = "interrupted", exc
    finally:
        progress.close()
    return ended, error, interrupted, value


def _run_in_folder(
    path: Path,
    name: str,
    opts: RunOptions,
    out: Path,
    folder: OutputFolder,
    profile: RunProfile | None,
) -> RunReport:
    """The body of :func:`run_ssp`, once ``out`` is locked and cleaned."""
    wall0 = time.perf_counter()
    loaded, deviations = _open(path, opts, profile)
    error: MasterError | None = None
    result: RunResult | None = None
    ended = "completed"
    signal_value: int | None = None
    interrupted: KeyboardInterrupt | None = None
    slaves: dict[str, Slave] = {}
    with loaded:
        spec = loaded.spec
        default_signal = profile.stop_signal(spec) if profile is not None else None
        signal = _split_signal(opts.stop_signal or default_signal, spec)  # closed by `with`
        factory = slave_factory(spec, opts)
        ticks = opts.limits.check_spec(spec)  # resource bounds, before any FMU is loaded
        folder.add("results.csv.part", "results.csv", "summary.json")
        csv = CsvObserver(out / "results.csv", None, interval=opts.interval, partial=True)

        def make(c: Component) -> Slave:
            slaves[c.name] = factory(c)
            return slaves[c.name]

        progress = _Progress(spec.start_time, spec.stop_time, opts.progress)
        pacer = _pacer(opts)
        try:
            config = ExecutionConfig.from_spec(
                spec, on_discard=opts.on_discard, strict_order=opts.strict_order
            )
            ex = Execution.from_spec(
                spec,
                config,
                observers=[csv] if pacer is None else [csv, pacer],  # the pacer last
                slave_factory=make,
            )
        except MasterError as exc:
            ex, error, ended = None, exc, "error"
        if ex is not None:
            try:
                with ex:
                    try:  # a bad --interval is reported by the CSV observer, as before
                        every = ex.ticks(opts.interval, "--interval") if opts.interval else 1
                    except ConfigError:
                        every = 1
                    opts.limits.check_results(
                        ticks // max(1, every) + 1, len(ex.output_names()), "results.csv"
                    )
                    ended, error, interrupted, signal_value = _step_to_end(
                        ex, spec, opts, signal, profile, progress
                    )
                    result = ex.result(results=csv.path)
            except OutputError as exc:  # raised while closing: the last rows not written
                error, ended = error or exc, "error"
    wall = time.perf_counter() - wall0

    summary: dict[str, Any] = {"scenario": name, "source": str(path), "ended": ended}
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
    if deviations:
        summary["contract_deviations"] = deviations
    cols, kind = None, "generic"
    try:
        cols = read_results_csv(out / "results.csv")
        extra = profile.summarise(spec, cols, signal_value) if profile is not None else None
        if extra is not None:
            kind = profile.kind
            summary.update(extra)
    except (OSError, KeyError, ValueError) as exc:
        summary["summary_error"] = f"summary not computed: {exc}"
        kind = "unknown" if cols is not None else kind
        cols = None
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
            "system_kind": kind,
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
    if opts.plots and cols is not None and cols["time"].size > 1:
        try:
            if kind != "generic" and profile is not None:
                files += profile.plot(spec, cols, out, name)
            elif kind == "generic":
                from .generic_report import SIGNAL_FILES, plot_signals

                folder.add(*SIGNAL_FILES)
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
