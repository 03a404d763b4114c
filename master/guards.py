"""Run guards: slaves that wrap another slave and check what it reports.

The engine's loop is not touched: a guard is a :class:`~crane_cosim.master.engine.slave.Slave`
that delegates every call to the slave it wraps and adds a check.

- :class:`SlaveWrapper`: plain delegation (the base of the guards here and of
  :class:`~crane_cosim.master.isolation.IsolatedSlave`'s users).
- :class:`NonFiniteGuard`: after every batched read of Real values, the sum
  of the values read (finite exactly when every value is, unless finite
  values overflow it, which ``np.isfinite`` then settles); a NaN or infinite
  output stops the run with a :class:`~crane_cosim.master.errors.NonFiniteError`
  naming the component, the variable and the time, or
  (``on_nonfinite="continue"``) is logged once per variable and counted.

Cost: one extra Python call, one ``tolist`` and one ``sum`` over the
component's Real outputs per read (about 0.4 us for a dozen outputs, where
``np.isfinite(buffer).all()`` took several times that).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from crane_cosim.master.engine.slave import Slave, Variable
from crane_cosim.master.errors import ConfigError, NonFiniteError

__all__ = ["NONFINITE_ACTIONS", "NonFiniteGuard", "SlaveWrapper"]

_log = logging.getLogger("crane_cosim.master.engine")

#: What :class:`NonFiniteGuard` does with a non-finite output.
NONFINITE_ACTIONS = ("stop", "continue")


class SlaveWrapper(Slave):
    """A slave that forwards every call to ``inner`` (subclass it to add checks).

    Parameters
    ----------
    inner : Slave
        The wrapped slave; the wrapper owns it (``free`` frees it).
    """

    def __init__(self, inner: Slave) -> None:
        self.inner = inner
        self.name = inner.name

    @property
    def variables(self) -> Mapping[str, Variable]:
        """The inner slave's variables."""
        return self.inner.variables

    def direct_feedthrough(self, output: str) -> bool | None:
        """As the inner slave."""
        return self.inner.direct_feedthrough(output)

    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """The inner slave's reader."""
        return self.inner.reader(kind, references, out)

    def writer(
        self, kind: str, references: Sequence[int], values: np.ndarray
    ) -> Callable[[], None]:
        """The inner slave's writer."""
        return self.inner.writer(kind, references, values)

    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """As the inner slave."""
        self.inner.set_string(references, values)

    def setup(self, start: float, stop: float | None) -> None:
        """As the inner slave [s]."""
        self.inner.setup(start, stop)

    def enter_initialization(self) -> None:
        """As the inner slave."""
        self.inner.enter_initialization()

    def exit_initialization(self) -> None:
        """As the inner slave."""
        self.inner.exit_initialization()

    def do_step(self, t: float, h: float) -> int:
        """As the inner slave [s]."""
        return self.inner.do_step(t, h)

    def terminate(self) -> None:
        """As the inner slave."""
        self.inner.terminate()

    def free(self) -> None:
        """Free the inner slave (idempotent)."""
        self.inner.free()

    def get_log(self) -> list[str]:
        """The inner slave's log."""
        return self.inner.get_log()


class NonFiniteGuard(SlaveWrapper):
    """Checks every Real value read from ``inner`` for NaN and infinity.

    Parameters
    ----------
    inner : Slave
        The wrapped slave.
    on_nonfinite : {"stop", "continue"}
        ``"stop"``: raise :class:`~crane_cosim.master.errors.NonFiniteError` at the first
        non-finite value (the engine then stops the run cleanly: rows up to
        the last finite tick are kept). ``"continue"``: log a warning the
        first time each variable is non-finite, count every read that found
        one in :attr:`nonfinite_reads`, and go on.

    Notes
    -----
    The time in the message is the end of the last step started (the start
    time during initialisation): the communication point at which the value
    was reported.
    """

    def __init__(self, inner: Slave, on_nonfinite: str = "stop") -> None:
        if on_nonfinite not in NONFINITE_ACTIONS:
            raise ConfigError(
                f"on_nonfinite = {on_nonfinite!r}: must be one of {', '.join(NONFINITE_ACTIONS)}"
            )
        super().__init__(inner)
        self.on_nonfinite = on_nonfinite
        self.nonfinite_reads = 0
        self.nonfinite_variables: list[str] = []
        self._time = 0.0
        self._names = {v.reference: v.name for v in inner.variables.values() if v.kind == "real"}

    def setup(self, start: float, stop: float | None) -> None:
        """As the inner slave; remembers the start time [s]."""
        self._time = float(start)
        self.inner.setup(start, stop)

    def do_step(self, t: float, h: float) -> int:
        """As the inner slave; values read afterwards are stamped ``t + h`` [s]."""
        self._time = t + h
        return self.inner.do_step(t, h)

    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """The inner reader, followed (Real values only) by the finiteness check."""
        inner = self.inner.reader(kind, references, out)
        if kind != "real":
            return inner
        refs = tuple(int(r) for r in references)
        isfinite, values = np.isfinite, out.tolist

        def read() -> None:
            inner()
            total = sum(values())
            if total - total != 0.0 and not isfinite(out).all():  # a NaN or an inf summed
                self._nonfinite(refs, out)

        read.keep = getattr(inner, "keep", None)
        return read

    def _nonfinite(self, refs: tuple[int, ...], out: np.ndarray) -> None:
        bad = np.flatnonzero(~np.isfinite(out))
        names = [self._names.get(refs[i], f"#{refs[i]}") for i in bad]
        if self.on_nonfinite == "stop":
            log = " | ".join(self.inner.get_log()[-3:])
            raise NonFiniteError(self.name, names[0], self._time, float(out[bad[0]]), log)
        self.nonfinite_reads += 1
        for i, name in zip(bad, names, strict=True):
            if name not in self.nonfinite_variables:
                self.nonfinite_variables.append(name)
                _log.warning(
                    "component %r variable %r at t=%.9g s: non-finite output %r "
                    "(continuing: on_nonfinite='continue')",
                    self.name,
                    name,
                    self._time,
                    float(out[i]),
                )
