"""Run a system from start to stop into ``results.csv``: :func:`run_system`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from crane_cosim.master.errors import MasterError
from crane_cosim.master.system import Component, SystemSpec

from .config import ExecutionConfig
from .execution import Execution
from .observers import CsvObserver, Observer
from .results import RunResult
from .slave import Slave

__all__ = ["run_system"]


def run_system(
    spec: SystemSpec,
    out_dir: str | Path,
    config: ExecutionConfig | None = None,
    *,
    variables: Sequence[str] | None = None,
    interval: float | None = None,
    observers: Sequence[Observer] = (),
    slave_factory: Callable[[Component], Slave] | None = None,
    raise_errors: bool = True,
    **options: Any,
) -> RunResult:
    """Run ``spec`` from start to stop, streaming ``out_dir/results.csv``.

    Parameters
    ----------
    spec : SystemSpec
    out_dir : str or Path
        Created if missing; receives ``results.csv``.
    config : ExecutionConfig, optional
        As for :meth:`Execution.from_spec`.
    variables : sequence of str, optional
        ``"instance.variable"`` columns; default: every output.
    interval : float, optional
        Recording interval [s] (a whole number of base steps); default: every tick.
    observers : sequence of Observer, optional
        Further observers.
    slave_factory : callable, optional
        As for :meth:`Execution.from_spec` (default: FMUs through FMPy).
    raise_errors : bool
        If False, a :class:`~crane_cosim.master.errors.MasterError` raised during the run
        is returned in ``RunResult.error`` instead of raised (the results file
        holds every row up to the failure either way).
    **options
        Fields of :class:`ExecutionConfig` (``algorithm=``, ``on_discard=`` ...).

    Returns
    -------
    RunResult
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = CsvObserver(out / "results.csv", variables, interval=interval)
    ex = Execution.from_spec(
        spec, config, observers=[csv, *observers], slave_factory=slave_factory, **options
    )
    with ex:
        try:
            ex.run()
        except MasterError:
            if raise_errors:
                raise
    return ex.result(results=csv.path)
