"""What a run reports and how observers read values: :class:`RunResult`, :class:`Probe`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from crane_cosim.master.errors import MasterError
from crane_cosim.master.system import Connection

from .slave import BUFFER_DTYPES

__all__ = ["ComponentStats", "Probe", "ProbeRows", "RunResult"]


@dataclass(frozen=True)
class ComponentStats:
    """Per-component counters of a run.

    Parameters
    ----------
    steps : int
        Completed ``do_step`` calls (discarded steps included).
    step_size : float
        Communication step [s].
    ticks_per_step : int
        Step size in base ticks (the ``k`` of the multi-rate schedule).
    wall_time : float
        Cumulative wall-clock time spent in ``do_step`` [s].
    warnings, discards : int
        Steps that returned ``fmi2Warning`` / (tolerated) ``fmi2Discard``.
    """

    steps: int
    step_size: float
    ticks_per_step: int
    wall_time: float
    warnings: int
    discards: int


@dataclass(frozen=True)
class RunResult:
    """Summary of a run (also of a run stopped by an error).

    Parameters
    ----------
    time : float
        Simulation time reached [s].
    ticks : int
        Base ticks completed.
    algorithm : str
        One of :data:`~crane_cosim.master.engine.algorithms.ALGORITHMS`.
    order : tuple of str
        Stepping order of the components.
    delayed_connections : tuple of Connection
        Connections carrying one step of delay (all of them for Jacobi, the
        loop-closing ones for Gauss-Seidel).
    init_rounds : int
        Output exchange rounds used in initialisation.
    init_settled : bool
        Whether the initial outputs settled within the allowed rounds.
    components : dict of str to ComponentStats
    wall_time : float
        Wall-clock time of the stepping loop [s].
    real_time_factor : float
        Simulated time / wall time of the stepping loop (inf if no wall time).
    results : Path or None
        The results file, when written by :func:`run_system`.
    error : MasterError or None
        The error that stopped the run, if any.
    """

    time: float
    ticks: int
    algorithm: str
    order: tuple[str, ...]
    delayed_connections: tuple[Connection, ...]
    init_rounds: int
    init_settled: bool
    components: dict[str, ComponentStats]
    wall_time: float
    real_time_factor: float
    results: Path | None = None
    error: MasterError | None = None


class Probe:
    """Reads a fixed list of published values into a float64 row (no allocation).

    Obtained from :meth:`Execution.probe`. Integers and booleans are read as
    floats (exact below 2**53).
    """

    def __init__(self, names: Sequence[str], kinds: Sequence[str], parts: list[tuple]) -> None:
        self.names: tuple[str, ...] = tuple(names)
        self.kinds: tuple[str, ...] = tuple(kinds)
        self._parts = parts
        n = len(self.names)
        self._fast = (
            len(parts) == 1
            and parts[0][3].dtype == np.float64
            and np.array_equal(parts[0][2], np.arange(n))
        )
        # per part: src.take(idx, out=tmp, mode="clip") bound once (no Python frame), the
        # positions in the row, the values gathered (see read)
        self._gathers = tuple(
            (partial(src.take, idx, None, tmp, "clip"), pos, tmp) for src, idx, pos, tmp in parts
        )

    @classmethod
    def over(
        cls,
        published: Mapping[str, np.ndarray],
        names: Sequence[str],
        located: Sequence[tuple[str, int]],
    ) -> Probe:
        """A probe of ``names``, each at ``(kind, position)`` in the ``published`` buffers."""
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for i, (kind, j) in enumerate(located):
            g = groups.setdefault(kind, ([], []))
            g[0].append(j)
            g[1].append(i)
        parts = [
            (
                published[kind],
                np.array(idx, np.intp),
                np.array(pos, np.intp),
                np.zeros(len(idx), BUFFER_DTYPES[kind]),
            )
            for kind, (idx, pos) in groups.items()
        ]
        return cls(names, [kind for kind, _ in located], parts)

    def read(self, out: np.ndarray) -> None:
        """Fill ``out`` (float64, length ``len(names)``) with the current values."""
        if self._fast:
            src, idx, _, _ = self._parts[0]
            src.take(idx, None, out, "clip")
            return
        for gather, pos, tmp in self._gathers:  # (methods, not numpy's Python-level wrappers)
            gather()
            out.put(pos, tmp)

    def rows(self, count: int) -> ProbeRows:
        """``count`` rows to read the values into, in their own types (:class:`ProbeRows`)."""
        return ProbeRows(self._parts, count)


class ProbeRows:
    """A block of ``count`` rows of a probe's values, one array per type, no conversion.

    Obtained from :meth:`Probe.rows`. Row ``r`` of every block is filled by
    :meth:`read` with one bound ``take`` per type (no Python frame, no
    float conversion of integers).

    Attributes
    ----------
    blocks : list of numpy.ndarray
        Per type of the probe's values (float64, int32): shape ``(count, m)``.
    columns : list of numpy.ndarray
        Per block: the positions of its ``m`` columns in the probe's names.
    """

    def __init__(self, parts: list[tuple], count: int) -> None:
        self.blocks = [np.zeros((count, len(idx)), tmp.dtype) for _, idx, _, tmp in parts]
        self.columns = [pos for _, _, pos, _ in parts]
        self._reads = [
            tuple(
                partial(src.take, idx, None, block[r], "clip")
                for (src, idx, _, _), block in zip(parts, self.blocks, strict=True)
            )
            for r in range(count)
        ]

    def read(self, row: int) -> None:
        """Copy the current values into row ``row`` of every block."""
        for take in self._reads[row]:
            take()
