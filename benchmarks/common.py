"""Helpers shared by the hand-run benchmarks run as ``python -m benchmarks.X``.

:func:`run_in_process`: a system run in our engine with plain FMPy slaves (no
run guards, no isolation), as the engine measurements need it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from crane_cosim.master.engine import Execution
from crane_cosim.master.engine.fmpy_slave import FmpySlave
from crane_cosim.master.engine.results import RunResult
from crane_cosim.master.observers import Observer
from crane_cosim.master.system import SystemSpec

__all__ = ["run_in_process"]


def run_in_process(
    spec: SystemSpec, observers: Sequence[Observer], clock: Callable[[], float]
) -> tuple[RunResult, float]:
    """Initialise and run ``spec`` with one :class:`FmpySlave` per component.

    Returns the result and ``clock()`` read right after initialisation (the
    end of the set-up, in the caller's clock: wall or CPU time [s]).
    """
    with Execution.from_spec(
        spec, observers=list(observers), slave_factory=lambda c: FmpySlave(c.fmu, c.name)
    ) as ex:
        ex.initialize()
        ready = clock()
        return ex.run(), ready
