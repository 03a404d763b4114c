"""The execution: owns the clock, the slaves, the exchange buffers and the loop.

:class:`Execution` builds the wiring once (:mod:`.wiring`), lets its
algorithm (:mod:`.algorithms`) advance one base tick at a time and calls the
observers (:mod:`.observers`) after every tick; :func:`run_system` runs a
:class:`~crane_cosim.master.system.SystemSpec` to its stop time into ``results.csv``.
Time is an integer tick count (:class:`~crane_cosim.master.engine.schedule.Clock`).
A status worse than warning stops the run cleanly: observers are finished
(files flushed and closed), every slave that did not fail is terminated,
every slave is freed. Semantics: ``docs/master.md``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from operator import attrgetter
from pathlib import Path
from time import perf_counter
from typing import Any

import numpy as np
from crane_cosim.master.errors import ConfigError, FmuError, MasterError
from crane_cosim.master.system import Component, Connection, ParameterValue, SystemSpec

from .algorithms import ALGORITHMS, Algorithm, Node, make_algorithm
from .config import ExecutionConfig
from .observers import Observer
from .results import ComponentStats, Probe, RunResult
from .schedule import Clock
from .slave import Slave, Variable
from .wiring import (
    KINDS,
    bind_exchange,
    coerce,
    resolve_links,
    resolve_observed,
    resolve_parameters,
)

__all__ = [
    "ALGORITHMS",
    "ComponentStats",
    "Execution",
    "ExecutionConfig",
    "Probe",
    "RunResult",
]

_log = logging.getLogger("crane_cosim.master.engine")


class Execution:
    """Runs a set of slaves: owns the clock, the exchange buffers and the loop.

    The execution takes ownership of ``slaves``: they are freed by
    :meth:`close` (also when construction or any later call fails).

    Call order: construct (or :meth:`from_spec`), optionally :meth:`set`
    parameters, :meth:`initialize` (done implicitly by the first step),
    :meth:`step` / :meth:`run_until` / :meth:`run` any number of times,
    :meth:`close` (or use the execution as a context manager).

    Parameters
    ----------
    slaves : sequence of Slave
        The simulators, in declaration order (ties of the ordering are broken by it).
    connections : sequence of Connection
        Output-to-input links between them.
    config : ExecutionConfig, optional
        Interval, steps, parameters, algorithm and failure handling
        (default ``ExecutionConfig()``).
    observers : sequence of Observer, optional
        Called after initialisation and after every tick
        (:class:`~crane_cosim.master.engine.observers.Observer`).
    **options
        Fields of :class:`~crane_cosim.master.engine.config.ExecutionConfig` that replace
        those of ``config`` (``start_time=``, ``stop_time=``, ``base_step=``,
        ``step_sizes=``, ``parameters=``, ``algorithm=``, ``on_discard=``,
        ``strict_order=``, ``max_init_rounds=``, ``init_tolerance=``).
    """

    def __init__(
        self,
        slaves: Sequence[Slave],
        connections: Sequence[Connection],
        config: ExecutionConfig | None = None,
        *,
        observers: Sequence[Observer] = (),
        **options: Any,
    ) -> None:
        self._closed = False
        self._initialized = False
        self._nodes: list[Node] = []
        self._slaves = list(slaves)
        self._observers: list[Observer] = list(observers)
        self._error: MasterError | None = None
        try:
            self.config = (config or ExecutionConfig()).with_options(**options)
            self._build(connections, self.config)
        except BaseException:
            self._closed = True
            _free_all(self._slaves)
            raise

    # ------------------------------------------------------------------
    # construction
    # ------------------------------------------------------------------
    @classmethod
    def from_spec(
        cls,
        spec: SystemSpec,
        config: ExecutionConfig | None = None,
        *,
        observers: Sequence[Observer] = (),
        slave_factory: Callable[[Component], Slave] | None = None,
        **options: Any,
    ) -> Execution:
        """Build an execution from a :class:`~crane_cosim.master.system.SystemSpec`.

        Parameters
        ----------
        spec : SystemSpec
        config : ExecutionConfig, optional
            Default: :meth:`ExecutionConfig.from_spec` of ``spec``.
        observers : sequence of Observer, optional
        slave_factory : callable, optional
            ``factory(component) -> Slave``; default:
            :func:`~crane_cosim.master.engine.fmpy_slave3.open_fmu_slave` of ``component.fmu``
            (an ``FmpySlave`` for FMI 2.0, an ``Fmpy3Slave`` for FMI 3.0).
        **options
            Fields of :class:`ExecutionConfig` replacing those of ``config``
            (``algorithm=None`` keeps it).
        """
        if config is None:
            config = ExecutionConfig.from_spec(spec, **options)
        else:
            if options.get("algorithm", "") is None:
                del options["algorithm"]
            config = config.with_options(**options)
        if slave_factory is None:
            from .fmpy_slave3 import open_fmu_slave  # FMI 2.0 or 3.0

            def slave_factory(c: Component) -> Slave:
                return open_fmu_slave(c.fmu, c.name)

        slaves: list[Slave] = []
        try:
            for comp in spec.components:
                slave = slave_factory(comp)
                slaves.append(slave)
                if slave.name != comp.name:
                    raise ConfigError(
                        f"slave factory returned {slave.name!r} for component {comp.name!r}"
                    )
        except BaseException:
            _free_all(slaves)
            raise
        return cls(slaves, spec.connections, config, observers=observers)

    def _build(self, connections: Sequence[Connection], config: ExecutionConfig) -> None:
        self._algorithm: Algorithm = make_algorithm(config.algorithm, config.on_discard)
        self.algorithm = config.algorithm
        step_sizes = config.step_sizes
        parameters = config.parameters
        if not self._slaves:
            raise ConfigError("a system needs at least one component")
        problems: list[str] = []
        by_name: dict[str, Slave] = {}
        for s in self._slaves:
            if s.name in by_name:
                problems.append(f"component name {s.name!r} is used twice")
            by_name[s.name] = s
        for name in list(step_sizes) + list(parameters):
            if name not in by_name:
                problems.append(f"settings given for unknown component {name!r}")
        if problems:
            raise ConfigError(problems[0], problems)

        start, stop = config.start_time, config.stop_time
        clock = Clock(start, config.base_step)
        self._clock = clock
        self.start_time = clock.start
        self.base_step = clock.base_step
        n_end = clock.tick_of(stop, "stop_time")
        if n_end < 1:
            raise ConfigError(f"stop_time = {stop!r} s must be after start_time = {start!r} s")
        self._n_end = n_end
        self.stop_time = clock.time(n_end)

        nodes: list[Node] = []
        for i, s in enumerate(self._slaves):
            ss = step_sizes.get(s.name)
            k = 1 if ss is None else clock.ticks(ss, f"step_size of component {s.name!r}")
            if k < 1:
                raise ConfigError(f"step_size of component {s.name!r} = {ss!r} s must be > 0")
            if n_end % k:
                raise ConfigError(
                    f"stop_time - start_time = {n_end} base steps is not a multiple of the "
                    f"step of component {s.name!r} ({k} base steps = {ss!r} s)"
                )
            nodes.append(Node(i, s, k, clock.duration(k)))
        self._nodes = nodes
        self._by_name = {n.name: n for n in nodes}
        self._tick = 0

        # -- connections ----------------------------------------------------
        self._connections = tuple(connections)
        links, sources_of = resolve_links(self._by_name, self._connections, problems)
        self._connected_inputs = set(sources_of)

        # -- parameters -----------------------------------------------------
        self._params = resolve_parameters(self._by_name, parameters, problems)
        self._pending: list[tuple[Node, Variable, Any]] = []

        # -- observed variables -------------------------------------------
        observed = resolve_observed(self._observers, self._resolve, problems)
        if problems:
            raise ConfigError(
                f"{len(problems)} problem(s): {problems[0]}"
                + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""),
                problems,
            )

        # -- published buffers, bound readers, input gathers and writers ---
        self._out, self._index = bind_exchange(nodes, links, observed)

        # -- order, delayed links, schedule --------------------------------
        alg = self._algorithm
        alg.prepare(nodes, links, self._connections, strict_order=config.strict_order)
        self.order: tuple[str, ...] = alg.order
        self.delayed_connections: tuple[Connection, ...] = alg.delayed_connections
        self._max_init_rounds = config.init_rounds_for(len(nodes))
        self._init_tolerance = config.init_tolerance
        self.init_rounds = 0
        self.init_settled = False
        self._loop_wall = 0.0

    # ------------------------------------------------------------------
    # names and values
    # ------------------------------------------------------------------
    def _resolve(self, full: str) -> tuple[Node, Variable]:
        """``"instance.variable"`` -> (node, variable); the longest instance prefix wins."""
        best = None
        for name, node in self._by_name.items():
            if full.startswith(name + ".") and (best is None or len(name) > len(best.name)):
                best = node
        if best is None:
            raise ConfigError(f"variable {full!r}: no component of that name")
        vname = full[len(best.name) + 1 :]
        var = best.slave.variables.get(vname)
        if var is None:
            raise ConfigError(f"variable {full!r}: component {best.name!r} has no {vname!r}")
        return best, var

    def _lookup(self, instance: str, variable: str) -> tuple[Node, Variable]:
        node = self._by_name.get(instance)
        if node is None:
            raise ConfigError(f"no component {instance!r}")
        var = node.slave.variables.get(variable)
        if var is None:
            raise ConfigError(f"component {instance!r} has no variable {variable!r}")
        return node, var

    @property
    def components(self) -> tuple[str, ...]:
        """Component names in declaration order."""
        return tuple(n.name for n in self._nodes)

    def slave(self, instance: str) -> Slave:
        """The slave of ``instance``."""
        return self._lookup_node(instance).slave

    def _lookup_node(self, instance: str) -> Node:
        node = self._by_name.get(instance)
        if node is None:
            raise ConfigError(f"no component {instance!r}")
        return node

    def output_names(self) -> list[str]:
        """All ``"instance.variable"`` outputs (real, integer, boolean), declaration order."""
        return [
            f"{n.name}.{v.name}"
            for n in self._nodes
            for v in n.slave.variables.values()
            if v.causality == "output" and v.kind in KINDS
        ]

    def probe(self, names: Sequence[str]) -> Probe:
        """A :class:`Probe` reading the published values of ``names`` (``"inst.var"``).

        Only outputs, connected sources and variables requested by an observer's
        ``variables`` at construction are published.
        """
        located = []
        for full in names:
            node, var = self._resolve(full)
            key = (node.name, var.name)
            if key not in self._index:
                raise ConfigError(
                    f"variable {full!r} is not published; list it in an observer's variables"
                )
            located.append(self._index[key])
        return Probe.over(self._out, names, located)

    def ticks(self, duration: float, what: str = "interval") -> int:
        """Whole number of base ticks in ``duration`` [s] (ConfigError if not whole)."""
        return self._clock.ticks(duration, what)

    # read-only views of fields that only the execution changes
    tick = property(attrgetter("_tick"), doc="Base ticks completed (int).")
    stop_tick = property(attrgetter("_n_end"), doc="Tick of ``stop_time`` (int).")
    initialized = property(attrgetter("_initialized"), doc="Whether :meth:`initialize` is done.")
    closed = property(attrgetter("_closed"), doc="Whether the slaves have been released.")
    error = property(attrgetter("_error"), doc="The MasterError that stopped the run, or None.")

    @property
    def time(self) -> float:
        """Current simulation time [s] (the time of :attr:`tick`)."""
        return self._clock.time(self._tick)

    def get(self, instance: str, variable: str) -> float | int | bool:
        """Value of a variable.

        Published variables (outputs, connected sources, observed ones) give
        the published value: for a component in the middle of a longer step,
        the value held since its last communication point. Other variables are
        read from the slave (not after :meth:`close`).
        """
        node, var = self._lookup(instance, variable)
        key = (node.name, var.name)
        if key in self._index:
            kind, j = self._index[key]
            v = self._out[kind][j]
            return bool(v) if kind == "boolean" else (int(v) if kind == "integer" else float(v))
        if var.kind == "string":
            raise ConfigError(f"{instance}.{variable}: string variables cannot be read")
        self._check_open()
        return node.slave.get_values(var.kind, [var.reference])[0]

    def set(self, instance: str, variable: str, value: ParameterValue) -> None:
        """Set a parameter or an unconnected input.

        Before :meth:`initialize` the value is applied with (and after) the
        system's parameters; afterwards it is written to the slave at once and
        held (a published copy updates at that component's next read).

        Raises
        ------
        ConfigError
            Unknown variable, value of the wrong kind, or a connected input
            (it would be overwritten at the next exchange).
        """
        self._check_open()
        node, var = self._lookup(instance, variable)
        if (node.name, var.name) in self._connected_inputs:
            raise ConfigError(f"{instance}.{variable} is a connected input; it cannot be set")
        v = coerce(value, var, f"set {instance}")
        if not self._initialized:
            self._pending.append((node, var, v))
            return
        try:
            node.slave.set_values(var.kind, [var.reference], [v])
        except BaseException as exc:
            self._shutdown(exc)
            raise

    # ------------------------------------------------------------------
    # running
    # ------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise ConfigError(
                "the execution is closed" + (f" ({self._error})" if self._error else "")
            )

    def _read_all(self) -> None:
        for n in self._nodes:
            for read in n.readers:
                read()

    def _exchange_all(self) -> None:
        for n in self._nodes:
            for gather in n.gathers:
                gather()
            for write in n.writers:
                write()

    def _settled(self, before: dict[str, np.ndarray]) -> bool:
        tol = self._init_tolerance
        for kind, arr in self._out.items():
            old = before[kind]
            if tol == 0.0 or kind != "real":
                if not np.array_equal(arr, old, equal_nan=kind == "real"):
                    return False
            elif not np.allclose(arr, old, rtol=tol, atol=tol, equal_nan=True):
                return False
        return True

    def initialize(self) -> None:
        """Set up, apply parameters, initialise, and exchange the initial outputs.

        Order: ``setup(start, stop)`` for all; parameters (the system's, then
        values given to :meth:`set`); ``enter_initialization`` for all; rounds
        of (every connected input from the current outputs, then every output
        read) until no published value changes or ``max_init_rounds`` is
        reached (then a warning is logged and :attr:`init_settled` is False);
        ``exit_initialization`` for all; outputs read once more. Observers are
        then started and see tick 0.
        """
        if self._initialized:
            return
        self._check_open()
        try:
            for n in self._nodes:
                n.slave.setup(self.start_time, self.stop_time)
            for node, var, value in self._params + self._pending:
                node.slave.set_values(var.kind, [var.reference], [value])
            self._pending = []
            for n in self._nodes:
                n.slave.enter_initialization()
            self._read_all()
            rounds = 0
            settled = False
            while rounds < self._max_init_rounds:
                before = {k: a.copy() for k, a in self._out.items()}
                self._exchange_all()
                self._read_all()
                rounds += 1
                if self._settled(before):
                    settled = True
                    break
            self.init_rounds = rounds
            self.init_settled = settled
            if not settled:
                _log.warning("initial outputs did not settle within %d exchange rounds", rounds)
            for n in self._nodes:
                n.slave.exit_initialization()
            self._read_all()
            self._initialized = True
            for obs in self._observers:
                obs.start(self)
            for obs in self._observers:
                obs.observe(self, 0, self.start_time)
        except BaseException as exc:
            self._shutdown(exc)
            raise

    def step(self, n_ticks: int = 1) -> None:
        """Advance by ``n_ticks`` base ticks (initialises first if needed).

        Raises
        ------
        ConfigError
            ``n_ticks`` negative or beyond ``stop_time``.
        FmuError
            A slave failed; the execution is closed cleanly before the raise.
        """
        if n_ticks < 0 or int(n_ticks) != n_ticks:
            raise ConfigError(f"n_ticks = {n_ticks!r} must be a whole number >= 0")
        self._check_open()
        if self._tick + n_ticks > self._n_end:
            raise ConfigError(
                f"cannot step {n_ticks} ticks from t={self.time!r} s: past stop_time "
                f"{self.stop_time!r} s"
            )
        if not self._initialized:
            self.initialize()
        if n_ticks:
            self._advance(int(n_ticks))

    def run_until(self, t: float) -> None:
        """Advance to time ``t`` [s] (on the tick grid, not before now, not past stop)."""
        target = self._clock.tick_of(t, "t")
        if target < self._tick:
            raise ConfigError(f"t = {t!r} s is before the current time {self.time!r} s")
        self.step(target - self._tick)

    def run(self) -> RunResult:
        """Advance to ``stop_time`` and return the :meth:`result` (does not close)."""
        self.step(self._n_end - self._tick)
        return self.result()

    def _advance(self, count: int) -> None:
        """The loop: ``count`` ticks of the algorithm, observers after each.

        Everything that does not change from tick to tick is resolved once by
        the algorithm (:meth:`~crane_cosim.master.engine.algorithms.Algorithm.prepare`), so
        that a tick is a few flat loops of calls.
        """
        observers = tuple(self._observers)
        step = self._algorithm.step
        time_of = self._clock.time
        n = self._tick
        end = n + count
        t = time_of(n)
        wall0 = perf_counter()
        try:
            while n < end:
                step(n, t)
                n += 1
                self._tick = n
                t = time_of(n)
                for obs in observers:
                    obs.observe(self, n, t)
        except BaseException as exc:
            self._loop_wall += perf_counter() - wall0
            self._shutdown(exc)
            raise
        self._loop_wall += perf_counter() - wall0

    # ------------------------------------------------------------------
    # results and shutdown
    # ------------------------------------------------------------------
    def result(self, results: Path | None = None) -> RunResult:
        """Summary of the run so far (see :class:`RunResult`)."""
        simulated = self._tick * self.base_step
        wall = self._loop_wall
        return RunResult(
            time=self.time,
            ticks=self._tick,
            algorithm=self.algorithm,
            order=self.order,
            delayed_connections=self.delayed_connections,
            init_rounds=self.init_rounds,
            init_settled=self.init_settled,
            components={
                n.name: ComponentStats(n.steps, n.h, n.k, n.wall, n.warnings, n.discards)
                for n in self._nodes
            },
            wall_time=wall,
            real_time_factor=simulated / wall if wall > 0 else math.inf,
            results=results,
            error=self._error,
        )

    def _shutdown(self, error: BaseException | None) -> None:
        """Finish observers, terminate the healthy slaves, free all (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if isinstance(error, MasterError):
            self._error = error
        if isinstance(error, FmuError) and error.component in self._by_name:
            self._by_name[error.component].failed = True
        first: BaseException | None = None
        try:
            for obs in self._observers:
                try:
                    obs.finish(self, error)
                except Exception as exc:
                    if error is None and first is None:
                        first = exc  # raised below: not logged as well
                    else:
                        _log.error("observer %r failed to finish: %s", obs, exc)
            if self._initialized:
                for n in self._nodes:
                    if n.failed:
                        continue
                    try:
                        n.slave.terminate()
                    except Exception as exc:
                        _log.warning("component %r: terminate failed: %s", n.name, exc)
        finally:
            for n in self._nodes:
                try:
                    n.slave.free()
                except Exception as exc:
                    _log.warning("component %r: free failed: %s", n.name, exc)
        if first is not None and error is None:
            raise first

    def close(self) -> None:
        """Finish the observers and release every slave (idempotent)."""
        self._shutdown(None)

    def __enter__(self) -> Execution:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._shutdown(exc)


def _free_all(slaves: Sequence[Slave]) -> None:
    """Free every slave, logging (not raising) a failure."""
    for s in slaves:
        try:
            s.free()
        except Exception as exc:
            _log.warning("component %r: free failed: %s", s.name, exc)
