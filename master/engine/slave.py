"""The slave interface (one simulator) and a pure-Python mock slave for tests.

A *slave* is one instance of a co-simulation unit. The engine talks to it only
through :class:`Slave`; :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` wraps an
FMI 2.0 FMU through FMPy and :class:`MockSlave` computes in plain Python, so the
master can be tested without any FMU.

Call order (the same as FMI 2.0 co-simulation)::

    variables / direct_feedthrough / reader / writer   (any time before free)
    setup(start, stop)
    set(...)                          parameters and start values
    enter_initialization()
    writers / readers                 initial exchange rounds
    exit_initialization()
    { writers(); do_step(t, h); readers() }   every communication step
    terminate()                       only if no call has failed
    free()                            always, also after errors (idempotent)

Variable access is batched and by pre-resolved value references: the engine
asks once for a *reader* (or *writer*) bound to a fixed list of references and
to a fixed numpy buffer, and then calls it with no arguments in the hot loop.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from crane_cosim.master.errors import ConfigError, FmuError

__all__ = [
    "BUFFER_DTYPES",
    "STATUS_NAMES",
    "MockSlave",
    "Slave",
    "Variable",
]

#: FMI 2.0 status codes -> names, as used in :class:`~crane_cosim.master.errors.FmuError`.
STATUS_NAMES: tuple[str, ...] = (
    "fmi2OK",
    "fmi2Warning",
    "fmi2Discard",
    "fmi2Error",
    "fmi2Fatal",
    "fmi2Pending",
)

#: numpy dtype of the exchange buffers of each variable kind (fmi2Boolean is a C int).
BUFFER_DTYPES: dict[str, type] = {
    "real": np.float64,
    "integer": np.int32,
    "boolean": np.int32,
}


@dataclass(frozen=True)
class Variable:
    """One variable of a slave, as declared by its model description.

    Parameters
    ----------
    name : str
        Variable name, e.g. ``"x"``.
    kind : {"real", "integer", "boolean", "string"}
        Value type (FMI Enumeration maps to ``"integer"``).
    causality : str
        FMI causality: ``"input"``, ``"output"``, ``"parameter"``, ``"local"``, ...
    variability : str
        FMI variability: ``"continuous"``, ``"discrete"``, ``"fixed"``, ``"tunable"``, ...
    reference : int
        FMI value reference.
    start : object or None
        Declared start value, if any.
    """

    name: str
    kind: str
    causality: str
    variability: str
    reference: int
    start: object = None


class Slave(ABC):
    """One simulator driven by the engine (see the module docstring for the call order).

    Implementations raise :class:`~crane_cosim.master.errors.FmuError` for every call that
    ends worse than ``fmi2Warning``; :meth:`do_step` returns the status code
    (0 OK, 1 warning) so that the engine can log warnings.
    """

    #: Instance name, unique in the system.
    name: str

    @property
    @abstractmethod
    def variables(self) -> Mapping[str, Variable]:
        """All variables by name."""

    @abstractmethod
    def direct_feedthrough(self, output: str) -> bool | None:
        """Whether ``output`` depends directly on an input (None: not declared)."""

    @abstractmethod
    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """Return a call that reads ``references`` into ``out`` (one batched get).

        Parameters
        ----------
        kind : {"real", "integer", "boolean"}
        references : sequence of int
            Value references, in the order of ``out``.
        out : numpy.ndarray
            Contiguous buffer of dtype ``BUFFER_DTYPES[kind]`` and length
            ``len(references)``; it must stay alive while the reader is used.
        """

    @abstractmethod
    def writer(
        self, kind: str, references: Sequence[int], values: np.ndarray
    ) -> Callable[[], None]:
        """Return a call that writes ``values`` to ``references`` (one batched set)."""

    @abstractmethod
    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """Set string variables (parameters only)."""

    @abstractmethod
    def setup(self, start: float, stop: float | None) -> None:
        """Set up the experiment [s] (``fmi2SetupExperiment``)."""

    @abstractmethod
    def enter_initialization(self) -> None:
        """Enter initialisation mode."""

    @abstractmethod
    def exit_initialization(self) -> None:
        """Leave initialisation mode."""

    @abstractmethod
    def do_step(self, t: float, h: float) -> int:
        """Advance from ``t`` by ``h`` [s]; return the FMI status (0 or 1)."""

    @abstractmethod
    def terminate(self) -> None:
        """End the simulation run (``fmi2Terminate``)."""

    @abstractmethod
    def free(self) -> None:
        """Release every resource (instance, library, temporary folder); idempotent."""

    @abstractmethod
    def get_log(self) -> list[str]:
        """The most recent log messages of the slave, oldest first."""

    # Convenience wrappers (not for the hot loop: they allocate).
    def get_values(self, kind: str, references: Sequence[int]) -> list[Any]:
        """Read ``references`` once and return the values as Python objects."""
        buf = np.zeros(len(references), dtype=BUFFER_DTYPES[kind])
        self.reader(kind, references, buf)()
        if kind == "boolean":
            return [bool(v) for v in buf]
        return buf.tolist()

    def set_values(self, kind: str, references: Sequence[int], values: Sequence[Any]) -> None:
        """Write ``values`` to ``references`` once."""
        if kind == "string":
            self.set_string(references, [str(v) for v in values])
            return
        buf = np.asarray(values, dtype=BUFFER_DTYPES[kind])
        self.writer(kind, references, buf)()


StepFunction = Callable[[float, float, Any, Mapping[str, Any], Mapping[str, Any]], Any]
OutputFunction = Callable[[float, Any, Mapping[str, Any], Mapping[str, Any]], Mapping[str, Any]]


class MockSlave(Slave):
    """A configurable pure-Python slave: ``state' = step(...)``, ``y = output(...)``.

    After ``do_step(t, h)`` the state becomes ``step(t, h, state, u, p)`` and
    the outputs ``output(t + h, state, u, p)``, with ``u`` the inputs held over
    the step and ``p`` the parameters (both dicts by name). In initialisation
    mode the outputs are recomputed as ``output(start, state, u, p)`` on every
    read, like an FMU whose calculated outputs follow its inputs.

    Parameters
    ----------
    name : str
        Instance name.
    inputs, outputs, parameters : mapping of str to value, optional
        Variables with their start values. Value references are numbered in
        the order inputs, outputs, parameters.
    state : object, optional
        Initial state handed to ``step`` and ``output``.
    step : callable, optional
        ``step(t, h, state, u, p) -> state``; default: state unchanged.
    output : callable, optional
        ``output(t, state, u, p) -> {output: value}``; default: outputs unchanged.
    feedthrough : bool or None, optional
        Answer of :meth:`direct_feedthrough` for every output (default None).
    kinds : mapping of str to str, optional
        Kind of a variable other than ``"real"`` (``"integer"``, ``"boolean"``, ``"string"``).
    fail_at : float, optional
        Start time [s] of the one step that fails.
    fail_status : str, optional
        Status of that failure: ``"fmi2Discard"``, ``"fmi2Error"`` or ``"fmi2Fatal"``.
    warn_at : float, optional
        Start time [s] of a step that returns ``fmi2Warning``.
    trace : list, optional
        If given, ``(name, event, t)`` tuples are appended to it (test instrumentation).
    """

    def __init__(
        self,
        name: str,
        *,
        inputs: Mapping[str, Any] | None = None,
        outputs: Mapping[str, Any] | None = None,
        parameters: Mapping[str, Any] | None = None,
        state: Any = None,
        step: StepFunction | None = None,
        output: OutputFunction | None = None,
        feedthrough: bool | None = None,
        kinds: Mapping[str, str] | None = None,
        fail_at: float | None = None,
        fail_status: str = "fmi2Error",
        warn_at: float | None = None,
        trace: list | None = None,
    ) -> None:
        if fail_status not in STATUS_NAMES[2:5]:
            raise ConfigError(f"mock {name!r}: fail_status {fail_status!r} is not a failure")
        self.name = name
        kinds = dict(kinds or {})
        self._vars: dict[str, Variable] = {}
        self._values: dict[int, Any] = {}
        for causality, group in (
            ("input", inputs),
            ("output", outputs),
            ("parameter", parameters),
        ):
            for vname, start in (group or {}).items():
                ref = len(self._vars)
                variability = "fixed" if causality == "parameter" else "continuous"
                self._vars[vname] = Variable(
                    vname, kinds.get(vname, "real"), causality, variability, ref, start
                )
                self._values[ref] = start
        self._inputs = [v for v in self._vars.values() if v.causality == "input"]
        self._outputs = [v for v in self._vars.values() if v.causality == "output"]
        self._params = [v for v in self._vars.values() if v.causality == "parameter"]
        self.state = state
        self._step = step
        self._output = output
        self._feedthrough = feedthrough
        self._fail_at = fail_at
        self._fail_status = fail_status
        self._warn_at = warn_at
        self._trace = trace
        self._log: deque[str] = deque(maxlen=50)
        self._start = 0.0
        self.mode = "instantiated"
        self.steps = 0
        self.terminated = False
        self.freed = False

    # -- helpers --------------------------------------------------------
    def _event(self, event: str, t: float) -> None:
        if self._trace is not None:
            self._trace.append((self.name, event, t))

    def _dicts(self) -> tuple[dict[str, Any], dict[str, Any]]:
        u = {v.name: self._values[v.reference] for v in self._inputs}
        p = {v.name: self._values[v.reference] for v in self._params}
        return u, p

    def _recompute(self, t: float) -> None:
        if self._output is None:
            return
        u, p = self._dicts()
        for vname, value in self._output(t, self.state, u, p).items():
            self._values[self._vars[vname].reference] = value

    def _check_alive(self) -> None:
        if self.freed:
            raise FmuError(self.name, self._start, "fmi2Error", "used after free")

    # -- Slave interface --------------------------------------------------
    @property
    def variables(self) -> Mapping[str, Variable]:
        """All variables by name."""
        return self._vars

    def direct_feedthrough(self, output: str) -> bool | None:
        """The ``feedthrough`` given to the constructor."""
        return self._feedthrough

    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """Return a call that copies the current values of ``references`` into ``out``."""
        refs = tuple(int(r) for r in references)
        values = self._values

        def read() -> None:
            self._check_alive()
            if self.mode == "initialization":
                self._recompute(self._start)
            for i, r in enumerate(refs):
                out[i] = values[r]

        return read

    def writer(
        self, kind: str, references: Sequence[int], values: np.ndarray
    ) -> Callable[[], None]:
        """Return a call that stores ``values`` into ``references``."""
        refs = tuple(int(r) for r in references)
        store = self._values
        cast = bool if kind == "boolean" else (int if kind == "integer" else float)

        def write() -> None:
            self._check_alive()
            for i, r in enumerate(refs):
                store[r] = cast(values[i])

        return write

    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """Store string values."""
        for r, v in zip(references, values, strict=True):
            self._values[int(r)] = str(v)

    def setup(self, start: float, stop: float | None) -> None:
        """Remember the start time [s]."""
        self._check_alive()
        self._start = start
        self._event("setup", start)

    def enter_initialization(self) -> None:
        """Enter initialisation mode."""
        self._check_alive()
        self.mode = "initialization"
        self._event("enter_init", self._start)

    def exit_initialization(self) -> None:
        """Leave initialisation mode (outputs are recomputed once more)."""
        self._recompute(self._start)
        self.mode = "step"
        self._event("exit_init", self._start)

    def do_step(self, t: float, h: float) -> int:
        """Advance the state from ``t`` by ``h`` [s]; fail or warn when configured to."""
        self._check_alive()
        self._event("step", t)
        if self._fail_at is not None and math.isclose(t, self._fail_at, abs_tol=1e-12):
            msg = f"mock {self.name} fails at t={t:.9g}"
            self._log.append(f"[{self._fail_status}] {msg}")
            raise FmuError(self.name, t, self._fail_status, msg, call="fmi2DoStep")
        if self._step is not None:
            u, p = self._dicts()
            self.state = self._step(t, h, self.state, u, p)
        self._recompute(t + h)
        self.steps += 1
        if self._warn_at is not None and math.isclose(t, self._warn_at, abs_tol=1e-12):
            self._log.append(f"[fmi2Warning] mock {self.name} warns at t={t:.9g}")
            return 1
        return 0

    def terminate(self) -> None:
        """Mark the slave terminated."""
        self.terminated = True
        self._event("terminate", self._start)

    def free(self) -> None:
        """Mark the slave freed (idempotent)."""
        if not self.freed:
            self.freed = True
            self._event("free", self._start)

    def get_log(self) -> list[str]:
        """The recent log messages (failures and warnings)."""
        return list(self._log)
