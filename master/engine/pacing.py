"""Real-time pacing: an observer that holds an execution to the wall clock.

:class:`Pacer` is an ordinary observer (``start`` / ``observe`` / ``finish``,
the :class:`~crane_cosim.master.engine.observers.Observer` interface) that knows nothing
of the system it paces. Put it LAST in the observer list, so that the work of
the other observers (writing ``results.csv``) counts as part of the tick.

The schedule is absolute: tick ``n`` (simulation time ``t_n``) is due at the
wall time ``w_0 + (t_n - t_0) / factor``, where ``w_0`` is the wall time at
tick 0 (right after initialisation). After each tick the pacer

* sleeps until the tick's due time if the tick is early; the wake-up error
  (how long after the due time the sleep ended) is the *jitter*;
* else counts the tick as *late* by ``now - due`` and does not sleep. Later
  ticks stay on the same schedule, so a master that is fast enough on
  average catches up after a slow tick; one that is too slow falls further
  behind with every tick.

A run *keeps up* when no tick was later than ``tolerance`` (default
:data:`DEFAULT_TOLERANCE`). A run that does not keep up is not stopped: it goes
on at full speed, one warning is logged the first time the lateness passes the
tolerance, and :meth:`Pacer.report` says so.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from crane_cosim.master.errors import ConfigError

from .observers import Observer

if TYPE_CHECKING:
    from .execution import Execution

__all__ = ["DEFAULT_TOLERANCE", "Pacer"]

_log = logging.getLogger("crane_cosim.master.engine")

#: Largest lateness of a tick [s] for which a run still counts as keeping up.
DEFAULT_TOLERANCE = 0.1


class Pacer(Observer):
    """Pace an execution to ``factor`` times the wall clock (1 = real time).

    Parameters
    ----------
    factor : float
        Simulated seconds per wall-clock second (> 0): 1 real time, 2 twice as fast.
    tolerance : float
        Largest lateness [s] of a tick for which the run still keeps up.
    clock, sleep : callable, optional
        The wall clock [s] and the sleep function (default ``time.perf_counter``
        and ``time.sleep``); for tests.

    Attributes
    ----------
    ticks : int
        Ticks paced (tick 0 excluded).
    late_steps : int
        Ticks that ended after their due time.
    worst_lateness : float
        Largest lateness of a tick [s] (0 if none was late).
    """

    variables: tuple[str, ...] = ()  # reads no variable

    def __init__(
        self,
        factor: float = 1.0,
        *,
        tolerance: float = DEFAULT_TOLERANCE,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
            raise ConfigError(f"--real-time {factor!r}: the factor must be a finite number > 0")
        if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance >= 0):
            raise ConfigError(f"real-time tolerance {tolerance!r}: must be a finite number >= 0 s")
        self.factor = float(factor)
        self.tolerance = float(tolerance)
        self._clock, self._sleep = clock, sleep
        self._w0: float | None = None
        self._t0 = 0.0
        self.ticks = 0
        self.late_steps = 0
        self.worst_lateness = 0.0
        self._late_sum = 0.0
        self._last_lag = 0.0  # lateness of the last tick (negative: early)
        self._jitter_n = 0
        self._jitter_sum = 0.0
        self.worst_jitter = 0.0
        self._warned = False
        self._wall = 0.0

    def start(self, execution: Execution) -> None:
        """Nothing to do: the schedule starts at tick 0 (see :meth:`observe`)."""

    def observe(self, execution: Execution, tick: int, time: float) -> None:
        """Sleep until the tick's due time, or count it late."""
        now = self._clock()
        if self._w0 is None:  # tick 0 (or the first tick seen): the schedule's origin
            self._w0, self._t0 = now, time
            return
        self.ticks += 1
        due = self._w0 + (time - self._t0) / self.factor
        lag = now - due
        self._last_lag = lag
        if lag > 0.0:
            self.late_steps += 1
            self._late_sum += lag
            if lag > self.worst_lateness:
                self.worst_lateness = lag
                if lag > self.tolerance and not self._warned:
                    self._warned = True
                    _log.warning(
                        "real time x%g: t = %.6g s ended %.3g ms late (tolerance %.3g ms); "
                        "the run goes on as fast as it can",
                        self.factor,
                        time,
                        1e3 * lag,
                        1e3 * self.tolerance,
                    )
            return
        self._sleep(-lag)
        wake = self._clock() - due
        self._jitter_n += 1
        self._jitter_sum += wake
        if wake > self.worst_jitter:
            self.worst_jitter = wake

    def finish(self, execution: Execution, error: BaseException | None) -> None:
        """Record the wall time of the paced part."""
        if self._w0 is not None:
            self._wall = self._clock() - self._w0

    @property
    def kept_up(self) -> bool:
        """Whether no tick was later than :attr:`tolerance`."""
        return self.worst_lateness <= self.tolerance

    def report(self) -> dict[str, Any]:
        """The figures of the run, for ``summary.json`` (times in s).

        Keys: ``factor``, ``tolerance_s``, ``ticks``, ``late_steps``,
        ``worst_lateness_s``, ``mean_lateness_s`` (over the late ticks),
        ``final_lag_s`` (lateness of the last tick, negative: early),
        ``wake_jitter_mean_s`` / ``wake_jitter_max_s`` (sleep overshoot of
        the early ticks), ``wall_time_s`` (from tick 0), ``kept_up`` and
        ``message`` (one line).
        """
        mean_late = self._late_sum / self.late_steps if self.late_steps else 0.0
        jitter = self._jitter_sum / self._jitter_n if self._jitter_n else 0.0
        return {
            "factor": self.factor,
            "tolerance_s": self.tolerance,
            "ticks": self.ticks,
            "late_steps": self.late_steps,
            "worst_lateness_s": self.worst_lateness,
            "mean_lateness_s": mean_late,
            "final_lag_s": self._last_lag,
            "wake_jitter_mean_s": jitter,
            "wake_jitter_max_s": self.worst_jitter,
            "wall_time_s": self._wall,
            "kept_up": self.kept_up,
            "message": self.message(),
        }

    def message(self) -> str:
        """One line: kept up or not, late steps and worst lateness."""
        head = f"real time x{self.factor:g}: "
        figures = (
            f"{self.late_steps} of {self.ticks} steps late, worst lateness "
            f"{1e3 * self.worst_lateness:.3g} ms (tolerance {1e3 * self.tolerance:.3g} ms)"
        )
        if self.kept_up:
            return head + "kept up; " + figures
        return head + "could NOT keep up; " + figures
