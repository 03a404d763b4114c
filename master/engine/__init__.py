"""Execution engine of the co-simulation master (after libcosim's split).

- :mod:`.slave`: the :class:`Slave` interface (one simulator) and :class:`MockSlave`.
- :mod:`.fmpy_slave`: :class:`FmpySlave`, an FMI 2.0 co-simulation FMU through FMPy.
- :mod:`.schedule`: integer time (:class:`Clock`, the one owner of time) and the
  Gauss-Seidel order.
- :mod:`.algorithms`: the :class:`Algorithm` interface and its implementations
  :class:`Jacobi`, :class:`GaussSeidel` and :class:`EarlyPublication`.
- :mod:`.config`: :class:`ExecutionConfig`, the options of one execution.
- :mod:`.observers`: the :class:`Observer` interface (a Protocol) and the CSV,
  last-value and callback observers (re-exported by :mod:`crane_cosim.master.observers`).
- :mod:`.wiring`: connections, published buffers and bound exchange calls.
- :mod:`.results`: :class:`RunResult`, :class:`ComponentStats`, :class:`Probe`.
- :mod:`.fmpy_slave3`: :class:`~.fmpy_slave3.Fmpy3Slave` (FMI 3.0) and
  :func:`~.fmpy_slave3.open_fmu_slave`, which picks the class by ``fmiVersion``.
- :mod:`.execution`: :class:`Execution` (owns the clock and the loop).
- :mod:`.runner`: :func:`run_system` (a spec to ``results.csv``).
- :mod:`.pacing`: :class:`~.pacing.Pacer`, an observer that paces a run to the
  wall clock (real time).

Semantics: ``docs/master.md``.
"""

from __future__ import annotations

from .algorithms import ALGORITHMS, Algorithm, EarlyPublication, GaussSeidel, Jacobi
from .config import ExecutionConfig
from .execution import Execution
from .observers import Observer
from .results import ComponentStats, Probe, RunResult
from .runner import run_system
from .schedule import Clock, gauss_seidel_order
from .slave import STATUS_NAMES, MockSlave, Slave, Variable

__all__ = [
    "ALGORITHMS",
    "STATUS_NAMES",
    "Algorithm",
    "Clock",
    "ComponentStats",
    "EarlyPublication",
    "Execution",
    "ExecutionConfig",
    "FmpySlave",
    "GaussSeidel",
    "Jacobi",
    "MockSlave",
    "Observer",
    "Probe",
    "RunResult",
    "Slave",
    "Variable",
    "gauss_seidel_order",
    "run_system",
]


def __getattr__(name: str):
    # FmpySlave imports fmpy; load it only when asked for.
    if name == "FmpySlave":
        from .fmpy_slave import FmpySlave

        return FmpySlave
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
