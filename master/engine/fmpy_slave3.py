"""An FMI 3.0 co-simulation FMU as a :class:`~crane_cosim.master.engine.slave.Slave`, through FMPy.

The FMI 3.0 counterpart of :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave`, with
the same interface and the same conventions, so that the engine mixes FMI 2.0
and FMI 3.0 slaves freely (:func:`open_fmu_slave` picks the class from the
``fmiVersion`` of the archive):

* the FMU is extracted once into a temporary folder (removed by :meth:`free`);
* value references are resolved once; each reader / writer is one batched
  ``fmi3Get<Type>`` / ``fmi3Set<Type>`` per FMI 3.0 type on ctypes pointers to
  the engine's numpy buffers. The engine's kinds map to FMI 3.0 types as
  ``real`` = Float64 (Float32 converted), ``integer`` = Int32 (Int8 ... UInt64
  and Enumeration converted), ``boolean`` = Boolean (1-byte ``fmi3Boolean``,
  converted from the engine's 32-bit buffers);
* ``fmi3DoStep`` is called through a typed ctypes pointer;
  ``noSetFMUStatePriorToCurrentPoint`` is true (the engine never rolls back);
  an FMU that sets ``terminateSimulation`` stops the run with an
  :class:`~crane_cosim.master.errors.FmuError` whose status is ``"terminateSimulation"``;
* statuses: OK and Warning return (0, 1); Discard, Error and Fatal raise
  :class:`~crane_cosim.master.errors.FmuError` with status ``"fmi3Discard"`` /
  ``"fmi3Error"`` / ``"fmi3Fatal"`` and the FMU's recent log. After
  ``fmi3Fatal`` the instance is not freed (no call is allowed any more), the
  temporary folder still is;
* log messages arrive through ONE module-level ``fmi3LogMessageCallback``
  (never garbage-collected while an FMU may call it) and are routed by the
  ``instanceEnvironment`` pointer, which carries the slave's id;
* pythonfmu3 libraries have pythonfmu's exit-time double release of their
  global ``PyState``; it is released right after instantiation, exactly as
  for FMI 2.0 (see :mod:`crane_cosim.master.engine.fmpy_slave`).
"""

from __future__ import annotations

import ctypes
import logging
import re
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from crane_cosim.master.errors import ConfigError, FmuError
from fmpy.fmi3 import (
    FMU3Slave,
    fmi3Boolean,
    fmi3Float64,
    fmi3IntermediateUpdateCallback,
    fmi3LogMessageCallback,
    fmi3String,
    fmi3ValueReference,
)

from .fmpy_slave import FmpySlave, _deliver_log, _release_pythonfmu_state
from .slave import BUFFER_DTYPES, Slave

__all__ = ["STATUS_NAMES3", "Fmpy3Slave", "fmi_version", "open_fmu_slave"]

_log = logging.getLogger("crane_cosim.master.engine")

#: FMI 3.0 status codes -> names, as used in :class:`~crane_cosim.master.errors.FmuError`.
STATUS_NAMES3: tuple[str, ...] = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")
_WARNING = 1

#: FMI 3.0 type -> (engine kind, ctypes type, numpy dtype of the call's array).
_TYPES: dict[str, tuple[str, Any, Any]] = {
    "Float64": ("real", ctypes.c_double, np.float64),
    "Float32": ("real", ctypes.c_float, np.float32),
    **{  # Int8, UInt8, ..., UInt64: ctypes.c_int8, np.int8, ..., ctypes.c_uint64, np.uint64
        f"{u}Int{bits}": (
            "integer",
            getattr(ctypes, f"c_{u.lower()}int{bits}"),
            getattr(np, f"{u.lower()}int{bits}"),
        )
        for bits in (8, 16, 32, 64)
        for u in ("", "U")
    },
    "Enumeration": ("integer", ctypes.c_int64, np.int64),
    "Boolean": ("boolean", ctypes.c_bool, np.bool_),
}
#: FMI 3.0 type -> engine kind.
_KINDS3 = {t: spec[0] for t, spec in _TYPES.items()}
_FUNCTION_TYPE = {"Enumeration": "Int64"}  # fmi3Get/SetInt64 serve enumerations


