"""An FMI 2.0 co-simulation FMU as a :class:`~crane_cosim.master.engine.slave.Slave`, through FMPy.

The FMU is extracted once into a temporary folder, its value references are
resolved once, and every exchange is one batched ``fmi2Get*`` / ``fmi2Set*``
call on preallocated ctypes arrays pointing at the engine's numpy buffers.
The per-step calls (``fmi2DoStep`` and the bound readers and writers) go to
ctypes function pointers of the FMU's library bound here once and check the
returned status themselves: FMPy's wrapper (a Python frame, a dict look-up and
a call-logger test per call) is used for loading, instantiation and the calls
made once. The readers and writers declare no argument types: their
arguments are ctypes objects made once (the instance, the value-reference
array, its length, the buffer pointer), which ctypes passes as they are,
instead of running each declared pointer type's ``from_param`` check (two
``isinstance`` tests through the metaclass) per argument and call. For a
pythonfmu FMU the per-step pointers are bound as Python-API functions
(``ctypes.PyDLL``): the call keeps the GIL, which the FMU's first act would be
to take back (``PyGILState_Ensure``), so that a step costs no GIL hand-over.
The FMU's log messages arrive through a logger callback and are kept in a
bounded queue so that an :class:`~crane_cosim.master.errors.FmuError` can cite them. The
temporary folder is removed by :meth:`FmpySlave.free` in every path.

Two native hazards are handled here:

* FMPy's logger proxy (``fmpy.logging.addLoggerProxy``) keeps ONE global
  pointer to the Python logger last registered, for every FMU of the process.
  A per-slave ctypes callback would therefore receive the messages of every
  FMU, and be called after it was garbage-collected (a segfault). All slaves
  share the module-level callback :data:`_LOGGER`, which lives as long as the
  module, and messages are routed by ``componentEnvironment`` (a slave id).
  pythonfmu FMUs bypass the proxy: it uses their finished text as a format.
* pythonfmu (>= 0.6.4, 0.7.0 included) keeps a global
  ``std::shared_ptr<PyState>`` in its native library and releases it twice
  when the library is still loaded at process exit: once as a C++ static
  (``__cxa_atexit``) and once more from its ``__attribute__((destructor))``,
  which decrements a counter in the freed block (glibc later aborts with
  "corrupted double-linked list"). The first pythonfmu library of a process
  is never unloaded by ``dlclose`` (it defines ``STB_GNU_UNIQUE`` symbols), so
  the double release happens at every exit; whether glibc notices depends on
  the heap layout (an abort in a fraction of the runs). The state is only a
  helper thread for hosts that are not Python; :func:`_release_pythonfmu_state`
  releases it through the library's exported ``finalizePythonInterpreter``
  right after ``fmi2Instantiate``, which makes both exit-time releases no-ops.

After ``fmi2Fatal`` the FMU is not freed (FMI 2.0 allows no further call;
pythonfmu's ``fmi2FreeInstance`` would release its Python objects a second
time): the instance is leaked, the temporary folder is still removed.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import os
import shutil
import tempfile
import weakref
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from crane_cosim.master.errors import ConfigError, FmuError
from crane_cosim.master.safezip import open_archive
from crane_cosim.master.ssp import safe_extract
from fmpy import calloc as ctypes_calloc
from fmpy import free as ctypes_free
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2String,
    fmi2True,
    fmi2ValueReference,
)

from .slave import BUFFER_DTYPES, STATUS_NAMES, Slave, Variable

__all__ = ["FmpySlave"]

_log = logging.getLogger("crane_cosim.master.engine")

_KINDS = {
    "Real": "real",
    "Integer": "integer",
    "Enumeration": "integer",
    "Boolean": "boolean",
    "String": "string",
}
_CTYPES = {"real": fmi2Real, "integer": fmi2Integer, "boolean": fmi2Boolean}
_FATAL = 4  # fmi2Fatal
_WARNING = 1  # fmi2Warning: the worst status that is not an error


#: Live slaves by the id passed to their FMU as ``componentEnvironment``.
_SLAVES: weakref.WeakValueDictionary[int, FmpySlave] = weakref.WeakValueDictionary()
_IDS = itertools.count(1)


def _route_log(env, instance, status, category, message) -> None:
    """The logger callback of every FMI 2.0 slave (``instance`` is not needed)."""
    _deliver_log(env, status, category, message)


def _deliver_log(env, status, category, message) -> None:
    """Hand a log message of an FMU to the slave ``env`` (FMI 2.0 and 3.0 alike)."""
    try:
        slave = _SLAVES.get(env or 0)
        if slave is not None:
            slave._on_log(status, category, message)
    except Exception:  # pragma: no cover - an exception must not cross into C
        pass


# Module-level, hence never freed while an FMU may still call them (FMPy's
# logger proxy keeps a process-wide pointer to the last logger registered).
_LOGGER = fmi2CallbackLoggerTYPE(_route_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(ctypes_calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(ctypes_free)


def _is_pythonfmu(fmu: FMU2Slave) -> bool:
    """Whether the loaded library is pythonfmu's (it alone exports this function)."""
    return hasattr(fmu.dll, "finalizePythonInterpreter")


