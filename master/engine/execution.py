"""The execution: owns the clock, the slaves and the loop; algorithms and observers.

See ``docs/master.md`` for the semantics. In short:

- Time is an integer tick count (:class:`~crane_cosim.master.engine.schedule.Clock`). A run
  from ``start`` to ``stop`` is exactly ``N = (stop - start) / base_step``
  ticks; a component with step ``k * base_step`` steps at every tick ``n`` with
  ``n % k == 0``, from ``t_n`` to ``t_{n+k}``.
- Initialisation: setup, parameters, enter initialisation mode, exchange
  outputs in rounds until they settle, exit initialisation mode, read outputs.
- ``"jacobi"``: the components due at a tick take their inputs from one
  snapshot of the published outputs; a component's new outputs are published
  when the clock reaches the end of its step. Every connection therefore
  carries exactly one step of delay of its source.
- ``"gauss-seidel"``: the components due at a tick step one after the other
  in dependency order; each takes the outputs as they are when its turn comes
  and publishes its own right after its step. Only the connections that
  close a loop (:attr:`Execution.delayed_connections`) carry a delay.
- A status worse than warning stops the run cleanly: observers are finished
  (files flushed and closed), every slave that did not fail is terminated,
  every slave is freed. ``on_discard="continue"`` logs an ``fmi2Discard`` of
  ``fmi2DoStep`` as a warning and goes on.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from time import perf_counter
from typing import Any, Protocol

import numpy as np
from crane_cosim.master.errors import ConfigError, FmuError, MasterError
from crane_cosim.master.system import Component, Connection, ParameterValue, SystemSpec

from .schedule import Clock, gauss_seidel_order
from .slave import BUFFER_DTYPES, Slave, Variable

__all__ = [
    "ALGORITHMS",
    "ComponentStats",
    "Execution",
    "ObserverLike",
    "Probe",
    "RunResult",
    "run_system",
]

_log = logging.getLogger("crane_cosim.master.engine")

#: Orchestration algorithms understood by :class:`Execution`.
ALGORITHMS = ("jacobi", "gauss-seidel")

_KINDS = ("real", "integer", "boolean")
_SCHEDULE_LIMIT = 100_000  # precompute the due lists when lcm(k) is at most this


class ObserverLike(Protocol):
    """What the execution needs of an observer (see :mod:`crane_cosim.master.observers`)."""

    variables: Sequence[str] | None

    def start(self, execution: Execution) -> None: ...

    def observe(self, execution: Execution, tick: int, time: float) -> None: ...

    def finish(self, execution: Execution, error: BaseException | None) -> None: ...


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
        ``"jacobi"`` or ``"gauss-seidel"``.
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

    def read(self, out: np.ndarray) -> None:
        """Fill ``out`` (float64, length ``len(names)``) with the current values."""
        if self._fast:
            src, idx, _, _ = self._parts[0]
            np.take(src, idx, out=out, mode="clip")
            return
        for src, idx, pos, tmp in self._parts:
            np.take(src, idx, out=tmp, mode="clip")
            out[pos] = tmp


class _Node:
    """Run-time record of one slave (internal)."""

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
        self.gathers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.writers: list[Callable[[], None]] = []
        self.readers: list[Callable[[], None]] = []
        self.steps = 0
        self.wall = 0.0
        self.warnings = 0
        self.discards = 0
        self.failed = False


def _coerce(value: Any, var: Variable, where: str) -> Any:
    """Convert a parameter/input value to the variable's kind (ConfigError if impossible)."""
    kind = var.kind
    bad = ConfigError(f"{where}: value {value!r} does not fit {kind} variable {var.name!r}")
    if kind == "string":
        if not isinstance(value, str):
            raise bad
        return value
    if isinstance(value, str):
        raise bad
    if kind == "boolean":
        if isinstance(value, bool) or value in (0, 1):
            return bool(value)
        raise bad
    if kind == "integer":
        if isinstance(value, bool):
            raise bad
        if isinstance(value, float) and not value.is_integer():
            raise bad
        iv = int(value)
        if not -(2**31) <= iv < 2**31:
            raise bad
        return iv
    if isinstance(value, bool):
        raise bad
    fv = float(value)
    if not math.isfinite(fv):
        raise bad
    return fv


