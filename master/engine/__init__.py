"""Execution engine of the co-simulation master (after libcosim's split).

- :mod:`.slave`: the :class:`Slave` interface (one simulator) and :class:`MockSlave`.
- :mod:`.fmpy_slave`: :class:`FmpySlave`, an FMI 2.0 co-simulation FMU through FMPy.
- :mod:`.schedule`: integer time (:class:`Clock`) and the Gauss-Seidel order.
- :mod:`.fmpy_slave3`: :class:`~.fmpy_slave3.Fmpy3Slave` (FMI 3.0) and
  :func:`~.fmpy_slave3.open_fmu_slave`, which picks the class by ``fmiVersion``.
- :mod:`.execution`: :class:`Execution` (owns the clock and the loop) and
  :func:`run_system`.
- :mod:`.pacing`: :class:`~.pacing.Pacer`, an observer that paces a run to the
  wall clock (real time).

Observers live in :mod:`crane_cosim.master.observers`. Semantics: ``docs/master.md``.
"""

from __future__ import annotations

from .execution import ALGORITHMS, ComponentStats, Execution, Probe, RunResult, run_system
from .schedule import Clock, gauss_seidel_order
from .slave import STATUS_NAMES, MockSlave, Slave, Variable

__all__ = [
    "ALGORITHMS",
    "STATUS_NAMES",
    "Clock",
    "ComponentStats",
    "Execution",
    "FmpySlave",
    "MockSlave",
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