def fmi_version(fmu: str | Path) -> str | None:
    """The ``fmiVersion`` attribute of the archive's ``modelDescription.xml`` (None if unreadable).

    Read without loading anything: this is how a caller decides whether a tool
    that supports only FMI 2.0 (libcosim) may be handed the FMU at all.
    """
    try:
        with zipfile.ZipFile(fmu) as zf, zf.open("modelDescription.xml") as f:
            head = f.read(8192).decode("utf-8", "replace")
    except Exception:  # a broken archive: the caller reports it its own way
        return None
    m = _VERSION.search(head)  # the root element's attribute (no XML parser needed)
    return m.group(1) if m else None


_VERSION = re.compile(r"<fmiModelDescription\b[^>]*?\bfmiVersion\s*=\s*[\"']([^\"']*)[\"']")


def open_fmu_slave(fmu: str | Path, name: str, **kwargs: Any) -> Slave:
    """An :class:`Fmpy3Slave` for an FMI 3.0 archive, else a :class:`FmpySlave` (FMI 2.0).

    Parameters
    ----------
    fmu, name, **kwargs
        Passed to the slave class: the archive, the instance name, ``logging_on``
        and ``log_size``.
    """
    if fmi_version(fmu) == "3.0":
        return Fmpy3Slave(fmu, name, **kwargs)
    return FmpySlave(fmu, name, **kwargs)


# module-level: lives as long as the module. FMI 2.0 and 3.0 slaves share one registry
# of ids (that of fmpy_slave), and an FMI 3.0 callback has the arguments of _deliver_log.
_LOGGER = fmi3LogMessageCallback(_deliver_log)
_NO_UPDATE = fmi3IntermediateUpdateCallback()  # NULL: no intermediate update


