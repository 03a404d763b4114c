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
* ``fmi2GetFMUstate`` captures the WHOLE adapter state (a pickled copy of the core
  object plus every variable value); pythonfmu's default would capture only the
  registered variables.

Per-step cost (see ``docs/performance.md``): ``fmi2Get*`` / ``fmi2Set*`` resolve
a value reference with one dict look-up (tables built once, not pythonfmu's
per-value ``isinstance`` and getter/setter lambdas); inputs are checked for
finiteness when they are SET, so ``fmi2DoStep`` refuses a NaN/inf input without
scanning them; and a step that fails half-way is rolled back from a checkpoint
taken every :attr:`CraneSlave.CHECKPOINT_EVERY` steps (the core's own
``get_state`` when it has one, else a ``pickle`` of the whole state) by replaying
the journal of the steps since (their inputs): the cores are deterministic, so
the replay ends exactly in the state before the failed step, and a step costs a
copy of its inputs instead of a snapshot.
"""

from __future__ import annotations

import copy
import math
import operator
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
_NAN = math.nan
_MAX_LISTS = 64  # value-reference lists remembered per direction (a master uses a few)


def _NO_GETTER(o: dict[str, Any]) -> list[Any]:
    """Marks a list of value references that is not all outputs (the general path)."""
    raise KeyError


def _names_getter(names: list[str] | None) -> Any:
    """``o -> [o[n] for n in names]`` as one C call (``operator.itemgetter``)."""
    if not names:
        return _NO_GETTER
    if len(names) == 1:
        (name,) = names
        return lambda o: (o[name],)
    return operator.itemgetter(*names)


class _PickledState:
    """An adapter state frozen as pickle bytes (``fmi2FMUstate`` and step roll-back).

    Taking it costs one ``pickle.dumps``; it is thawed (``pickle.loads``) only
    when restored, and may be restored any number of times.
    """

    __slots__ = ("data",)

    def __init__(self, data: bytes) -> None:
        self.data = data

    def thaw(self) -> dict[str, Any]:
        """A fresh copy of the state dict."""
        return pickle.loads(self.data)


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
    #: Successful steps between two roll-back checkpoints (see :meth:`do_step`).
    CHECKPOINT_EVERY: ClassVar[int] = 64

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._init_kwargs = dict(kwargs)  # for reset()
        self.values: dict[str, Any] = {
            v.name: v.start for v in self.VARIABLES if v.causality in ("input", "parameter")
        }
        self.outputs: dict[str, Any] = {}
        self.core: Any = None
        self.memo: dict[str, Any] = {}  # adapter-side state (saved with the FMU state)
        self.phase = "instantiated"  # -> "initialization" -> "step" | "failed"
        self.failure = ""
        self._stale = False  # a parameter was set since the outputs were last computed
        self._checkpoint: Any = None  # roll-back point (see do_step) ...
        self._journal: list[tuple[float, float, dict[str, Any]]] = []  # ... and steps since
        self._input_names = [v.name for v in self.VARIABLES if v.causality == "input"]
        self._real_inputs = [
            v.name for v in self.VARIABLES if v.causality == "input" and v.type == "Real"
        ]
        # value-reference tables, built once: type -> {vr: name} (all variables of that
        # type, for the getters) and type -> {vr: name} (inputs only, the setters' fast path)
        self._decl = {v.vr: v for v in self.VARIABLES}
        self._get_table = {t: {v.vr: v.name for v in self.VARIABLES if v.type == t} for t in _CAST}
        self._out_table = {  # outputs and calculated parameters: what a master reads per step
            t: {
                v.vr: v.name
                for v in self.VARIABLES
                if v.type == t and v.causality not in ("input", "parameter")
            }
            for t in _CAST
        }
        self._set_table = {
            t: {v.vr: v.name for v in self.VARIABLES if v.type == t and v.causality == "input"}
            for t in _CAST
        }
        # per list of value references, resolved at its first use: a getter of the output
        # names per type (reads) and the input names (Real writes); see _read and _write_real
        self._getters: dict[str, dict[tuple[int, ...], Any]] = {t: {} for t in _CAST}
        self._setters: dict[tuple[int, ...], tuple[str, ...]] = {}
        self._h_ok = _NAN  # the last communication step size found valid (see do_step)
        self._sync_inputs()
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
    def _sync_inputs(self) -> None:
        """Rebuild the input dict handed to :meth:`step_core` and the non-finite set."""
        self._u: dict[str, Any] = {n: self.values[n] for n in self._input_names}
        self._nonfinite: set[str] = {n for n in self._real_inputs if not math.isfinite(self._u[n])}

    def _get(self, name: str) -> Any:
        if name in self.values:
            return self.values[name]
        return self.outputs.get(name, math.nan)

    def _set(self, var: Var, value: Any) -> None:
        if var.causality == "input":
            x = _CAST[var.type](value)
            self.values[var.name] = self._u[var.name] = x
            if var.type == "Real":
                if x - x:  # NaN: x is NaN or infinite
                    self._nonfinite.add(var.name)
                else:
                    self._nonfinite.discard(var.name)
            return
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
        if var.causality == "parameter":
            self._stale = True  # outputs follow at the next read (see _read)

    def _build(self) -> bool:
        params = {v.name: self.values[v.name] for v in self.VARIABLES if v.causality == "parameter"}
        try:
            for name, value in params.items():
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"parameter {name!r} = {value!r}: must be finite")
            self.core = self.make_core(params)
            self.outputs = self.read_outputs()
            self._checkpoint, self._journal = None, []
            self._stale = False
        except Exception as exc:  # never let an exception reach pythonfmu (-> fmi2Fatal)
            self.failure = f"initialisation failed: {exc}"
            return False
        return True

    def _refresh(self) -> None:
        """Recompute the outputs from the parameters set so far (initialisation only).

        A master reads outputs between fmi2EnterInitializationMode and
        fmi2ExitInitializationMode (FMI 2.0, section 4.2.4): they must be those of
        the parameters it has set, not the declared start values. A parameter set
        that cannot be built leaves the previous outputs; the failure is reported
        when initialisation ends.
        """
        self._stale = False
        if self.phase in ("instantiated", "initialization"):
            failure = self.failure
            if not self._build():
                self.failure = failure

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
        if step_size != self._h_ok:  # checked once per distinct step size (NaN: every time)
            if not (math.isfinite(step_size) and step_size > 0.0):
                self.log(
                    f"fmi2DoStep refused: communication step {step_size!r} must be finite and > 0",
                    Fmi2Status.discard,
                )
                return False
            self._h_ok = step_size
        if not math.isfinite(current_time):
            msg = f"fmi2DoStep refused: time {current_time!r} must be finite"
            self.log(msg, Fmi2Status.discard)
            return False
        if self._nonfinite:  # checked when set (see _set); report the first declared
            name = next(n for n in self._real_inputs if n in self._nonfinite)
            self.log(
                f"fmi2DoStep refused: input {name} = {self.values[name]!r}", Fmi2Status.discard
            )
            return False
        u = self._u  # the current inputs (live: step_core must neither keep nor change it)
        if self._checkpoint is None or len(self._journal) >= self.CHECKPOINT_EVERY:
            self._checkpoint, self._journal = self.snapshot(), []
        before = self.outputs  # read_outputs returns a new dict: this one stays as it is
        try:
            self.step_core(current_time, step_size, u)
            self.outputs = self.read_outputs()
        except Exception as exc:  # never let an exception reach pythonfmu (-> fmi2Fatal)
            self._roll_back(before)
            self.log(f"fmi2DoStep at t = {current_time!r} refused: {exc}", Fmi2Status.discard)
            return False
        self._journal.append((current_time, step_size, dict(u)))
        return True

    def _roll_back(self, outputs: dict[str, Any]) -> None:
        """Return to the state before a failed step: checkpoint, then the journal replayed.

        The inputs and parameters stay as they are now (those of the failed step),
        the outputs are those published before it.
        """
        values, checkpoint, journal = self.values, self._checkpoint, self._journal
        try:
            self.restore(checkpoint)  # (a whole-state restore also clears the journal)
            for t, h, u in journal:
                self.step_core(t, h, u)
        except Exception as exc:  # a replay of steps that succeeded cannot fail; if it does:
            self.phase = "failed"
            self.failure = f"roll-back after a failed step failed: {exc}"
            self.log(self.failure, Fmi2Status.error)
        self.values, self.outputs = values, outputs
        self._sync_inputs()
        self._checkpoint, self._journal = None, []  # the checkpoint's objects are live now

    def snapshot(self) -> Any:
        """The roll-back checkpoint (taken every :attr:`CHECKPOINT_EVERY` steps).

        The core's own ``get_state`` when it has one (cheap), else the whole
        state pickled (:meth:`_get_fmu_state`). :meth:`restore` puts it back and
        the steps taken since are replayed from their recorded inputs.
        """
        if hasattr(self.core, "get_state"):
            return self.core.get_state(), dict(self.outputs), dict(self.memo)
        return self._get_fmu_state()

    def restore(self, saved: Any) -> None:
        """Put a checkpoint of :meth:`snapshot` back (see :meth:`do_step`)."""
        if isinstance(saved, tuple):
            self.core.set_state(saved[0])
            self.outputs, self.memo = saved[1], saved[2]
        else:
            self._set_fmu_state(saved)

    def terminate(self) -> None:
        self.phase = "terminated"

    def reset(self) -> None:
        """``fmi2Reset``: back to the state right after instantiation (default parameters).

        pythonfmu 0.7.0 answers ``fmi2Reset`` by constructing a new instance of
        the class and never calls this; hosts that call ``reset`` on the
        instance get the same thing. The log queue the host reads stays the same
        list object.
        """
        queue = self.log_queue
        self.__init__(**self._init_kwargs)  # type: ignore[misc]
        self.log_queue = queue

    # ---- whole-state save / restore (fmi2Get/SetFMUstate, serialisation) ---------
    def _get_fmu_state(self) -> _PickledState:
        state = {
            "core": self.core,
            "values": self.values,
            "outputs": self.outputs,
            "memo": self.memo,
            "phase": self.phase,
            "failure": self.failure,
        }
        return _PickledState(pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))

    def _set_fmu_state(self, state: _PickledState | dict[str, Any]) -> None:
        # a fresh copy every time: the saved state may be restored again later
        s = state.thaw() if isinstance(state, _PickledState) else copy.deepcopy(state)
        self.core, self.values, self.outputs = s["core"], s["values"], s["outputs"]
        self.memo = s["memo"]
        self.phase, self.failure = s["phase"], s["failure"]
        self._sync_inputs()
        self._checkpoint, self._journal = None, []

    @staticmethod
    def _fmu_state_to_bytes(state: _PickledState | dict[str, Any]) -> bytes:
        if isinstance(state, _PickledState):
            return state.data
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> _PickledState:
        return _PickledState(bytes(state))

    # ---- no exception may escape to pythonfmu's native wrapper --------------------
    # One dict look-up per value reference (tables built in __init__); a value
    # reference that is unknown or of another type lands in the except branch.
    def _bad(self, what: str, vrs: list[int], exc: Exception) -> None:
        self.log(f"{what}: bad value reference or type in {list(vrs)}: {exc}", Fmi2Status.error)

    def _read(self, typ: str, vrs: list[int]) -> list[Any]:
        if self._stale:  # before initialisation ends, outputs follow the parameters set
            self._refresh()
        cast, o, getters = _CAST[typ], self.outputs, self._getters[typ]
        key = tuple(vrs)
        get = getters.get(key)
        if get is None:  # first read of this list: resolve the names once
            if len(getters) >= _MAX_LISTS:
                getters.clear()
            try:
                names = [self._out_table[typ][vr] for vr in vrs]
            except KeyError:
                names = None
            get = getters[key] = _names_getter(names)
        if get is not _NO_GETTER:
            try:  # the common case: outputs only, all computed
                return list(map(cast, get(o)))
            except KeyError:
                pass
        names, v = self._get_table[typ], self.values
        return [cast(v[n]) if n in v else cast(o.get(n, _NAN)) for n in map(names.__getitem__, vrs)]

    def _write_other(self, typ: str, vr: int, x: Any) -> None:
        """Set a variable that is not an input of type ``typ`` (the general path)."""
        var = self._decl[vr]  # KeyError: unknown value reference
        if var.type != typ:
            raise TypeError(f"variable {var.name!r} (vr {vr}) is {var.type}, not {typ}")
        self._set(var, x)

    def _write(self, typ: str, vrs: list[int], values: list[Any]) -> None:
        fast, v, u, cast = self._set_table[typ], self.values, self._u, _CAST[typ]
        for vr, x in zip(vrs, values, strict=True):
            n = fast.get(vr)
            if n is None:
                self._write_other(typ, vr, x)
            else:
                v[n] = u[n] = cast(x)

    def _fast_write_real(self, names: tuple[str, ...], values: list[float]) -> bool:
        """Set the inputs ``names`` to ``values`` if all are finite numbers (else False)."""
        if len(values) != len(names) or type(values) is not list:
            return False
        try:  # pythonfmu passes floats; a NaN or inf makes the sum non-finite
            total = sum(values)
            if total - total != 0.0:  # not all finite (or an overflowing sum): general path
                return False
            new = dict(zip(names, map(float, values), strict=True))  # (lengths checked)
        except Exception:  # not numbers: the general path names the culprit
            return False
        self.values.update(new)
        self._u.update(new)
        if self._nonfinite:
            self._nonfinite.difference_update(names)
        return True

    def _write_real(self, vrs: list[int], values: list[float]) -> None:
        key = tuple(vrs)
        names = self._setters.get(key)
        if names is None:  # first write of this list: inputs only (else the general path)
            if len(self._setters) >= _MAX_LISTS:
                self._setters.clear()
            table = self._set_table["Real"]
            names = tuple(table.get(vr) for vr in vrs)
            names = self._setters[key] = () if None in names or not names else names
        if names and self._fast_write_real(names, values):
            return
        fast, v, u, bad = self._set_table["Real"], self.values, self._u, self._nonfinite
        for vr, x in zip(vrs, values, strict=True):
            n = fast.get(vr)
            if n is None:
                self._write_other("Real", vr, x)
                continue
            v[n] = u[n] = x = float(x)
            if x - x:  # NaN (x is NaN or infinite)
                bad.add(n)
            elif bad:
                bad.discard(n)

    def get_real(self, vrs: list[int]) -> list[float]:
        get = self._getters["Real"].get(tuple(vrs))
        if get is not None and get is not _NO_GETTER and not self._stale:  # a list read before
            try:
                return list(map(float, get(self.outputs)))
            except Exception:  # (an output not computed yet) the general path below
                pass
        try:
            return self._read("Real", vrs)
        except Exception as exc:
            self._bad("fmi2GetReal", vrs, exc)
            return [math.nan] * len(vrs)

    def get_integer(self, vrs: list[int]) -> list[int]:
        try:
            return self._read("Integer", vrs)
        except Exception as exc:
            self._bad("fmi2GetInteger", vrs, exc)
            return [0] * len(vrs)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        try:
            return self._read("Boolean", vrs)
        except Exception as exc:
            self._bad("fmi2GetBoolean", vrs, exc)
            return [False] * len(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        names = self._setters.get(tuple(vrs))  # a list of inputs written before
        if names and self._fast_write_real(names, values):
            return
        try:
            self._write_real(vrs, values)
        except Exception as exc:
            self._bad("fmi2SetReal", vrs, exc)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        try:
            self._write("Integer", vrs, values)
        except Exception as exc:
            self._bad("fmi2SetInteger", vrs, exc)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        try:
            self._write("Boolean", vrs, values)
        except Exception as exc:
            self._bad("fmi2SetBoolean", vrs, exc)
