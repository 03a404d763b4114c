"""Parameter sweeps and Monte Carlo studies on Dask: the generic machinery.

A *sweep file* (TOML or JSON, see ``docs/sweeps.md``) names a base and the
parameters to vary (:mod:`crane_cosim.app.sweep_spec`); :func:`sweep` expands it into
runs, runs them on a Dask cluster (:func:`~crane_cosim.app.sweep_run.execute_run`: each
run in a warm worker, :mod:`crane_cosim.app.warm`) and gathers each run's
``summary.json`` figures into one table, ``DIR/sweep.csv`` (and
``DIR/sweep.parquet`` when pyarrow is importable), plus PNG plots
(:mod:`crane_cosim.app.sweep_table`). What a run *is* (its parameters, its system, its
table columns, its success rule) is the sweep application's
(:class:`~crane_cosim.app.sweep_app.SweepApp`); ``crane-cosim sweep`` uses the crane
application, :mod:`crane_cosim.app.crane_sweep`.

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
import json
import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crane_cosim.master.errors import ConfigError
from crane_cosim.master.outdir import lock_folder

from .sweep_app import get_app
from .sweep_run import RunTask, execute_run, result_row, run_one
from .sweep_spec import RunPoint, SweepSpec, expand, load_sweep, parse_sweep
from .sweep_table import (
    STATUSES,
    WALL_COLUMNS,
    append_row,
    flat_row,
    read_journal,
    rewrite_journal,
    write_csv,
    write_parquet,
)
from .sweep_table import plots as sweep_plots

__all__ = [
    "WALL_COLUMNS",
    "RunPoint",
    "RunTask",
    "SweepResult",
    "SweepSpec",
    "execute_run",
    "expand",
    "load_sweep",
    "main",
    "parse_sweep",
    "sweep",
    "sweep_command",
]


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


class _Bar:
    """Runs done, with the count of each status, as the project's bar (master.progress)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        from crane_cosim.master.progress import progress_bar

        self.counts = dict.fromkeys(STATUSES, 0)
        self.bar = progress_bar(total, unit=" runs", desc="sweep", initial=done, enabled=enabled)

    def add(self, status: str) -> None:
        self.counts[status] = self.counts.get(status, 0) + 1
        self.bar.set_postfix_str("  ".join(f"{k} {v}" for k, v in self.counts.items()), False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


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
        FMU folder on the workers (default: the application's; for the crane
        :func:`crane_cosim.app.resources.build_dir`, where ``crane-cosim run`` builds
        them on first use).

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
        done = read_journal(journal)
        rewrite_journal(journal, done)  # drop a torn last line before appending to it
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
                    app=spec.app,
                )
                for p in pending
            ]
            _run_tasks(tasks, journal, done, scheduler, workers, progress, len(points))
        if not keep:
            with contextlib.suppress(OSError):
                (out / "runs").rmdir()  # only when empty
        figures = get_app(spec.app).figures
        rows = [flat_row(done[p.run_id], spec.varied, figures) for p in points if p.run_id in done]
        columns = ["run", "index", "sample", *spec.varied, "status", "error", *figures]
        columns += list(WALL_COLUMNS)
        table = out / "sweep.csv"
        write_csv(table, rows, columns)
        parquet = write_parquet(out / "sweep.parquet", rows, columns)
        figs = sweep_plots(spec, rows, out / "plots") if plots and rows else []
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
                    row = result_row(task.point, "failed", f"dask: {type(exc).__name__}: {exc}")
                done[row["run"]] = row
                append_row(journal, row)
                bar.add(row["status"])
    finally:
        bar.close()


# ---------------------------------------------------------------------------
# Command line


def sweep_command(
    sweep_file: Path,
    out: Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    keep_runs: bool = False,
) -> int:
    """``crane-cosim sweep``: run a sweep file; exit code 0 if every run is ok, else 1.

    Parameters
    ----------
    sweep_file : Path
        The sweep file (TOML or JSON).
    out : Path, optional
        Output folder (default: ``results/<sweep>``).
    scheduler : str, optional
        Address of a running Dask scheduler (default: a local cluster).
    workers : int, optional
        Local worker processes.
    keep_runs : bool
        Keep each run's folder (False: as the sweep file says).
    """
    res = sweep(
        Path(sweep_file),
        Path(out) if out else None,
        scheduler=scheduler,
        workers=workers,
        keep_runs=True if keep_runs else None,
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
    """``python -m crane_cosim.app.sweep``: ``--run-one RUN_DIR`` (a worker's run) or a sweep."""
    p = argparse.ArgumentParser(prog="python -m crane_cosim.app.sweep")
    p.add_argument("--run-one", metavar="RUN_DIR", help="run one prepared run folder")
    p.add_argument("sweep_file", nargs="?", metavar="SWEEP_FILE")
    p.add_argument("--scheduler", metavar="ADDRESS")
    p.add_argument("--workers", type=int, metavar="N")
    p.add_argument("--out", metavar="DIR")
    p.add_argument("--keep-runs", action="store_true")
    args = p.parse_args(argv)
    if args.run_one:
        return run_one(Path(args.run_one))
    if not args.sweep_file:
        p.error("SWEEP_FILE or --run-one RUN_DIR is required")
    try:
        return sweep_command(
            Path(args.sweep_file),
            Path(args.out) if args.out else None,
            scheduler=args.scheduler,
            workers=args.workers,
            keep_runs=args.keep_runs,
        )
    except ConfigError as exc:
        print(f"crane-cosim sweep: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
