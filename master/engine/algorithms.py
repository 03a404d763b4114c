"""Co-simulation algorithms: who steps when, with which inputs, and when outputs publish.

One interface, :class:`Algorithm`, and its implementations, selected by name
(:data:`ALGORITHMS`, :func:`make_algorithm`):

``"jacobi"`` (:class:`Jacobi`)
    The components due at tick ``n`` take their inputs from one snapshot of
    the published outputs (the values at ``t_n``), all step, then the
    components whose step ends at ``t_{n+1}`` publish. Every connection
    carries one step of its source's delay.
``"gauss-seidel"`` (:class:`GaussSeidel`)
    The components due at a tick step one after the other in dependency order
    (:func:`~crane_cosim.master.engine.schedule.gauss_seidel_order`); each takes the
    outputs as they are when its turn comes and publishes its own right after
    its step. Only the loop-closing connections carry a delay.
``"jacobi-early"`` (:class:`EarlyPublication`)
    Jacobi with the multi-rate publication rule of Ecos 0.7.2: every input is
    written and every output read after every base tick, so a component
    slower than the base step publishes the outputs of its step at
    ``t_n + base``, not at the end of its step ``t_n + k * base``. The
    like-for-like reference of Ecos on multi-rate systems.

An algorithm receives the run-time records of the components (:class:`Node`,
with their bound exchange calls, built by the execution), fixes the stepping
order and the delayed connections once (:meth:`Algorithm.prepare`), and then
advances one base tick per :meth:`Algorithm.step`. Everything that does not
change from tick to tick (what each slot of the schedule's period gathers,
writes, steps and reads) is resolved into flat tuples in ``prepare``.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from time import perf_counter
from typing import Any, ClassVar

from crane_cosim.master.errors import ConfigError, FmuError
from crane_cosim.master.system import ALGORITHMS, Connection

from .schedule import gauss_seidel_order
from .slave import Slave, Variable

__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "EarlyPublication",
    "GaussSeidel",
    "Jacobi",
    "Link",
    "Node",
    "make_algorithm",
    "normalise_algorithm",
]

_log = logging.getLogger("crane_cosim.master.engine")
_SCHEDULE_LIMIT = 100_000  # precompute the due lists when lcm(k) is at most this


class Node:
    """Run-time record of one slave: its step, its bound exchange calls, its counters.

    Parameters
    ----------
    index : int
        Declaration index.
    slave : Slave
    k : int
        Step in base ticks.
    h : float
        Step [s].
    """

    __slots__ = (
        "discards",
        "failed",
        "gathers",
        "h",
        "index",
        "k",
        "name",
        "readers",
        "slave",
        "steps",
        "wall",
        "warnings",
        "writers",
    )

    def __init__(self, index: int, slave: Slave, k: int, h: float) -> None:
        self.index = index
        self.slave = slave
        self.name = slave.name
        self.k = k
        self.h = h
        #: Calls that copy the node's inputs from the published buffers into its input buffers.
        self.gathers: list[Callable[[], object]] = []
        #: Bound batched ``fmi2Set*`` calls from the input buffers.
        self.writers: list[Callable[[], None]] = []
        #: Bound batched ``fmi2Get*`` calls into this node's slice of the published buffers.
        self.readers: list[Callable[[], None]] = []
        self.steps = 0
        self.wall = 0.0
        self.warnings = 0
        self.discards = 0
        self.failed = False


#: ``(source node, source variable, destination node, destination variable)``.
Link = tuple[Node, Variable, Node, Variable]
#: Each connection as resolved and as declared.
_Wiring = Sequence[tuple[Link, Connection]]
#: The stepping order (component names) and the connections that carry a delay.
_Order = tuple[list[str], tuple[Connection, ...]]


class Algorithm(ABC):
    """Decides who steps at each tick, with which inputs, and when outputs are published.

    Parameters
    ----------
    on_discard : {"stop", "continue"}
        Whether a ``fmi2Discard`` of ``do_step`` stops the run or is counted
        and tolerated.

    Attributes
    ----------
    name : str
        The name it is selected by (one of :data:`ALGORITHMS`).
    order : tuple of str
        Stepping order of the components (after :meth:`prepare`).
    delayed_connections : tuple of Connection
        Connections carrying one step of delay (after :meth:`prepare`).
    """

    name: ClassVar[str]

    def __init__(self, on_discard: str = "stop") -> None:
        self.on_discard = on_discard
        self.order: tuple[str, ...] = ()
        self.delayed_connections: tuple[Connection, ...] = ()
        self._ordered: list[Node] = []
        self._schedule: list[tuple[Node, ...]] = []
        self._plans: list[Any] = []
        self._period = 0

    # -- set-up ------------------------------------------------------------
    def prepare(
        self,
        nodes: Sequence[Node],
        links: Sequence[Link],
        connections: Sequence[Connection],
        *,
        strict_order: bool = False,
    ) -> None:
        """Fix the order, the delayed connections and the per-slot plans (once).

        Parameters
        ----------
        nodes : sequence of Node
            In declaration order, their exchange calls bound.
        links : sequence of Link
            The connections, resolved.
        connections : sequence of Connection
            The same connections as declared (``links[i]`` is ``connections[i]``).
        strict_order : bool
            Refuse an algebraic loop (Gauss-Seidel).
        """
        order, delayed = self._order(
            nodes, tuple(zip(links, connections, strict=True)), strict_order
        )
        by_name = {n.name: n for n in nodes}
        self.order = tuple(order)
        self.delayed_connections = tuple(delayed)
        self._ordered = [by_name[nm] for nm in order]
        period = math.lcm(*(n.k for n in nodes))
        if period <= _SCHEDULE_LIMIT:
            ordered = self._ordered
            self._schedule = [tuple(n for n in ordered if r % n.k == 0) for r in range(period)]
            self._plans = [self._plan(r) for r in range(period)]
            self._period = period
        else:  # pragma: no cover - exotic step ratios: each tick planned when it comes
            self._schedule, self._plans, self._period = [], [], 0

    def _order(self, nodes: Sequence[Node], wiring: _Wiring, strict_order: bool) -> _Order:
        """Declaration order; every connection delayed (overridden by Gauss-Seidel)."""
        return [n.name for n in nodes], tuple(c for _, c in wiring)

    def due(self, n: int) -> tuple[Node, ...]:
        """The nodes that step at tick ``n``, in stepping order."""
        if self._period:
            return self._schedule[n % self._period]
        return tuple(node for node in self._ordered if n % node.k == 0)  # pragma: no cover

    @abstractmethod
    def _plan(self, n: int) -> Any:
        """What tick ``n`` does, as flat tuples (cached per slot of the period)."""

    # -- the loop ----------------------------------------------------------
    @abstractmethod
    def step(self, n: int, t: float) -> None:
        """Advance tick ``n`` (from ``t`` = the time of tick ``n``) to tick ``n + 1``.

        Raises
        ------
        FmuError
            A slave failed (its node is marked ``failed``); a tolerated discard
            is counted instead.
        """

    # -- shared bookkeeping ------------------------------------------------
    def advance(
        self, node: Node, do_step: Callable[[float, float], int], t: float, h: float
    ) -> None:
        """``do_step(t, h)`` of ``node``, timed and counted (warnings, tolerated discards).

        Raises
        ------
        FmuError
            The step failed and is not a tolerated discard (``node.failed`` is set).
        """
        t0 = perf_counter()
        try:
            status = do_step(t, h)
        except FmuError as exc:
            self.step_failed(node, exc, t0)
            return
        node.wall += perf_counter() - t0
        node.steps += 1
        if status:
            self.step_warning(node, t)

    def step_failed(self, node: Node, exc: FmuError, t0: float) -> None:
        """A ``do_step`` raised: count a tolerated discard, else mark the node and re-raise."""
        node.wall += perf_counter() - t0
        if exc.status in ("fmi2Discard", "fmi3Discard") and self.on_discard == "continue":
            node.discards += 1
            node.steps += 1
            _log.warning("%s (continuing: on_discard='continue')", exc)
            return
        node.failed = True
        raise exc

    @staticmethod
    def step_warning(node: Node, t: float) -> None:
        """Count and log a ``fmi2Warning`` of ``do_step``."""
        node.warnings += 1
        log = node.slave.get_log()
        _log.warning(
            "component %r at t=%.9g s: fmi2DoStep returned fmi2Warning%s",
            node.name,
            t,
            f": {log[-1]}" if log else "",
        )


class Jacobi(Algorithm):
    """Every due component steps from one snapshot; outputs publish at the end of a step."""

    def _readers_after(self, n: int) -> tuple[Node, ...]:
        """Whose outputs publish after tick ``n``: the nodes whose step ends at ``n + 1``."""
        return self.due(n + 1)

    def _writers_at(self, n: int) -> tuple[Node, ...]:
        """Whose inputs are written at tick ``n``: the nodes due."""
        return self.due(n)

    def _plan(self, n: int) -> tuple:
        """``(gathers, writers, steps, readers)`` of tick ``n``.

        ``steps`` holds ``(node, do_step, h)`` of every node due.
        """
        written = self._writers_at(n)
        return (
            tuple(g for d in written for g in d.gathers),
            tuple(w for d in written for w in d.writers),
            tuple((d, d.slave.do_step, d.h) for d in self.due(n)),
            tuple(r for d in self._readers_after(n) for r in d.readers),
        )

    def step(self, n: int, t: float) -> None:
        """Gather, write, step every due node, read those whose step ends now."""
        period = self._period
        gathers, writers, steps, readers = self._plans[n % period] if period else self._plan(n)
        for gather in gathers:
            gather()
        for write in writers:
            write()
        advance = self.advance
        for node, do_step, h in steps:
            advance(node, do_step, t, h)
        for read in readers:
            read()


class EarlyPublication(Jacobi):
    """Jacobi with Ecos 0.7.2's multi-rate rule: all inputs written, all outputs read, every tick.

    A component of step ``k * base`` steps at the ticks ``n % k == 0`` (with
    the inputs written at ``t_n``); its outputs are read after every tick, so
    the result of its step is visible from ``t_n + base``. Its inputs are
    written at every tick as well, as Ecos transfers every connection after
    every base step (``simulation.cpp``; ``fixed_step_algorithm.cpp`` reads an
    instance's outputs right after its step).
    """

    def _readers_after(self, n: int) -> tuple[Node, ...]:
        return tuple(self._ordered)

    def _writers_at(self, n: int) -> tuple[Node, ...]:
        return tuple(self._ordered)


class GaussSeidel(Algorithm):
    """The due components step one after the other; each publishes right after its step."""

    def _order(self, nodes: Sequence[Node], wiring: _Wiring, strict_order: bool) -> _Order:
        """Dependency order; the loop-closing connections are delayed."""
        flinks = []
        for (src, sv, dst, _), _c in wiring:
            ft = src.slave.direct_feedthrough(sv.name) if sv.causality == "output" else False
            flinks.append((src.name, dst.name, ft is not False))
        order = gauss_seidel_order([n.name for n in nodes], flinks, strict=strict_order)
        pos = {nm: i for i, nm in enumerate(order)}
        delayed = tuple(c for _, c in wiring if pos[c.start_component] >= pos[c.end_component])
        for c in delayed:
            _log.info("Gauss-Seidel: connection %s closes a loop: one step of delay", c)
        return order, delayed

    def _plan(self, n: int) -> tuple:
        """One ``(gathers, writers, (node, do_step, h), readers)`` per due node, in order."""
        return tuple(
            (tuple(d.gathers), tuple(d.writers), (d, d.slave.do_step, d.h), tuple(d.readers))
            for d in self.due(n)
        )

    def step(self, n: int, t: float) -> None:
        """Per due node in order: gather, write, step, read."""
        period = self._period
        plan = self._plans[n % period] if period else self._plan(n)
        advance = self.advance
        for gathers, writers, (node, do_step, h), readers in plan:
            for gather in gathers:
                gather()
            for write in writers:
                write()
            advance(node, do_step, t, h)
            for read in readers:
                read()


#: The implementation of each name of :data:`crane_cosim.master.system.ALGORITHMS`.
_REGISTRY: dict[str, type[Algorithm]] = dict(
    zip(ALGORITHMS, (Jacobi, GaussSeidel, EarlyPublication), strict=True)
)
for _name, _cls in _REGISTRY.items():
    _cls.name = _name


def normalise_algorithm(name: str) -> str:
    """``name`` as one of :data:`ALGORITHMS` (case, ``_`` and spaces ignored).

    Raises
    ------
    ConfigError
        Not an algorithm of the engine.
    """
    alg = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    if alg == "gaussseidel":
        alg = "gauss-seidel"
    if alg not in _REGISTRY:
        raise ConfigError(f"unknown algorithm {name!r}; use one of {', '.join(ALGORITHMS)}")
    return alg


def make_algorithm(name: str, on_discard: str = "stop") -> Algorithm:
    """A new instance of the algorithm called ``name`` (see :func:`normalise_algorithm`)."""
    return _REGISTRY[normalise_algorithm(name)](on_discard)
