"""Observers: who records what an :class:`~crane_cosim.master.engine.Execution` computes.

Call order, made by the execution::

    start(execution)                     once, after initialisation
    observe(execution, tick, time)       at tick 0, then after every tick
    finish(execution, error)             once, always (also after a failure,
                                         also if start was never called)

``time`` is the time *after* the tick [s] (tick 0: the start time). An
observer lists the ``"instance.variable"`` names it needs in ``variables``
(None: every output) so that the execution publishes them; it reads them
through :meth:`~crane_cosim.master.engine.Execution.probe`, which copies values into a
preallocated row without allocating.

Recording interval: ``interval`` [s] (a whole number of base steps) or
``decimation`` (ticks) selects the ticks ``n`` with ``n % every == 0``; tick 0
is always among them, and the last tick only if it falls on that grid.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from crane_cosim.master.errors import ConfigError, OutputError

if TYPE_CHECKING:
    from .execution import Execution
    from .results import Probe, ProbeRows

__all__ = [
    "CallbackObserver",
    "CsvObserver",
    "LastValueObserver",
    "Observer",
]


@runtime_checkable
class Observer(Protocol):
    """The observer interface: what the execution calls (see the module docstring).

    Any object with these three methods and a ``variables`` attribute is an
    observer (structural typing); subclassing it explicitly inherits no-op
    hooks, so a subclass defines only the ones it needs.

    Attributes
    ----------
    variables : sequence of str or None
        ``"instance.variable"`` names the observer reads; None: every output.
    """

    variables: Sequence[str] | None = None

    def start(self, execution: Execution) -> None:
        """Called once after initialisation."""

    def observe(self, execution: Execution, tick: int, time: float) -> None:
        """Called at tick 0 and after every tick; ``time`` [s] is after the tick."""

    def finish(self, execution: Execution, error: BaseException | None) -> None:
        """Called once when the execution closes (``error``: why, if it failed)."""


#: Largest number of rows a CsvObserver keeps before writing them.
_BLOCK_ROWS = 256


def _every(execution: Execution, interval: float | None, decimation: int, who: str) -> int:
    if interval is not None:
        if decimation != 1:
            raise ConfigError(f"{who}: give interval or decimation, not both")
        every = execution.ticks(interval, f"{who} interval")
    else:
        every = decimation
    if int(every) != every or every < 1:
        raise ConfigError(f"{who}: recording every {every!r} ticks must be a whole number >= 1")
    return int(every)


def _check_decimation(decimation: int, who: str) -> int:
    if isinstance(decimation, bool) or int(decimation) != decimation or decimation < 1:
        raise ConfigError(f"{who}: decimation = {decimation!r} must be a whole number >= 1")
    return int(decimation)


class CsvObserver(Observer):
    """Streams ``time`` and ``<instance>.<variable>`` columns to a CSV file.

    Floats are written with ``repr`` (shortest round-trip form), integers and
    booleans as integers. The file is flushed every ``flush_every`` rows and
    closed by :meth:`finish`, so every recorded row up to a failure is on disk.

    Parameters
    ----------
    path : str or Path
        Output file (its folder is created).
    variables : sequence of str, optional
        Columns; default: every output of every component.
    interval : float, optional
        Recording interval [s]; default: every tick.
    decimation : int, optional
        Record every ``decimation``-th tick (alternative to ``interval``).
    flush_every : int, optional
        Rows between flushes (default 100).
    partial : bool, optional
        Write to ``<path>.part`` and rename it to ``path`` when the run
        finishes (also after a failure), so that ``path`` is always a complete
        file; a process killed outright leaves only the ``.part`` file.

    An ``OSError`` while writing (disk full, read-only) is raised as
    :class:`~crane_cosim.master.errors.OutputError` naming the file.
    """

    def __init__(
        self,
        path: str | Path,
        variables: Sequence[str] | None = None,
        *,
        interval: float | None = None,
        decimation: int = 1,
        flush_every: int = 100,
        partial: bool = False,
    ) -> None:
        self.path = Path(path)
        #: The file being written (``<path>.part`` with ``partial``, else ``path``).
        self.writing = self.path.with_name(self.path.name + ".part") if partial else self.path
        self.variables = None if variables is None else list(variables)
        self._interval = interval
        self._decimation = _check_decimation(decimation, "CsvObserver")
        if int(flush_every) != flush_every or flush_every < 1:
            raise ConfigError(f"CsvObserver: flush_every = {flush_every!r} must be >= 1")
        self._flush_every = int(flush_every)
        self._file: io.TextIOBase | None = None
        self._probe: Probe | None = None
        self.rows = 0

    def start(self, execution: Execution) -> None:
        """Open the file and write the header."""
        self._every = _every(execution, self._interval, self._decimation, "CsvObserver")
        names = self.variables if self.variables is not None else execution.output_names()
        self._probe = execution.probe(names)
        # rows wait in preallocated blocks (one per type) and are formatted together
        self._capacity = min(self._flush_every, _BLOCK_ROWS)
        self._rows = self._probe.rows(self._capacity)
        self._read = self._rows.read
        self._columns = [c + 1 for c in self._rows.columns]  # after "time"
        self._width = len(names) + 1
        self._times: list[float] = []
        self._pending = 0  # rows written since the last flush
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.writing, "w", newline="", encoding="utf-8")
            csv.writer(self._file).writerow(["time", *names])
        except OSError as exc:
            raise OutputError(self.writing, exc) from None

    def observe(self, execution: Execution, tick: int, time: float) -> None:
        """Record one row when ``tick`` is on the recording grid (written every ``flush_every``)."""
        if tick % self._every:
            return
        times = self._times
        self._read(len(times))
        times.append(time)
        self.rows += 1
        if len(times) == self._capacity:
            self._write_block()

    def _write_block(self) -> None:
        """Write the waiting rows (shortest round-trip floats); flush every ``flush_every``."""
        times, self._times = self._times, []
        if not times:
            return
        text = _format_rows(times, self._rows, self._columns, self._width)
        try:
            self._file.write(text)
            self._pending += len(times)
            if self._pending >= self._flush_every:
                self._file.flush()
                self._pending = 0
        except OSError as exc:
            raise OutputError(self.writing, exc) from None

    def finish(self, execution: Execution, error: BaseException | None) -> None:
        """Flush and close the file (and move ``<path>.part`` to ``path``).

        After a failed run (``error``) a second failure here is not raised: the
        first one is the run's error.
        """
        if self._file is None:
            return
        unwritten: OutputError | None = None
        try:
            self._write_block()  # the rows still waiting
        except OutputError as exc:
            unwritten = exc
        fh, self._file = self._file, None
        try:
            try:
                fh.flush()
            finally:
                fh.close()
            if self.writing != self.path:
                os.replace(self.writing, self.path)
        except OSError as exc:
            if error is None and unwritten is None:
                raise OutputError(self.writing, exc) from None
        if unwritten is not None and error is None:
            raise unwritten


def _format_rows(times: list[float], rows: ProbeRows, columns: list[np.ndarray], width: int) -> str:
    """CSV lines of ``times`` [s] and the first ``len(times)`` rows of ``rows``.

    Exactly ``repr`` of each float and of each integer, in one ``%``
    formatting pass over the whole block. A column that changes in fewer than
    a quarter of the rows (a slower component's held output) is formatted
    once per change; changes are found on the bits, so ``-0.0`` and ``0.0``
    stay distinct.
    """
    n = len(times)
    cells = np.empty((n, width), object)
    cells[:, 0] = times
    conv = ["%r"] * width
    for block, cols in zip(rows.blocks, columns, strict=True):
        values = block[:n]
        cells[:, cols] = values.astype(object)
        code = "%r" if values.dtype.kind == "f" else "%d"
        bits = values.view(np.int64) if values.dtype == np.float64 else values
        changed = np.ones(values.shape, bool)
        np.not_equal(bits[1:], bits[:-1], out=changed[1:])
        counts = np.count_nonzero(changed, axis=0)
        for j, col in enumerate(cols.tolist()):
            if counts[j] * 4 < n:  # held: one string per change
                new = changed[:, j]
                text = np.array([code % v for v in values[new, j].tolist()], object)
                cells[:, col] = text[np.cumsum(new) - 1]
                conv[col] = "%s"
            else:
                conv[col] = code
    return (",".join(conv) + "\n") * n % tuple(cells.ravel().tolist())


class LastValueObserver(Observer):
    """Keeps the latest values of some variables (one preallocated row).

    Parameters
    ----------
    variables : sequence of str, optional
        ``"instance.variable"`` names; default: every output.
    """

    def __init__(self, variables: Sequence[str] | None = None) -> None:
        self.variables = None if variables is None else list(variables)
        self.time: float | None = None
        self.tick: int | None = None
        self._names: list[str] = []
        self._row = np.zeros(0)

    def start(self, execution: Execution) -> None:
        """Resolve the variables."""
        self._names = list(self.variables or execution.output_names())
        self._probe = execution.probe(self._names)
        self._kinds = dict(zip(self._names, self._probe.kinds, strict=True))
        self._pos = {n: i for i, n in enumerate(self._names)}
        self._row = np.zeros(len(self._names))

    def observe(self, execution: Execution, tick: int, time: float) -> None:
        """Copy the current values."""
        self._probe.read(self._row)
        self.time = time
        self.tick = tick

    def value(self, name: str) -> float | int | bool:
        """Latest value of ``"instance.variable"``."""
        if name not in self._pos:
            raise ConfigError(f"LastValueObserver does not record {name!r}")
        v = float(self._row[self._pos[name]])
        kind = self._kinds[name]
        return bool(v) if kind == "boolean" else (int(v) if kind == "integer" else v)

    def values(self) -> dict[str, float | int | bool]:
        """All latest values by name."""
        return {n: self.value(n) for n in self._names}


class CallbackObserver(Observer):
    """Calls ``callback(execution, tick, time)`` on the recording grid (a progress hook).

    Parameters
    ----------
    callback : callable
        ``callback(execution, tick, time)``; ``time`` [s] is after the tick.
    interval : float, optional
        Interval between calls [s]; default: every tick.
    decimation : int, optional
        Call every ``decimation``-th tick (alternative to ``interval``).
    variables : sequence of str, optional
        Extra variables to publish so that the callback can ``execution.get`` them.
    on_finish : callable, optional
        ``on_finish(execution, error)`` when the execution closes.
    """

    def __init__(
        self,
        callback: Callable[[Execution, int, float], Any],
        *,
        interval: float | None = None,
        decimation: int = 1,
        variables: Sequence[str] | None = None,
        on_finish: Callable[[Execution, BaseException | None], Any] | None = None,
    ) -> None:
        self._callback = callback
        self._interval = interval
        self._decimation = _check_decimation(decimation, "CallbackObserver")
        self.variables = None if variables is None else list(variables)
        self._on_finish = on_finish
        self._every = 1

    def start(self, execution: Execution) -> None:
        """Compute the call interval in ticks."""
        self._every = _every(execution, self._interval, self._decimation, "CallbackObserver")

    def observe(self, execution: Execution, tick: int, time: float) -> None:
        """Call the callback on the grid."""
        if tick % self._every == 0:
            self._callback(execution, tick, time)

    def finish(self, execution: Execution, error: BaseException | None) -> None:
        """Call ``on_finish`` if given."""
        if self._on_finish is not None:
            self._on_finish(execution, error)
