"""The options of one execution, in one frozen dataclass.

:class:`ExecutionConfig` holds what :class:`~crane_cosim.master.engine.execution.Execution`,
:meth:`~crane_cosim.master.engine.execution.Execution.from_spec` and
:func:`~crane_cosim.master.engine.execution.run_system` need to know about a run besides
the slaves, the connections and the observers: the experiment interval, the
steps, the parameters, the algorithm and how failures and the initial
exchange are handled. It is built once (usually by
:meth:`ExecutionConfig.from_spec`) and handed on whole.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType
from typing import Any

from crane_cosim.master.errors import ConfigError
from crane_cosim.master.system import ParameterValue, SystemSpec

from .algorithms import normalise_algorithm

__all__ = ["ON_DISCARD", "ExecutionConfig"]

#: What an ``fmi2Discard`` of ``fmi2DoStep`` may do.
ON_DISCARD = ("stop", "continue")


def _frozen(mapping: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class ExecutionConfig:
    """How an execution runs (all fields have defaults; validated on creation).

    Parameters
    ----------
    start_time, stop_time : float
        Experiment interval [s]; ``stop - start`` must be a whole number of
        every component's step.
    base_step : float
        Base tick [s].
    step_sizes : mapping of str to float or None
        Communication step per component [s]; missing or None: ``base_step``.
    parameters : mapping of str to mapping
        ``{component: {variable: value}}`` applied after setup, before
        initialisation mode.
    algorithm : str
        One of :data:`~crane_cosim.master.engine.algorithms.ALGORITHMS` (normalised:
        ``"Gauss_Seidel"`` is ``"gauss-seidel"``).
    on_discard : {"stop", "continue"}
        What an ``fmi2Discard`` from ``fmi2DoStep`` does.
    strict_order : bool
        Gauss-Seidel only: an algebraic loop is a ConfigError instead of being
        cut before its first-declared component.
    max_init_rounds : int, optional
        Bound of the initial exchange rounds (default ``max(10, 2 n + 2)``
        for ``n`` components).
    init_tolerance : float
        Outputs settle when no value changes by more than
        ``init_tolerance * (1 + |value|)`` in a round (default 0: exact).

    Raises
    ------
    ConfigError
        An unknown algorithm or ``on_discard``, ``max_init_rounds < 1`` or a
        negative or non-finite ``init_tolerance``.
    """

    start_time: float = 0.0
    stop_time: float = 1.0
    base_step: float = 1e-3
    step_sizes: Mapping[str, float | None] = field(default_factory=dict)
    parameters: Mapping[str, Mapping[str, ParameterValue]] = field(default_factory=dict)
    algorithm: str = "jacobi"
    on_discard: str = "stop"
    strict_order: bool = False
    max_init_rounds: int | None = None
    init_tolerance: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "step_sizes", _frozen(self.step_sizes))
        params = {k: _frozen(v) for k, v in (self.parameters or {}).items()}
        set_(self, "parameters", _frozen(params))
        set_(self, "algorithm", normalise_algorithm(self.algorithm))
        if self.on_discard not in ON_DISCARD:
            raise ConfigError(f"on_discard = {self.on_discard!r}; use 'stop' or 'continue'")
        if self.max_init_rounds is not None:
            if int(self.max_init_rounds) < 1:
                raise ConfigError(f"max_init_rounds = {self.max_init_rounds!r} must be >= 1")
            set_(self, "max_init_rounds", int(self.max_init_rounds))
        tol = self.init_tolerance
        if not (tol >= 0.0 and math.isfinite(tol)):
            raise ConfigError(f"init_tolerance = {tol!r} must be finite and >= 0")
        set_(self, "init_tolerance", float(tol))

    @classmethod
    def from_spec(cls, spec: SystemSpec, **overrides: Any) -> ExecutionConfig:
        """The configuration a :class:`~crane_cosim.master.system.SystemSpec` states, overridden.

        Parameters
        ----------
        spec : SystemSpec
            Gives the interval, the base step, each component's step and
            parameters, and the algorithm.
        **overrides
            Fields of :class:`ExecutionConfig`; a None ``algorithm`` keeps the
            spec's.
        """
        if overrides.get("algorithm", "") is None:
            del overrides["algorithm"]
        config = cls(
            start_time=spec.start_time,
            stop_time=spec.stop_time,
            base_step=spec.base_step,
            step_sizes={c.name: c.step_size for c in spec.components},
            parameters={c.name: c.parameters for c in spec.components},
            algorithm=spec.algorithm,
        )
        return config.with_options(**overrides)

    def with_options(self, **options: Any) -> ExecutionConfig:
        """A copy with some fields replaced (ConfigError for an unknown field)."""
        if not options:
            return self
        known = {f.name for f in fields(self)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(
                f"unknown execution option {unknown[0]!r}; known: {', '.join(sorted(known))}"
            )
        return replace(self, **options)

    def init_rounds_for(self, components: int) -> int:
        """The bound of the initial exchange for ``components`` components."""
        if self.max_init_rounds is not None:
            return self.max_init_rounds
        return max(10, 2 * components + 2)