class Fmpy3Slave(FmpySlave):
    """One instance of an FMI 3.0 co-simulation FMU.

    It inherits from :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave` what does not
    depend on the FMI version (construction, log queue, variables, feed-through,
    ``free``); instantiation, the exchange and the FMI calls are FMI 3.0's. It
    takes the parameters of ``FmpySlave`` (``logging_on`` becomes the ``loggingOn``
    of ``fmi3InstantiateCoSimulation``) and raises what it raises, for FMI 3.0.
    """

    _FMI_VERSION = "3.0"
    _FMU_CLASS = FMU3Slave
    _KIND_OF_TYPE = _KINDS3
    _STATUS_NAMES = STATUS_NAMES3
    _EXCHANGED = BUFFER_DTYPES

    def _instantiate(self, md: Any, logging_on: bool) -> None:
        """``fmi3InstantiateCoSimulation`` with the shared log callback; binds ``fmi3DoStep``."""
        self._types = {int(v.valueReference): v.type for v in md.modelVariables}
        self._instantiate_instance(md, logging_on)
        self._comp = ctypes.c_void_p(self._fmu.component)
        self._step_fn = self._c_function(
            "fmi3DoStep",
            [
                ctypes.c_void_p,
                fmi3Float64,
                fmi3Float64,
                fmi3Boolean,
                ctypes.POINTER(fmi3Boolean),
                ctypes.POINTER(fmi3Boolean),
                ctypes.POINTER(fmi3Boolean),
                ctypes.POINTER(fmi3Float64),
            ],
        )
        self._event = fmi3Boolean(False)
        self._terminate = fmi3Boolean(False)
        self._early = fmi3Boolean(False)
        self._last = fmi3Float64(0.0)
        self._step_refs = tuple(
            ctypes.byref(x) for x in (self._event, self._terminate, self._early, self._last)
        )

    def _instantiate_instance(self, md: Any, logging_on: bool) -> None:
        fmu = self._fmu
        resources = str(Path(self._unzipdir) / "resources") + "/"
        self._mark = self._count
        try:
            comp = fmu.fmi3InstantiateCoSimulation(
                self.name.encode("utf-8"),
                md.guid.encode("utf-8"),
                resources.encode("utf-8"),
                fmi3Boolean(False),  # visible
                fmi3Boolean(logging_on),
                fmi3Boolean(False),  # eventModeUsed
                fmi3Boolean(False),  # earlyReturnAllowed
                (fmi3ValueReference * 0)(),
                0,
                ctypes.c_void_p(self._env),
                _LOGGER,
                _NO_UPDATE,
            )
        except Exception as exc:
            comp = None
            why = str(exc)
        else:
            why = ""
        finally:  # pythonfmu3 creates its PyState on instantiation, even when that fails
            _release_pythonfmu_state(fmu)
        if not comp:
            why = self._recent_log() or why or "fmi3InstantiateCoSimulation returned NULL"
            raise FmuError(
                self.name, 0.0, "instantiation failed", why, "fmi3InstantiateCoSimulation"
            )
        fmu.component = comp
        self._instantiated = True

    # -- Slave interface ---------------------------------------------------
    def _groups(self, kind: str, references: Sequence[int]) -> list[tuple[str, np.ndarray]]:
        """``[(FMI 3.0 type, positions)]`` of ``references`` (ConfigError on a wrong kind)."""
        by_type: dict[str, list[int]] = {}
        for i, r in enumerate(references):
            t = self._types.get(int(r))
            if t not in _TYPES or _TYPES[t][0] != kind:
                raise ConfigError(
                    f"component {self.name!r}: value reference {r} is {t or 'unknown'}, not {kind}"
                )
            by_type.setdefault(t, []).append(i)
        return [(t, np.array(pos, np.intp)) for t, pos in by_type.items()]

    def _accessor(
        self, kind: str, references: Sequence[int], buf: np.ndarray, get: bool
    ) -> Callable[[], None]:
        """``fmi3Get<Type>`` / ``fmi3Set<Type>`` calls, one per FMI 3.0 type, on ``buf``."""
        n = len(references)
        self._check_buffer(kind, n, buf)
        comp, failed = self._comp, self._failed
        calls = []  # (function, name, vr array, count, pointer, own array or None, positions)
        for t, pos in self._groups(kind, references):
            _, ctype, dtype = _TYPES[t]
            call = f"fmi3{'Get' if get else 'Set'}{_FUNCTION_TYPE.get(t, t)}"
            f = self._c_function(
                call,
                [
                    ctypes.c_void_p,
                    ctypes.POINTER(fmi3ValueReference),
                    ctypes.c_size_t,
                    ctypes.POINTER(ctype),
                    ctypes.c_size_t,
                ],
            )
            vr = (fmi3ValueReference * len(pos))(*(int(references[i]) for i in pos))
            direct = len(pos) == n and np.dtype(dtype) == buf.dtype
            own = None if direct else np.zeros(len(pos), dtype)
            ptr = (buf if direct else own).ctypes.data_as(ctypes.POINTER(ctype))
            calls.append((f, call, vr, ctypes.c_size_t(len(pos)), ptr, own, pos))

        if len(calls) == 1 and calls[0][5] is None:  # the common case: one direct call
            f, call, vr, cnt, ptr, _, _ = calls[0]

            def direct_call() -> None:
                status = f(comp, vr, cnt, ptr, cnt)
                if status > _WARNING:
                    raise failed(status, call)

            direct_call.keep = (calls, buf)
            return direct_call

        def converted() -> None:
            for f, call, vr, cnt, ptr, own, pos in calls:
                if own is not None and not get:
                    own[:] = buf[pos]
                status = f(comp, vr, cnt, ptr, cnt)
                if status > _WARNING:
                    raise failed(status, call)
                if own is not None and get:
                    buf[pos] = own

        converted.keep = (calls, buf)
        return converted

    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """``fmi3SetString`` (parameters and start values)."""
        n = len(references)
        vr = (fmi3ValueReference * n)(*references)
        val = (fmi3String * n)(*(str(v).encode("utf-8") for v in values))
        self._call("fmi3SetString", vr, n, val, n)

    def setup(self, start: float, stop: float | None) -> None:
        """Remember the experiment (FMI 3.0 passes it to ``fmi3EnterInitializationMode``)."""
        self._time = start
        self._start, self._stop = start, stop

    def enter_initialization(self) -> None:
        """``fmi3EnterInitializationMode`` without tolerance, with the start and stop time."""
        stop = self._stop
        self._call(
            "fmi3EnterInitializationMode",
            fmi3Boolean(False),
            0.0,
            self._start,
            fmi3Boolean(stop is not None),
            0.0 if stop is None else stop,
        )

    def exit_initialization(self) -> None:
        """``fmi3ExitInitializationMode``."""
        self._call("fmi3ExitInitializationMode")

    def do_step(self, t: float, h: float) -> int:
        """``fmi3DoStep(t, h)``; returns 0 or 1, raises FmuError on worse statuses."""
        self._time = t
        self._mark = self._count
        status = self._step_fn(self._comp, t, h, True, *self._step_refs)
        if status > _WARNING:
            raise self._failed(status, "fmi3DoStep")
        if self._terminate.value:
            raise FmuError(
                self.name,
                t,
                "terminateSimulation",
                self._recent_log() or "the FMU asked to terminate the simulation",
                "fmi3DoStep",
            )
        self._time = t + h
        return status

    def terminate(self) -> None:
        """``fmi3Terminate``."""
        self._call("fmi3Terminate")