def _release_pythonfmu_state(fmu: FMU2Slave) -> None:
    """Release the global ``PyState`` of a pythonfmu library now (idempotent).

    pythonfmu's library would otherwise release it twice at process exit (see
    the module docstring). In a Python host the state holds nothing but an
    already finished helper thread, and the library creates a new one if it
    is instantiated again, so releasing it early changes nothing else.
    """
    if not _is_pythonfmu(fmu):  # (whatever generationTool says)
        return
    release = fmu.dll.finalizePythonInterpreter
    release.argtypes = []
    release.restype = None
    release()


def read_fmu_description(path: Path, name: str, version: str) -> Any:
    """The FMU's model description (FMPy), checked: zip policy, readable, ``version``, CS.

    Raises
    ------
    ConfigError
        One line naming the file and the component.
    """
    zf, problem = open_archive(path)  # the one zip policy, before FMPy reads
    if zf is None:
        raise ConfigError(f"{path}: component {name!r}: FMU {problem}")
    zf.close()
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # FMPy's ValidationError, zip and XML errors: one line
        problems = getattr(exc, "problems", None) or [str(exc) or type(exc).__name__]
        raise ConfigError(
            f"{path}: component {name!r}: cannot load modelDescription.xml: "
            f"{problems[0]}" + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else "")
        ) from None
    if md.fmiVersion != version or md.coSimulation is None:
        raise ConfigError(f"{path}: component {name!r} is not an FMI {version} co-simulation FMU")
    return md