def _normalise_algorithm(name: str) -> str:
    alg = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    if alg == "gaussseidel":
        alg = "gauss-seidel"
    if alg not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {name!r}; use one of {', '.join(ALGORITHMS)}")
    return alg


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
    start_time, stop_time : float
        Experiment interval [s]; ``stop - start`` must be a whole number of
        every component's step.
    base_step : float
        Base tick [s].
    step_sizes : mapping of str to float or None, optional
        Communication step per component [s]; missing or None: ``base_step``.
    parameters : mapping of str to mapping, optional
        ``{component: {variable: value}}`` applied after setup, before
        initialisation mode.
    algorithm : {"jacobi", "gauss-seidel"}
    observers : sequence of Observer, optional
    on_discard : {"stop", "continue"}
        What an ``fmi2Discard`` from ``fmi2DoStep`` does.
    strict_order : bool
        Gauss-Seidel only: an algebraic loop (all its links from outputs with
        direct feedthrough, or undeclared) is a ConfigError instead of being
        cut before its first-declared component.
    max_init_rounds : int, optional
        Bound of the initial exchange rounds (default ``max(10, 2 n + 2)``
        for ``n`` components).
    init_tolerance : float
        Outputs settle when no value changes by more than
        ``init_tolerance * (1 + |value|)`` in a round (default 0: exact).
    """

    def __init__(
        self,
        slaves: Sequence[Slave],
        connections: Sequence[Connection],
        *,
        start_time: float = 0.0,
        stop_time: float = 1.0,
        base_step: float = 1e-3,
        step_sizes: Mapping[str, float | None] | None = None,
        parameters: Mapping[str, Mapping[str, ParameterValue]] | None = None,
        algorithm: str = "jacobi",
        observers: Sequence[ObserverLike] = (),
        on_discard: str = "stop",
        strict_order: bool = False,
        max_init_rounds: int | None = None,
        init_tolerance: float = 0.0,
    ) -> None:
        self._closed = False
        self._initialized = False
        self._nodes: list[_Node] = []
        self._slaves = list(slaves)
        self._observers: list[ObserverLike] = list(observers)
        self._error: MasterError | None = None
        try:
            self._build(
                connections,
                start_time,
                stop_time,
                base_step,
                dict(step_sizes or {}),
                dict(parameters or {}),
                algorithm,
                on_discard,
                strict_order,
                max_init_rounds,
                init_tolerance,
            )
        except BaseException:
            self._closed = True
            for s in self._slaves:
                try:
                    s.free()
                except Exception as exc:
                    _log.warning("component %r: free failed: %s", s.name, exc)
            raise

    # ------------------------------------------------------------------
    # construction
    # ------------------------------------------------------------------
    @classmethod
    def from_spec(
        cls,
        spec: SystemSpec,
        *,
        algorithm: str | None = None,
        observers: Sequence[ObserverLike] = (),
        slave_factory: Callable[[Component], Slave] | None = None,
        on_discard: str = "stop",
        strict_order: bool = False,
        max_init_rounds: int | None = None,
        init_tolerance: float = 0.0,
    ) -> Execution:
        """Build an execution from a :class:`~crane_cosim.master.system.SystemSpec`.

        Parameters
        ----------
        spec : SystemSpec
        algorithm : str, optional
            Overrides ``spec.algorithm``.
        observers : sequence of Observer, optional
        slave_factory : callable, optional
            ``factory(component) -> Slave``; default:
            :func:`~crane_cosim.master.engine.fmpy_slave3.open_fmu_slave` of ``component.fmu``
            (an ``FmpySlave`` for FMI 2.0, an ``Fmpy3Slave`` for FMI 3.0).
        on_discard, strict_order, max_init_rounds, init_tolerance
            As for :class:`Execution`.
        """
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
            for s in slaves:
                try:
                    s.free()
                except Exception as exc:
                    _log.warning("component %r: free failed: %s", s.name, exc)
            raise
        return cls(
            slaves,
            spec.connections,
            start_time=spec.start_time,
            stop_time=spec.stop_time,
            base_step=spec.base_step,
            step_sizes={c.name: c.step_size for c in spec.components},
            parameters={c.name: c.parameters for c in spec.components},
            algorithm=spec.algorithm if algorithm is None else algorithm,
            observers=observers,
            on_discard=on_discard,
            strict_order=strict_order,
            max_init_rounds=max_init_rounds,
            init_tolerance=init_tolerance,
        )

    def _build(
        self,
        connections: Sequence[Connection],
        start: float,
        stop: float,
        base: float,
        step_sizes: dict[str, float | None],
        parameters: dict[str, Mapping[str, ParameterValue]],
        algorithm: str,
        on_discard: str,
        strict_order: bool,
        max_init_rounds: int | None,
        init_tolerance: float,
    ) -> None:
        self.algorithm = _normalise_algorithm(algorithm)
        if on_discard not in ("stop", "continue"):
            raise ConfigError(f"on_discard = {on_discard!r}; use 'stop' or 'continue'")
        self._on_discard = on_discard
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

        clock = Clock(start, base)
        self._clock = clock
        self.start_time = clock.start
        self.base_step = clock.base_step
        n_end = clock.tick_of(stop, "stop_time")
        if n_end < 1:
            raise ConfigError(f"stop_time = {stop!r} s must be after start_time = {start!r} s")
        self._n_end = n_end
        self.stop_time = clock.time(n_end)

        nodes: list[_Node] = []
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
            nodes.append(_Node(i, s, k, clock.duration(k)))
        self._nodes = nodes
        self._by_name = {n.name: n for n in nodes}
        self._tick = 0

        # -- connections ----------------------------------------------------
        self._connections = tuple(connections)
        links: list[tuple[_Node, Variable, _Node, Variable]] = []
        sources_of: dict[tuple[str, str], Connection] = {}
        for c in self._connections:
            src = self._by_name.get(c.start_component)
            dst = self._by_name.get(c.end_component)
            if src is None or dst is None:
                missing = c.start_component if src is None else c.end_component
                problems.append(f"connection {c}: no component {missing!r}")
                continue
            sv = src.slave.variables.get(c.start_variable)
            dv = dst.slave.variables.get(c.end_variable)
            if sv is None:
                problems.append(
                    f"connection {c}: {src.name!r} has no variable {c.start_variable!r}"
                )
            if dv is None:
                problems.append(f"connection {c}: {dst.name!r} has no variable {c.end_variable!r}")
            if sv is None or dv is None:
                continue
            if sv.causality not in ("output", "local", "parameter", "calculatedParameter"):
                problems.append(f"connection {c}: start has causality {sv.causality!r}")
            if dv.causality != "input":
                problems.append(f"connection {c}: end has causality {dv.causality!r}, not input")
            if sv.kind != dv.kind:
                problems.append(f"connection {c}: {sv.kind} output to {dv.kind} input")
            elif sv.kind not in _KINDS:
                problems.append(f"connection {c}: {sv.kind} variables cannot be connected")
            key = (dst.name, dv.name)
            if key in sources_of:
                problems.append(f"connection {c}: input already fed by {sources_of[key]}")
            sources_of[key] = c
            links.append((src, sv, dst, dv))
        self._connected_inputs = set(sources_of)

        # -- parameters -----------------------------------------------------
        self._params: list[tuple[_Node, Variable, Any]] = []
        for cname, values in parameters.items():
            node = self._by_name[cname]
            for vname, value in values.items():
                var = node.slave.variables.get(vname)
                if var is None:
                    problems.append(f"parameter {cname}.{vname}: no such variable")
                    continue
                try:
                    self._params.append((node, var, _coerce(value, var, f"parameter {cname}")))
                except ConfigError as exc:
                    problems.append(exc.message)
        self._pending: list[tuple[_Node, Variable, Any]] = []

        # -- observed variables -------------------------------------------
        observed: list[tuple[_Node, Variable]] = []
        for obs in self._observers:
            names = getattr(obs, "variables", None)
            if names is None:
                continue
            for full in names:
                try:
                    node, var = self._resolve(full)
                except ConfigError as exc:
                    problems.append(exc.message)
                    continue
                if var.kind not in _KINDS:
                    problems.append(f"variable {full!r}: {var.kind} variables cannot be observed")
                    continue
                observed.append((node, var))
        if problems:
            raise ConfigError(
                f"{len(problems)} problem(s): {problems[0]}"
                + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""),
                problems,
            )

        # -- read lists and published buffers ------------------------------
        reads: dict[int, dict[str, list[Variable]]] = {
            n.index: {k: [] for k in _KINDS} for n in nodes
        }

        def want(node: _Node, var: Variable) -> None:
            lst = reads[node.index][var.kind]
            if var not in lst:
                lst.append(var)

        for n in nodes:
            for var in n.slave.variables.values():
                if var.causality == "output" and var.kind in _KINDS:
                    want(n, var)
        for src, sv, _, _ in links:
            want(src, sv)
        for node, var in observed:
            want(node, var)
        self._out: dict[str, np.ndarray] = {}
        self._index: dict[tuple[str, str], tuple[str, int]] = {}
        for kind in _KINDS:
            total = sum(len(reads[n.index][kind]) for n in nodes)
            self._out[kind] = np.zeros(total, dtype=BUFFER_DTYPES[kind])
            pos = 0
            for n in nodes:
                vlist = reads[n.index][kind]
                if not vlist:
                    continue
                view = self._out[kind][pos : pos + len(vlist)]
                n.readers.append(n.slave.reader(kind, [v.reference for v in vlist], view))
                for j, v in enumerate(vlist):
                    self._index[(n.name, v.name)] = (kind, pos + j)
                pos += len(vlist)

        # -- input gathers and writers ------------------------------------
        for n in nodes:
            for kind in _KINDS:
                mine = [(s, sv, dv) for s, sv, d, dv in links if d is n and dv.kind == kind]
                if not mine:
                    continue
                idx = np.array([self._index[(s.name, sv.name)][1] for s, sv, _ in mine], np.intp)
                buf = np.zeros(len(mine), dtype=BUFFER_DTYPES[kind])
                n.gathers.append((self._out[kind], idx, buf))
                n.writers.append(n.slave.writer(kind, [dv.reference for _, _, dv in mine], buf))

        # -- order, delayed links, schedule --------------------------------
        names = [n.name for n in nodes]
        if self.algorithm == "gauss-seidel":
            flinks = []
            for src, sv, dst, _ in links:
                ft = src.slave.direct_feedthrough(sv.name) if sv.causality == "output" else False
                flinks.append((src.name, dst.name, ft is not False))
            order = gauss_seidel_order(names, flinks, strict=strict_order)
            pos = {nm: i for i, nm in enumerate(order)}
            delayed = tuple(
                c for c in self._connections if pos[c.start_component] >= pos[c.end_component]
            )
        else:
            order = names
            delayed = self._connections
        self.order: tuple[str, ...] = tuple(order)
        self.delayed_connections: tuple[Connection, ...] = delayed
        self._ordered = [self._by_name[nm] for nm in order]
        self._gauss_seidel = self.algorithm == "gauss-seidel"
        period = math.lcm(*(n.k for n in nodes))
        if period <= _SCHEDULE_LIMIT:
            self._schedule = [
                tuple(n for n in self._ordered if r % n.k == 0) for r in range(period)
            ]
        else:  # pragma: no cover - exotic step ratios
            self._schedule = []
        for c in delayed if self._gauss_seidel else ():
            _log.info("Gauss-Seidel: connection %s closes a loop: one step of delay", c)

        if max_init_rounds is None:
            max_init_rounds = max(10, 2 * len(nodes) + 2)
        if int(max_init_rounds) < 1:
            raise ConfigError(f"max_init_rounds = {max_init_rounds!r} must be >= 1")
        self._max_init_rounds = int(max_init_rounds)
        if not (init_tolerance >= 0.0 and math.isfinite(init_tolerance)):
            raise ConfigError(f"init_tolerance = {init_tolerance!r} must be finite and >= 0")
        self._init_tolerance = float(init_tolerance)
        self.init_rounds = 0
        self.init_settled = False
        self._loop_wall = 0.0
        self._plans: list[tuple] | None = None  # built by the first _advance

    # ------------------------------------------------------------------
    # names and values
    # ------------------------------------------------------------------
    def _resolve(self, full: str) -> tuple[_Node, Variable]:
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

    def _lookup(self, instance: str, variable: str) -> tuple[_Node, Variable]:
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

    def _lookup_node(self, instance: str) -> _Node:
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
            if v.causality == "output" and v.kind in _KINDS
        ]

    def probe(self, names: Sequence[str]) -> Probe:
        """A :class:`Probe` reading the published values of ``names`` (``"inst.var"``).

        Only outputs, connected sources and variables requested by an observer's
        ``variables`` at construction are published.
        """
        kinds: list[str] = []
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for i, full in enumerate(names):
            node, var = self._resolve(full)
            key = (node.name, var.name)
            if key not in self._index:
                raise ConfigError(
                    f"variable {full!r} is not published; list it in an observer's variables"
                )
            kind, j = self._index[key]
            kinds.append(kind)
            g = groups.setdefault(kind, ([], []))
            g[0].append(j)
            g[1].append(i)
        parts = [
            (
                self._out[kind],
                np.array(idx, np.intp),
                np.array(pos, np.intp),
                np.zeros(len(idx), BUFFER_DTYPES[kind]),
            )
            for kind, (idx, pos) in groups.items()
        ]
        return Probe(names, kinds, parts)

    def ticks(self, duration: float, what: str = "interval") -> int:
        """Whole number of base ticks in ``duration`` [s] (ConfigError if not whole)."""
        return self._clock.ticks(duration, what)

    @property
    def tick(self) -> int:
        """Base ticks completed."""
        return self._tick

    @property
    def stop_tick(self) -> int:
        """Tick of ``stop_time``."""
        return self._n_end

    @property
    def time(self) -> float:
        """Current simulation time [s] (the time of :attr:`tick`)."""
        return self._clock.time(self._tick)

    @property
    def initialized(self) -> bool:
        """Whether :meth:`initialize` has completed."""
        return self._initialized

    @property
    def closed(self) -> bool:
        """Whether the slaves have been released."""
        return self._closed

    @property
    def error(self) -> MasterError | None:
        """The error that stopped the run, if any."""
        return self._error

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
        v = _coerce(value, var, f"set {instance}")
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
            for src, idx, buf in n.gathers:
                np.take(src, idx, out=buf, mode="clip")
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

    def _step_node(self, node: _Node, t: float) -> None:
        """Step one node, with its counters (the loop inlines the successful path)."""
        t0 = perf_counter()
        try:
            status = node.slave.do_step(t, node.h)
        except FmuError as exc:
            self._step_failed(node, exc, t0, t)
            return
        node.wall += perf_counter() - t0
        node.steps += 1
        if status == 1:
            self._step_warning(node, t)

    def _step_failed(self, node: _Node, exc: FmuError, t0: float, t: float) -> None:
        """A ``do_step`` raised: count a tolerated discard, else mark the node and re-raise."""
        node.wall += perf_counter() - t0
        if exc.status in ("fmi2Discard", "fmi3Discard") and self._on_discard == "continue":
            node.discards += 1
            node.steps += 1
            _log.warning("%s (continuing: on_discard='continue')", exc)
            return
        node.failed = True
        raise exc

    def _step_warning(self, node: _Node, t: float) -> None:
        node.warnings += 1
        log = node.slave.get_log()
        _log.warning(
            "component %r at t=%.9g s: fmi2DoStep returned fmi2Warning%s",
            node.name,
            t,
            f": {log[-1]}" if log else "",
        )

    def _due(self, n: int) -> tuple[_Node, ...]:  # pragma: no cover - exotic step ratios
        return tuple(node for node in self._ordered if n % node.k == 0)

    def _plan(self, n: int) -> tuple:
        """What tick ``n`` does, flattened (cached per slot of the schedule's period).

        Jacobi: ``(gathers, writers, steps, readers)`` with the gathers and writers
        of every node due at ``n``, ``(node, do_step, h)`` of each, and the readers
        of the nodes due at ``n + 1`` (whose step ends at ``n + 1``). Gauss-Seidel:
        one ``(gathers, writers, (node, do_step, h), readers)`` per due node, in order.
        """
        sched = self._schedule
        period = len(sched)
        due = sched[n % period] if period else self._due(n)
        if self._gauss_seidel:
            return tuple(
                (tuple(d.gathers), tuple(d.writers), (d, d.slave.do_step, d.h), tuple(d.readers))
                for d in due
            )
        after = sched[(n + 1) % period] if period else self._due(n + 1)
        return (
            tuple(g for d in due for g in d.gathers),
            tuple(w for d in due for w in d.writers),
            tuple((d, d.slave.do_step, d.h) for d in due),
            tuple(r for d in after for r in d.readers),
        )

    def _advance(self, count: int) -> None:
        """The loop: ``count`` ticks (no allocation beyond the time floats).

        Everything that does not change from tick to tick is resolved once: the
        plan of each slot of the schedule (:meth:`_plan`: the numpy gathers, the
        bound ``fmi2Set*`` writers, the ``do_step`` methods, the bound ``fmi2Get*``
        readers), so that a tick is a few flat loops of calls.
        """
        sched = self._schedule
        period = len(sched)
        plans = self._plans
        if plans is None:
            plans = self._plans = [self._plan(r) for r in range(period)] if period else []
        observers = tuple(self._observers)
        take = np.take
        gauss_seidel = self._gauss_seidel
        time_of = self._clock.time
        pc = perf_counter
        n = self._tick
        end = n + count
        t = time_of(n)
        wall0 = pc()
        node = None
        try:
            while n < end:
                plan = plans[n % period] if period else self._plan(n)
                if gauss_seidel:
                    for gathers, writers, (node, do_step, h), readers in plan:
                        for src, idx, buf in gathers:
                            take(src, idx, out=buf, mode="clip")
                        for write in writers:
                            write()
                        t0 = pc()
                        try:
                            status = do_step(t, h)
                        except FmuError as exc:
                            self._step_failed(node, exc, t0, t)
                            status = 0
                        else:
                            node.wall += pc() - t0
                            node.steps += 1
                        if status:
                            self._step_warning(node, t)
                        for read in readers:
                            read()
                else:
                    gathers, writers, steps, readers = plan
                    for src, idx, buf in gathers:
                        take(src, idx, out=buf, mode="clip")
                    for write in writers:
                        write()
                    for node, do_step, h in steps:
                        t0 = pc()
                        try:
                            status = do_step(t, h)
                        except FmuError as exc:
                            self._step_failed(node, exc, t0, t)
                            continue
                        node.wall += pc() - t0
                        node.steps += 1
                        if status:
                            self._step_warning(node, t)
                    for read in readers:
                        read()
                n += 1
                self._tick = n
                t = time_of(n)
                for obs in observers:
                    obs.observe(self, n, t)
        except BaseException as exc:
            self._loop_wall += pc() - wall0
            self._shutdown(exc)
            raise
        self._loop_wall += pc() - wall0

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


def run_system(
    spec: SystemSpec,
    out_dir: str | Path,
    *,
    algorithm: str | None = None,
    variables: Sequence[str] | None = None,
    interval: float | None = None,
    observers: Sequence[ObserverLike] = (),
    slave_factory: Callable[[Component], Slave] | None = None,
    on_discard: str = "stop",
    strict_order: bool = False,
    raise_errors: bool = True,
) -> RunResult:
    """Run ``spec`` from start to stop, streaming ``out_dir/results.csv``.

    Parameters
    ----------
    spec : SystemSpec
    out_dir : str or Path
        Created if missing; receives ``results.csv``.
    algorithm : str, optional
        Overrides ``spec.algorithm``.
    variables : sequence of str, optional
        ``"instance.variable"`` columns; default: every output.
    interval : float, optional
        Recording interval [s] (a whole number of base steps); default: every tick.
    observers : sequence of Observer, optional
        Further observers.
    slave_factory : callable, optional
        As for :meth:`Execution.from_spec` (default: FMUs through FMPy).
    on_discard, strict_order
        As for :class:`Execution`.
    raise_errors : bool
        If False, a :class:`~crane_cosim.master.errors.MasterError` raised during the run
        is returned in ``RunResult.error`` instead of raised (the results file
        holds every row up to the failure either way).

    Returns
    -------
    RunResult
    """
    from crane_cosim.master.observers import CsvObserver

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = CsvObserver(out / "results.csv", variables, interval=interval)
    ex = Execution.from_spec(
        spec,
        algorithm=algorithm,
        observers=[csv, *observers],
        slave_factory=slave_factory,
        on_discard=on_discard,
        strict_order=strict_order,
    )
    with ex:
        try:
            ex.run()
        except MasterError:
            if raise_errors:
                raise
    return ex.result(results=csv.path)
