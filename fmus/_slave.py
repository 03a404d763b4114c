"""FMI plumbing shared by the four adapters: declarations, value references, state, errors.

An adapter is one :class:`CraneSlave` subclass that lists its variables as
:class:`Var` declarations (with PINNED value references) and implements three
hooks: :meth:`CraneSlave.make_core` (build the core from the parameters),
:meth:`CraneSlave.step_core` (advance it) and :meth:`CraneSlave.read_outputs`.
Everything else lives here, once:

* value references are taken from the declarations, not from registration order;
* pythonfmu 0.7.0 turns any Python exception into ``fmi2Fatal`` and then frees the
  Python instance (a later ``fmi2FreeInstance`` touches freed objects), so nothing
  here raises: a bad call is logged through the FMI logger with its status
  category and, in ``fmi2DoStep``, answered with ``fmi2Discard`` (the only other
  status pythonfmu can return), leaving the state untouched;
* ``fmi2GetFMUstate`` captures the WHOLE adapter state (a deep copy of the core
  object plus every variable value); pythonfmu's default would capture only the
  registered variables.
"""

from __future__ import annotations

import copy
import math
import pickle
from dataclasses import dataclass
from typing import Any, ClassVar

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

__all__ = ["UNITS", "CraneSlave", "Var"]

#: SI units used by the FMUs: name -> exponents of the SI base units (and rad).
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "m/(s.V)": {"kg": -1, "m": -1, "s": 2, "A": 1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "V/m": {"kg": 1, "m": 1, "s": -3, "A": -1},
    "V.s/m": {"kg": 1, "m": 1, "s": -2, "A": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
}

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}


@dataclass(frozen=True)
class Var:
    """Declaration of one FMU variable.

    Parameters
    ----------
    name : str
        FMI name (structured convention, e.g. ``"r[3]"``).
    vr : int
        Pinned value reference (unique within the FMU, all types).
    type : {"Real", "Integer", "Boolean"}
        FMI type.
    causality : {"input", "output", "parameter", "calculatedParameter"}
        FMI causality.
    start : float, int, bool or None
        Start value for inputs and parameters; None for outputs and
        calculated parameters (they are ``initial="calculated"``).
    unit : str
        Unit name from :data:`UNITS`, or ``""`` for none (dimensionless).
    description : str
        One-line description.
    """

    name: str
    vr: int
    type: str
    causality: str
    start: float | int | bool | None = None
    unit: str = ""
    description: str = ""

    @property
    def variability(self) -> str:
        """FMI variability: fixed for (calculated) parameters, else continuous/discrete."""
        if self.causality in ("parameter", "calculatedParameter"):
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    @property
    def initial(self) -> str | None:
        """FMI initial: exact (parameters), calculated (outputs), None for inputs."""
        return {"parameter": "exact", "input": None}.get(self.causality, "calculated")


