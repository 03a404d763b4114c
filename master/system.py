"""Plain, frozen description of a co-simulation system (no FMU loaded).

The SSP reader produces a :class:`SystemSpec`; the engine consumes it. Every
value is validated before any FMU is instantiated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["ALGORITHMS", "Component", "Connection", "ParameterValue", "SystemSpec"]

ParameterValue = float | int | bool | str

#: Names of the co-simulation algorithms (the one list: SSP checks, CLI, and the
#: engine's implementations in :mod:`crane_cosim.master.engine.algorithms`).
ALGORITHMS = ("jacobi", "gauss-seidel", "jacobi-early")


@dataclass(frozen=True)
class Component:
    """One FMU instance of the system.

    Parameters
    ----------
    name : str
        Instance name, unique in the system (e.g. ``"plant"``).
    fmu : Path
        Path of the FMU archive on disk (resolved, absolute).
    parameters : dict
        Start values to apply before initialisation, ``{variable: value}``.
    step_size : float or None
        Communication step of this instance [s]; None: the system's base step.
    """

    name: str
    fmu: Path
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    step_size: float | None = None


@dataclass(frozen=True)
class Connection:
    """A signal from an output of one component to an input of another."""

    start_component: str
    start_variable: str
    end_component: str
    end_variable: str

    def __str__(self) -> str:
        return (
            f"{self.start_component}.{self.start_variable} -> "
            f"{self.end_component}.{self.end_variable}"
        )


@dataclass(frozen=True)
class SystemSpec:
    """A whole system: components, connections and the experiment.

    Parameters
    ----------
    name : str
        System name.
    components : tuple of Component
    connections : tuple of Connection
    start_time, stop_time : float
        Experiment interval [s].
    base_step : float
        Base tick [s]; every component step is an integer multiple of it.
    algorithm : str
        Orchestration algorithm, one of :data:`ALGORITHMS`.
    source : Path or None
        The file the system was read from (for error messages).
    """

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    start_time: float = 0.0
    stop_time: float = 1.0
    base_step: float = 1e-3
    algorithm: str = "jacobi"
    source: Path | None = None

    def component(self, name: str) -> Component:
        """Return the component called ``name`` (KeyError if absent)."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)
