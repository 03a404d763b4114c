"""The types of a generic run: its options, its report and an application's profile.

Re-exported by :mod:`crane_cosim.master.run`, where they are used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from .limits import Limits

if TYPE_CHECKING:
    from .engine import RunResult, Slave
    from .errors import MasterError
    from .system import Component, SystemSpec

__all__ = ["RunOptions", "RunProfile", "RunReport"]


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
        Stop this long [s] after the stop signal (``stop_signal``, or the
        profile's) turns non-zero, instead of running to the stop time; with a
        profile that has a ``settled(ex, due)`` hook, only once it agrees (the
        crane's: the trolley at rest, :func:`crane_cosim.app.outcome.settled`).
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
    stop_signal : str, optional
        ``"instance.variable"`` (Integer or Boolean) whose turning non-zero
        starts the ``settle_after_s`` countdown; default: the profile's.
    limits : Limits
        Resource bounds checked before the run (:class:`~crane_cosim.master.limits.Limits`;
        ``crane_cosim.master.limits.NO_LIMITS`` lifts them all).
    real_time : float, optional
        Pace the run to the wall clock, ``real_time`` simulated seconds per
        wall-clock second (1 = real time; :class:`~crane_cosim.master.engine.pacing.Pacer`);
        None: as fast as possible. The figures go to ``summary["real_time"]``.
    real_time_tolerance : float
        Largest lateness of a step [s] for which a paced run still keeps up.
    fmu_slave : callable, optional
        ``fmu_slave(component) -> Slave`` for the FMUs run in process, instead
        of a new :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` each,
        e.g. a warm worker's kept instances (see
        :func:`~crane_cosim.master.run.slave_factory`).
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
    stop_signal: str | None = None
    limits: Limits = field(default_factory=Limits)
    real_time: float | None = None
    real_time_tolerance: float = 0.1
    fmu_slave: Callable[[Component], Slave] | None = None


@dataclass
class RunReport:
    """What a run produced: its folder, its summary, the engine's result and the error."""

    out_dir: Path
    summary: dict[str, Any]
    result: RunResult | None = None
    files: list[Path] = field(default_factory=list)
    error: MasterError | None = None


class RunProfile(Protocol):
    """What an application adds to a generic run (all hooks are called by :func:`run_ssp`).

    Attributes
    ----------
    kind : str
        ``summary["system_kind"]`` of a system the profile recognises.
    files : tuple of str
        File names the profile may write into the run folder (figures).
    contract_dir : Path or None
        Folder of block contracts that ``--swap`` FMUs are checked against
        (:mod:`.contracts`); None: no contract check.
    signal_ended : str
        ``summary["ended"]`` of a run stopped ``settle_after_s`` after the stop
        signal (generic runs: ``"signal_done"``).
    """

    kind: str
    files: tuple[str, ...]
    contract_dir: Path | None
    signal_ended: str

    def prepare(self, peek: SystemSpec | None) -> None:
        """Before the system is opened (e.g. build the application's missing FMUs)."""

    def adapt(self, spec: SystemSpec) -> SystemSpec:
        """The system to run, once opened (e.g. with a layout applied); re-validated."""

    def stop_signal(self, spec: SystemSpec) -> str | None:
        """Default ``"instance.variable"`` for ``settle_after_s`` (None: none).

        A profile may also define ``settled(ex, due) -> bool``: once ``due`` [s]
        (the signal's first non-zero time plus ``settle_after_s``) is past, the
        run stops only when it returns True (checked every ~50 ms).
        """

    def summarise(
        self, spec: SystemSpec, cols: dict[str, Any], signal_value: int | None
    ) -> dict[str, Any] | None:
        """The application's summary entries; None: not one of its systems.

        ``signal_value`` is the stop signal's last value (None without one).
        Raises OSError, KeyError or ValueError when the results do not allow it.
        """

    def plot(self, spec: SystemSpec, cols: dict[str, Any], out: Path, title: str) -> list[Path]:
        """Write the application's figures into ``out``; the files written."""