class CraneSlave(Fmi2Slave):
    """Base of the crane FMUs: see the module docstring. Subclasses set ``VARIABLES``."""

    VARIABLES: ClassVar[tuple[Var, ...]] = ()

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {
            v.name: v.start for v in self.VARIABLES if v.causality in ("input", "parameter")
        }
        self.outputs: dict[str, Any] = {}
        self.core: Any = None
        self.memo: dict[str, Any] = {}  # adapter-side state (saved with the FMU state)
        self.phase = "instantiated"  # -> "initialization" -> "step" | "failed"
        self.failure = ""
        self._input_names = [v.name for v in self.VARIABLES if v.causality == "input"]
        self._real_inputs = [
            v.name for v in self.VARIABLES if v.causality == "input" and v.type == "Real"
        ]
        for v in sorted(self.VARIABLES, key=lambda v: v.vr):
            fv = _TYPES[v.type](
                v.name,
                causality=getattr(Fmi2Causality, v.causality),
                variability=getattr(Fmi2Variability, v.variability),
                initial=None if v.initial is None else getattr(Fmi2Initial, v.initial),
                description=v.description or None,
                getter=(lambda n=v.name, c=_CAST[v.type]: c(self._get(n))),
                setter=(lambda x, d=v: self._set(d, x)),
            )
            fv.value_reference = v.vr  # pinned, not registration order
            self.vars[v.vr] = fv
        if not self._build():  # defaults: outputs are defined before initialisation
            self.outputs = {}

    # ---- hooks ----------------------------------------------------------------
    def make_core(self, p: dict[str, Any]) -> Any:
        """Build the core from the parameter values ``p`` (may raise CraneError)."""
        raise NotImplementedError

    def step_core(self, t: float, h: float, u: dict[str, Any]) -> None:
        """Advance ``self.core`` from ``t`` by ``h`` [s] with the inputs ``u``."""
        raise NotImplementedError

    def read_outputs(self) -> dict[str, Any]:
        """Return ``{name: value}`` of every output and calculated parameter."""
        raise NotImplementedError

    # ---- plumbing -------------------------------------------------------------
    def _get(self, name: str) -> Any:
        if name in self.values:
            return self.values[name]
        return self.outputs.get(name, math.nan)

    def _set(self, var: Var, value: Any) -> None:
        if var.causality not in ("input", "parameter"):
            self.log(f"{var.name}: a {var.causality} cannot be set (ignored)", Fmi2Status.error)
            return
        if var.causality == "parameter" and self.phase not in ("instantiated", "initialization"):
            self.log(
                f"{var.name}: a fixed parameter cannot be set after initialisation (ignored)",
                Fmi2Status.error,
            )
            return
        self.values[var.name] = _CAST[var.type](value)

    def _build(self) -> bool:
        params = {v.name: self.values[v.name] for v in self.VARIABLES if v.causality == "parameter"}
        try:
            for name, value in params.items():
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"parameter {name!r} = {value!r}: must be finite")
            self.core = self.make_core(params)
            self.outputs = self.read_outputs()
        except Exception as exc:  # never let an exception reach pythonfmu (-> fmi2Fatal)
            self.failure = f"initialisation failed: {exc}"
            return False
        return True

    def enter_initialization_mode(self) -> None:
        if self.phase != "instantiated":
            self.log(f"fmi2EnterInitializationMode in state {self.phase!r}", Fmi2Status.error)
            return
        self.phase = "initialization"

    def exit_initialization_mode(self) -> None:
        if self.phase != "initialization":
            self.log(f"fmi2ExitInitializationMode in state {self.phase!r}", Fmi2Status.error)
            return
        self.failure = ""
        if self._build():
            self.phase = "step"
        else:
            self.phase = "failed"
            self.log(self.failure, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.phase != "step":
            why = self.failure if self.phase == "failed" else "FMU is not initialised"
            self.log(f"fmi2DoStep refused in state {self.phase!r}: {why}", Fmi2Status.discard)
            return False
        if not (math.isfinite(step_size) and step_size > 0.0 and math.isfinite(current_time)):
            self.log(
                f"fmi2DoStep refused: communication step {step_size!r} must be finite and > 0",
                Fmi2Status.discard,
            )
            return False
        u = {n: self.values[n] for n in self._input_names}
        for name in self._real_inputs:
            if not math.isfinite(u[name]):
                self.log(f"fmi2DoStep refused: input {name} = {u[name]!r}", Fmi2Status.discard)
                return False
        saved = self.snapshot()
        try:
            self.step_core(current_time, step_size, u)
            self.outputs = self.read_outputs()
        except Exception as exc:  # never let an exception reach pythonfmu (-> fmi2Fatal)
            self.restore(saved)
            self.log(f"fmi2DoStep at t = {current_time!r} refused: {exc}", Fmi2Status.discard)
            return False
        return True

    def snapshot(self) -> Any:
        """State taken before each step, to roll back if the core fails half-way.

        The core's own ``get_state`` when it has one (cheap), else a deep copy.
        """
        if hasattr(self.core, "get_state"):
            return self.core.get_state(), dict(self.outputs), dict(self.memo)
        return self._get_fmu_state()

    def restore(self, saved: Any) -> None:
        """Undo a failed step (see :meth:`snapshot`)."""
        if isinstance(saved, tuple):
            self.core.set_state(saved[0])
            self.outputs, self.memo = saved[1], saved[2]
        else:
            self._set_fmu_state(saved)

    def terminate(self) -> None:
        self.phase = "terminated"

    # ---- whole-state save / restore (fmi2Get/SetFMUstate, serialisation) ---------
    def _get_fmu_state(self) -> dict[str, Any]:
        return copy.deepcopy(
            {
                "core": self.core,
                "values": self.values,
                "outputs": self.outputs,
                "memo": self.memo,
                "phase": self.phase,
                "failure": self.failure,
            }
        )

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        s = copy.deepcopy(state)  # the saved state may be restored again later
        self.core, self.values, self.outputs = s["core"], s["values"], s["outputs"]
        self.memo = s["memo"]
        self.phase, self.failure = s["phase"], s["failure"]

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)

    # ---- no exception may escape to pythonfmu's native wrapper --------------------
    def _safe(self, what: str, vrs: list[int], fn: Any, *args: Any) -> Any:
        try:
            return fn(vrs, *args)
        except Exception as exc:
            self.log(f"{what}: bad value reference or type in {list(vrs)}: {exc}", Fmi2Status.error)
            return None

    def get_real(self, vrs: list[int]) -> list[float]:
        r = self._safe("fmi2GetReal", vrs, super().get_real)
        return r if r is not None else [math.nan] * len(vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        r = self._safe("fmi2GetInteger", vrs, super().get_integer)
        return r if r is not None else [0] * len(vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        r = self._safe("fmi2GetBoolean", vrs, super().get_boolean)
        return r if r is not None else [False] * len(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._safe("fmi2SetReal", vrs, super().set_real, values)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._safe("fmi2SetInteger", vrs, super().set_integer, values)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._safe("fmi2SetBoolean", vrs, super().set_boolean, values)
