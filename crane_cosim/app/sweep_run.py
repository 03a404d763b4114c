"""One run of a sweep, on a Dask worker: prepare its folder, run it, return its row.

:func:`execute_run` writes the run's system into its run folder (through the
sweep application, :class:`~crane_cosim.app.sweep_app.SweepApp`), runs it with
:func:`~crane_cosim.app.run.run_scenario` in another process and reads its
``summary.json`` into one table row. By default the process is a *warm worker*
of this process (:mod:`crane_cosim.app.warm`: one long-lived process per run in flight,
each FMU extracted and instantiated once and ``fmi2Reset`` between runs), else
(``RunTask.warm = False`` or a custom ``command``) a fresh subprocess
(``python -m crane_cosim.app.sweep --run-one RUN_DIR``). pythonfmu FMUs run inside the
host interpreter, so a process never hosts two runs at once; it is killed at
the run's time limit. A failing run is a row (``status = "failed"`` or
``"timeout"``), never an exception.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .sweep_app import DEFAULT_APP, get_app
from .sweep_spec import RunPoint

__all__ = ["RunTask", "execute_run", "result_row", "run_one"]

#: ``python -m`` name of the module whose ``--run-one`` runs a prepared run folder.
_RUN_ONE = f"{__package__}.sweep"


@dataclass(frozen=True)
class RunTask:
    """What a worker needs to execute one run (picklable).

    Parameters
    ----------
    point : RunPoint
    run_dir : str
        The run folder (created, and deleted afterwards unless ``keep``).
    layout : dict
        The sweep file's ``[layout]`` table (the application's; for the crane
        :func:`~crane_cosim.app.layouts.random_layout` keyword arguments).
    timeout_s : float
        Wall-time limit of the run's subprocess [s].
    settle_after_s, interval : float or None
        :class:`~crane_cosim.master.run.RunOptions` of the run (settle None: run to the stop time).
    keep : bool
        Keep the run folder.
    plots : bool
        Write the run's PNG figures (only useful with ``keep``).
    command : tuple of str, optional
        Command that runs a prepared run folder (its path is appended);
        default ``(<worker python>, "-m", "crane_cosim.app.sweep", "--run-one")``.
    fmu_dir : str, optional
        Folder of the FMUs on the worker (default: the application's, for the
        crane :func:`crane_cosim.app.resources.build_dir`).
    warm : bool
        Without ``command``: run in a warm worker of this process
        (:func:`crane_cosim.app.warm.shared_pool`: FMUs loaded once, reset between
        runs) instead of a fresh ``--run-one`` subprocess. Same results.
    app : str
        Import name of the sweep application's module
        (:func:`~crane_cosim.app.sweep_app.get_app`).
    swaps : tuple of str
        ``INSTANCE=FILE.fmu`` replacements of the run (``crane-cosim run --swap``,
        :attr:`~crane_cosim.master.run.RunOptions.swaps`), absolute paths.
    """

    point: RunPoint
    run_dir: str
    layout: dict[str, Any] = field(default_factory=dict)
    timeout_s: float = 600.0
    settle_after_s: float | None = None
    interval: float | None = 0.01
    keep: bool = False
    plots: bool = False
    command: tuple[str, ...] | None = None
    fmu_dir: str | None = None
    warm: bool = True
    app: str = DEFAULT_APP
    swaps: tuple[str, ...] = ()


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:500] if lines else ""


def result_row(point: RunPoint, status: str, error: str = "", **values: Any) -> dict[str, Any]:
    """One table row of ``point`` (``run``, ``index``, ``sample``, ``varied``, ``status``, ...)."""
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
    cmd = [*(task.command or (sys.executable, "-m", _RUN_ONE, "--run-one")), str(run_dir)]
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
        application's figures (:attr:`~crane_cosim.app.sweep_app.SweepApp.figures`,
        ``success`` by its rule) and ``wall_time_s`` (the whole task) and
        ``run_wall_time_s`` (the simulation, from ``summary.json``) [s]; from a
        warm worker also ``run_cpu_s``, its CPU time of the run [s].
    """
    t0 = time.perf_counter()
    point = task.point
    run_dir = Path(task.run_dir)
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    app = get_app(task.app)
    values: dict[str, Any] = {}
    try:
        try:
            fmu_dir = app.fmu_dir(task.fmu_dir)
            values = app.prepare(point.params, point.run_id, task.layout, run_dir, fmu_dir)
            (run_dir / "run.json").write_text(
                json.dumps(
                    {
                        "settle_after_s": task.settle_after_s,
                        "interval": task.interval,
                        "plots": task.plots,
                        "swaps": list(task.swaps),
                        "params": point.params,
                        "values": values,
                    },
                    indent=2,
                    default=str,
                )
            )
            if task.command is None:
                app.ensure_fmus(fmu_dir)
        except Exception as exc:  # a bad point is a failed row, never a crash
            return result_row(
                point,
                "failed",
                f"scenario: {type(exc).__name__}: {exc}",
                wall_time_s=time.perf_counter() - t0,
            )
        if task.command is None and task.warm:
            from .warm import shared_pool

            res = shared_pool().run(run_dir, task.timeout_s)
            returncode, err, cpu = res.returncode, res.stderr, res.cpu_s
        else:
            (returncode, err), cpu = _run_fresh(task, run_dir), None
        if returncode is None:
            return result_row(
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
        figures = {k: summary.get(k) for k in app.figures}
        if summary and "success" in app.figures:
            figures["success"] = app.success(summary)
        figures.update(values)  # from the run's preparation (e.g. n_obstacles)
        row_values = {
            **figures,
            "wall_time_s": time.perf_counter() - t0,
            "run_wall_time_s": summary.get("wall_time_s"),
        }
        if cpu is not None:  # warm workers report it (not a table column: it varies)
            row_values["run_cpu_s"] = cpu
        if returncode != 0 or not summary or summary.get("ended") == "error":
            reason = summary.get("error") or _last_line(err) or f"exit code {returncode}"
            return result_row(point, "failed", str(reason), **row_values)
        return result_row(point, "ok", **row_values)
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


def run_one(run_dir: Path, fmu_slave: Any = None) -> int:
    """``python -m crane_cosim.app.sweep --run-one RUN_DIR``: run a prepared run folder.

    ``fmu_slave``: :attr:`~crane_cosim.master.run.RunOptions.fmu_slave` of the run (a
    warm worker's FMU instances, :mod:`crane_cosim.app.warm`).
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
        swaps=tuple(cfg.get("swaps") or ()),
        fmu_slave=fmu_slave,
    )
    try:
        report = run_scenario(run_dir, opts)
    except MasterError as exc:
        print(f"crane-cosim sweep --run-one: error: {exc}", file=sys.stderr)
        return 2
    return 1 if report.summary.get("ended") == "error" else 0