class FmpySlave(Slave):
    """One instance of an FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    fmu : str or Path
        Path of the ``.fmu`` archive.
    name : str
        Instance name.
    logging_on : bool, optional
        Passed as ``loggingOn`` to ``fmi2Instantiate`` (default True: pythonfmu
        forwards no message at all, not even its errors, when it is False).
        Messages are kept in a bounded queue, never printed.
    log_size : int, optional
        Number of recent log messages kept (default 100).

    Raises
    ------
    ConfigError
        The file is not a co-simulation FMU of the class's FMI version (2.0; 3.0
        for :class:`~crane_cosim.master.engine.fmpy_slave3.Fmpy3Slave`).
    FmuError
        Instantiation (``fmi2Instantiate``) failed.
    """

    # What the FMI 3.0 subclass replaces: the FMI version, FMPy's class, the FMI type
    # names that map to engine kinds, the status names and the kinds it exchanges.
    _FMI_VERSION = "2.0"
    _FMU_CLASS: type = FMU2Slave
    _KIND_OF_TYPE: Mapping[str, str] = _KINDS
    _STATUS_NAMES: Sequence[str] = STATUS_NAMES
    _EXCHANGED: Mapping[str, Any] = _CTYPES

    def __init__(
        self,
        fmu: str | Path,
        name: str,
        *,
        logging_on: bool = True,
        log_size: int = 100,
    ) -> None:
        md = self._open(fmu, name, log_size)
        try:
            self._instantiate(md, logging_on)
        except BaseException:
            self.free()
            raise

    def _instantiate(self, md: Any, logging_on: bool) -> None:
        """``fmi2Instantiate`` with the shared callbacks; binds ``fmi2DoStep``."""
        # the FMU keeps a pointer to this struct: it lives as long as self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = _ALLOCATE
        self._callbacks.freeMemory = _FREE
        self._callbacks.componentEnvironment = self._env
        # FMPy's proxy formats the message with vsnprintf, the message being the
        # format: right for C FMUs, wrong for pythonfmu, which passes final text
        # (a "%" in it would read arguments that were never passed)
        if not _is_pythonfmu(self._fmu):
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(self._callbacks))
            except Exception as exc:  # pragma: no cover - platform without the proxy
                _log.debug("FMPy logger proxy unavailable: %s", exc)
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:
            why = self._recent_log() or str(exc)
            raise FmuError(self.name, 0.0, "instantiation failed", why, "fmi2Instantiate") from None
        finally:  # pythonfmu creates its PyState in fmi2Instantiate, even when that fails
            _release_pythonfmu_state(self._fmu)
        self._instantiated = True
        self._comp = ctypes.c_void_p(self._fmu.component)
        self._step = self._per_step_function(
            "fmi2DoStep", [ctypes.c_void_p, fmi2Real, fmi2Real, fmi2Boolean]
        )

    def _open(self, fmu: str | Path, name: str, log_size: int) -> Any:
        """Set the fields, read the interface, load the binary, register for logging.

        Shared by the FMI 2.0 and 3.0 slaves (``_FMI_VERSION``, ``_FMU_CLASS``,
        ``_KIND_OF_TYPE``). Frees what was made before a failure. Returns the
        model description.
        """
        self.name = name
        self.fmu_path = Path(fmu)
        self._log: deque[tuple[int, str]] = deque(maxlen=log_size)
        self._count = 0  # messages received so far
        self._mark = 0  # value of _count when the current FMI call started
        self._unzipdir: str | None = None
        self._fmu: Any = None
        self._instantiated = False
        self._fatal = False  # an FMI call returned fmi2Fatal / fmi3Fatal
        self._time = 0.0
        try:
            md = read_fmu_description(self.fmu_path, name, self._FMI_VERSION)
            self.model_description = md
            self._read_interface(md)
            self._fmu = self._load_binary(md)
            self._env = next(_IDS)
            _SLAVES[self._env] = self
        except BaseException:
            self.free()
            raise
        return md

    def _read_interface(self, md: Any) -> None:
        """The variables (engine kinds from ``_KIND_OF_TYPE``) and the outputs' feedthrough."""
        kinds = self._KIND_OF_TYPE
        self._vars = {
            v.name: Variable(
                v.name,
                kinds.get(v.type, v.type.lower()),
                v.causality or "local",
                v.variability or "continuous",
                int(v.valueReference),
                v.start,
            )
            for v in md.modelVariables
        }
        self._feedthrough: dict[str, bool | None] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            self._feedthrough[unknown.variable.name] = (
                None if deps is None else any(d.causality == "input" for d in deps)
            )

    def _load_binary(self, md: Any) -> Any:
        """Extract the archive into a temporary folder and load its library (``_FMU_CLASS``).

        Extracted by us, not ``fmpy.extract``: entries escaping the folder are
        refused. A missing or broken binary is one ConfigError line.
        """
        self._unzipdir = tempfile.mkdtemp(prefix="crane-fmu-")
        safe_extract(self.fmu_path, self._unzipdir)
        cwd = os.getcwd()  # FMPy changes into binaries/ and stays there when loading fails
        try:
            return self._FMU_CLASS(
                guid=md.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=self.name,
            )
        except Exception as exc:  # no binary for this platform, a broken library, ...
            why = " ".join(str(exc).replace(self._unzipdir, "<FMU>").split())
            raise ConfigError(
                f"{self.fmu_path}: component {self.name!r}: cannot load the FMU's binary: "
                f"{why or type(exc).__name__}"
            ) from None
        finally:
            os.chdir(cwd)

    # -- logging ---------------------------------------------------------
    def _on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        label = self._status_name(status)
        self._count += 1
        self._log.append((self._count, f"[{label}] {cat}: {text}" if cat else f"[{label}] {text}"))
        if status >= 1:
            _log.debug("%s %s: %s", self.name, label, text)

    def _recent_log(self) -> str:
        """Messages logged since the current call started (else the last one), max 5."""
        recent = [text for seq, text in self._log if seq > self._mark][-5:]
        if not recent and self._log:
            recent = [self._log[-1][1]]
        return " | ".join(recent)

    def _status_name(self, code: int) -> str:
        names = self._STATUS_NAMES
        return names[code] if 0 <= code < len(names) else f"status {code}"

    # -- Slave interface ---------------------------------------------------
    @property
    def variables(self) -> Mapping[str, Variable]:
        """All model variables by name."""
        return self._vars

    def direct_feedthrough(self, output: str) -> bool | None:
        """From ``ModelStructure/Outputs`` (None when ``dependencies`` is absent)."""
        return self._feedthrough.get(output)

    def _c_function(self, name: str, argtypes: list) -> Any:
        """A ctypes pointer to ``name`` of the FMU's library, typed, returning the status.

        ``dll[name]`` makes a new function object (``dll.name`` would return the
        one FMPy has configured), so FMPy's own bindings stay untouched.
        """
        f = self._fmu.dll[name]
        f.argtypes = argtypes
        f.restype = ctypes.c_int
        return f

    def _per_step_function(self, name: str, argtypes: list | None = None) -> Any:
        """``name`` of the FMU's library for the hot loop, returning the status.

        ``argtypes`` None: called with ctypes objects only (see the module
        docstring). A Python-API function (the GIL kept) for pythonfmu's library.
        """
        dll = self._fmu.dll
        lib = ctypes.PyDLL if _is_pythonfmu(self._fmu) else ctypes.CDLL
        f = lib(dll._name, handle=dll._handle)[name]
        f.argtypes = argtypes
        f.restype = ctypes.c_int
        return f

    def _failed(self, status: int, call: str) -> FmuError:
        """The error of an FMI call that returned ``status`` (worse than a warning)."""
        if status == _FATAL:
            self._fatal = True
        return FmuError(self.name, self._time, self._status_name(status), self._recent_log(), call)

    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """Batched ``Get`` calls of ``references`` into ``out`` (pointers resolved now)."""
        return self._accessor(kind, references, out, get=True)

    def writer(
        self, kind: str, references: Sequence[int], values: np.ndarray
    ) -> Callable[[], None]:
        """Batched ``Set`` calls of ``references`` from ``values`` (pointers resolved now)."""
        return self._accessor(kind, references, values, get=False)

    def _accessor(
        self, kind: str, references: Sequence[int], buf: np.ndarray, get: bool
    ) -> Callable[[], None]:
        """One ``fmi2Get<kind>`` / ``fmi2Set<kind>`` of ``references`` on ``buf`` (ctypes)."""
        n = len(references)
        self._check_buffer(kind, n, buf)
        vr = (fmi2ValueReference * n)(*references)
        ctype = ctypes.POINTER(_CTYPES[kind])
        ptr = buf.ctypes.data_as(ctype)
        call = f"fmi2{'Get' if get else 'Set'}{kind.capitalize()}"
        f = self._per_step_function(call)
        comp = ctypes.c_void_p(self._fmu.component)
        nvr = ctypes.c_size_t(n)
        failed = self._failed

        def exchange() -> None:
            status = f(comp, vr, nvr, ptr)
            if status > _WARNING:
                raise failed(status, call)

        exchange.keep = (vr, buf)  # the arrays must outlive the call
        return exchange

    def _check_buffer(self, kind: str, n: int, buf: np.ndarray) -> None:
        """ConfigError unless ``kind`` is exchanged and ``buf`` its contiguous buffer of ``n``."""
        if kind not in self._EXCHANGED:
            raise ConfigError(f"component {self.name!r}: cannot exchange {kind} variables")
        if buf.dtype != BUFFER_DTYPES[kind] or buf.shape != (n,) or not buf.flags.c_contiguous:
            raise ConfigError(
                f"component {self.name!r}: {kind} buffer must be contiguous "
                f"{np.dtype(BUFFER_DTYPES[kind])} of length {n}"
            )

    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """``fmi2SetString`` (parameters and start values)."""
        n = len(references)
        vr = (fmi2ValueReference * n)(*references)
        val = (fmi2String * n)(*(str(v).encode("utf-8") for v in values))
        self._call("fmi2SetString", vr, n, val)

    def _call(self, call: str, *args: Any) -> int:
        """FMPy's ``call(component, *args)``; a failed status is an FmuError."""
        self._mark = self._count
        try:
            return getattr(self._fmu, call)(self._fmu.component, *args)
        except FMICallException as exc:
            raise self._failed(exc.status, call) from None

    def setup(self, start: float, stop: float | None) -> None:
        """``fmi2SetupExperiment`` without tolerance."""
        self._time = start
        self._call(
            "fmi2SetupExperiment",
            0,
            0.0,
            start,
            0 if stop is None else 1,
            0.0 if stop is None else stop,
        )

    def enter_initialization(self) -> None:
        """``fmi2EnterInitializationMode``."""
        self._call("fmi2EnterInitializationMode")

    def exit_initialization(self) -> None:
        """``fmi2ExitInitializationMode``."""
        self._call("fmi2ExitInitializationMode")

    def do_step(self, t: float, h: float) -> int:
        """``fmi2DoStep(t, h)``; returns 0 or 1, raises FmuError on worse statuses."""
        self._time = t
        self._mark = self._count
        status = self._step(self._comp, t, h, fmi2True)
        if status > _WARNING:
            raise self._failed(status, "fmi2DoStep")
        self._time = t + h
        return status

    def terminate(self) -> None:
        """``fmi2Terminate``."""
        self._call("fmi2Terminate")

    def free(self) -> None:
        """``fmi2FreeInstance``, unload the library, remove the temporary folder."""
        fmu, self._fmu = self._fmu, None
        try:
            if fmu is not None:
                if self._fatal:
                    # FMI 2.0: no function may be called after fmi2Fatal, and pythonfmu
                    # (0.7.0) has already released the Python objects that its
                    # fmi2FreeInstance would release again: leak the instance and keep
                    # the library loaded instead
                    _log.debug("component %r: not freed after fmi2Fatal", self.name)
                elif self._instantiated:
                    fmu.freeInstance()  # also unloads the library
                else:
                    fmu.freeLibrary()
        except Exception as exc:
            _log.warning("component %r: freeing the FMU failed: %s", self.name, exc)
        finally:
            self._instantiated = False
            _SLAVES.pop(getattr(self, "_env", 0), None)  # the FMU can no longer log
            if self._unzipdir is not None:
                shutil.rmtree(self._unzipdir, ignore_errors=True)
                self._unzipdir = None

    @property
    def unzip_directory(self) -> str | None:
        """The temporary folder the FMU was extracted into (None once freed)."""
        return self._unzipdir

    def get_log(self) -> list[str]:
        """The recent log messages of the FMU, oldest first."""
        return [text for _, text in self._log]
