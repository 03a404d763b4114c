"""Run an FMU out of process, so that a crash or a hang cannot take the master down.

:class:`IsolatedSlave` is a :class:`~crane_cosim.master.engine.slave.Slave` whose FMU lives
in a child Python process (``python -m crane_cosim.master.isolation FD``), hosted there by
an ordinary :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave`. The two talk over a
Unix socket pair with :class:`multiprocessing.connection.Connection`
(pickled tuples); no ``multiprocessing`` start method is involved, so the
user's main module is never re-imported.

Protocol (parent -> child, one reply per request)::

    ("open", fmu, name)                  -> variables, feedthrough
    ("reader" | "writer", kind, refs)    -> id of a buffer in the child
    ("call", method, args, writes, read) -> result [, values of every reader]
    ("free",)                            -> None, then the child exits

Every reply also carries the FMU log messages logged since the previous one.
Writes are deferred: a writer only copies its buffer, and the copies travel
with the next request. ``do_step`` and ``exit_initialization`` bring back the
values of every reader, so a communication step costs ONE round trip; a read
after a write (initialisation rounds) costs one more.

Failure handling:

- an FMI status worse than warning in the child: the same
  :class:`~crane_cosim.master.errors.FmuError` as in process;
- the child dies (``os.abort()``, a segmentation fault, ``os._exit``):
  :class:`~crane_cosim.master.errors.SlaveCrashError` naming the signal and the last line
  the child wrote (its stdout/stderr go to a file; ``faulthandler`` is on);
- a ``do_step`` longer than ``step_timeout`` [s] of wall time: the child is
  killed and :class:`~crane_cosim.master.errors.StepTimeoutError` raised.

The child extracts the FMU into a private temporary folder (``TMPDIR`` of the
child) that the parent removes in :meth:`IsolatedSlave.free`, also when the
child was killed. The child leaves with ``os._exit`` after freeing the FMU
(no exit-time destructors of native FMU libraries run).

Cost: starting a child (Python, numpy, FMPy, the FMU) takes about 0.3-1 s, and
each communication step about 30-80 microseconds of pickling and socket
round trip on top of the FMU's own time.
"""

from __future__ import annotations

import faulthandler
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from crane_cosim.master.engine.slave import BUFFER_DTYPES, Slave, Variable
from crane_cosim.master.errors import (
    ConfigError,
    FmuError,
    MasterError,
    SlaveCrashError,
    StepTimeoutError,
)

import crane_cosim

__all__ = ["DEFAULT_CALL_TIMEOUT", "IsolatedSlave"]

#: Wall-time limit of every call other than ``do_step`` (instantiation included) [s].
DEFAULT_CALL_TIMEOUT = 120.0

_DEFAULT = object()
_ROOT = Path(crane_cosim.__file__).resolve().parents[1]  # holds the crane_cosim package
_CALL_NAMES = {
    "setup": "fmi2SetupExperiment",
    "enter_initialization": "fmi2EnterInitializationMode",
    "exit_initialization": "fmi2ExitInitializationMode",
    "do_step": "fmi2DoStep",
    "terminate": "fmi2Terminate",
    "set_string": "fmi2SetString",
    "read": "fmi2Get*",
    "get_log": "get_log",
}


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(code).name
    except ValueError:
        return f"signal {code}"


class IsolatedSlave(Slave):
    """An FMI 2.0 co-simulation FMU hosted in a child process.

    Parameters
    ----------
    fmu, name
        The archive and the instance name, as for
        :class:`~crane_cosim.master.engine.fmpy_slave.FmpySlave`.
    step_timeout : float, optional
        Wall-time limit of one ``do_step`` [s]; None: no limit.
    call_timeout : float, optional
        Wall-time limit of every other call [s] (default
        :data:`DEFAULT_CALL_TIMEOUT`); None: no limit.
    log_size : int
        Number of FMU log messages kept (default 100), as for ``FmpySlave``.
    python : str, optional
        Interpreter of the child (default: this one).

    Raises
    ------
    ConfigError
        The file is not an FMI 2.0 co-simulation FMU, or a limit is not > 0.
    FmuError
        Instantiation failed, or the child could not start
        (:class:`~crane_cosim.master.errors.SlaveCrashError`).
    """

    def __init__(
        self,
        fmu: str | os.PathLike[str],
        name: str,
        *,
        step_timeout: float | None = None,
        call_timeout: float | None = DEFAULT_CALL_TIMEOUT,
        log_size: int = 100,
        python: str | None = None,
    ) -> None:
        for what, v in (("step_timeout", step_timeout), ("call_timeout", call_timeout)):
            if v is not None and not (float(v) > 0 and np.isfinite(float(v))):
                raise ConfigError(f"component {name!r}: {what} = {v!r} s must be finite and > 0")
        self.name = name
        self.fmu_path = Path(fmu)
        self.step_timeout = None if step_timeout is None else float(step_timeout)
        self.call_timeout = None if call_timeout is None else float(call_timeout)
        self._log: deque[str] = deque(maxlen=log_size)
        self._time = 0.0
        self._dead: SlaveCrashError | StepTimeoutError | None = None
        self._conn: Connection | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._pending: dict[int, np.ndarray] = {}
        self._cache: list[np.ndarray] = []
        self._fresh = False
        self._tmp = tempfile.mkdtemp(prefix="crane-iso-")
        self._host_log = Path(self._tmp) / "host.log"
        try:
            self._start(python or sys.executable)
            names, feed = self._request(
                ("open", str(self.fmu_path.absolute()), name), "fmi2Instantiate"
            )
            self._vars = {v[0]: Variable(*v) for v in names}
            self._feedthrough: dict[str, bool | None] = dict(feed)
        except BaseException:
            self.free()
            raise

    # -- process ---------------------------------------------------------
    def _start(self, python: str) -> None:
        parent, child = socket.socketpair()
        try:
            env = dict(os.environ)
            env["TMPDIR"] = self._tmp
            env["PYTHONPATH"] = os.pathsep.join(
                p for p in (str(_ROOT), env.get("PYTHONPATH", "")) if p
            )
            with open(self._host_log, "wb") as log:
                self._proc = subprocess.Popen(
                    [python, "-m", "crane_cosim.master.isolation", str(child.fileno())],
                    pass_fds=(child.fileno(),),
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    env=env,
                    cwd=self._tmp,
                )
        except BaseException:
            parent.close()
            raise
        finally:
            child.close()
        self._conn = Connection(parent.detach())

    def _host_tail(self) -> str:
        """The most telling line the child wrote (a fatal error line, else its last)."""
        try:
            lines = [ln.strip() for ln in self._host_log.read_text("utf-8", "replace").splitlines()]
        except OSError:
            return ""
        lines = [ln for ln in lines if ln]
        for ln in lines:
            if ln.startswith("Fatal Python error"):
                return ln
        return lines[-1] if lines else ""

    def _died(self, call: str) -> SlaveCrashError:
        proc = self._proc
        code = None
        if proc is not None:
            try:
                code = proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                code = proc.wait()
        if code is None:
            how = "connection lost"
        elif code < 0:
            how = f"killed by {_signal_name(-code)}"
        else:
            how = f"exit code {code}"
        tail = self._host_tail()
        logs = list(self._log)[-3:]
        if tail:
            logs.append(tail)
        return SlaveCrashError(self.name, self._time, call, how, " | ".join(logs))

    def _kill(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - unkillable process
                pass

    def _request(self, msg: tuple, call: str, limit: float | object | None = _DEFAULT) -> Any:
        """Send ``msg``, wait at most ``limit`` [s] (default: call_timeout), return the result."""
        if self._dead is not None:
            raise self._dead
        conn = self._conn
        if conn is None:
            raise FmuError(self.name, self._time, "fmi2Error", "used after free", call)
        if limit is _DEFAULT:
            limit = self.call_timeout
        try:
            conn.send(msg)
            if not conn.poll(limit):
                if self._proc is not None and self._proc.poll() is not None:
                    raise EOFError
                self._kill()
                self._dead = StepTimeoutError(
                    self.name, self._time, limit or 0.0, call, " | ".join(list(self._log)[-3:])
                )
                raise self._dead
            reply = conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            self._dead = self._died(call)
            raise self._dead from None
        status, payload, logs = reply
        self._log.extend(logs)
        if status == "ok":
            return payload
        raise _rebuild(payload)

    def _flush(self) -> list[tuple[int, np.ndarray]]:
        writes = list(self._pending.items())
        self._pending.clear()
        return writes

    def _call(self, method: str, args: tuple = (), read: bool = False) -> Any:
        limit = self.step_timeout if method == "do_step" else self.call_timeout
        msg = ("call", method, args, self._flush(), read)
        return self._take(self._request(msg, _CALL_NAMES[method], limit), read)

    def _take(self, result: Any, read: bool) -> Any:
        if read:
            value, values = result
            self._cache = values
            self._fresh = True
            return value
        return result

    # -- Slave interface ---------------------------------------------------
    @property
    def variables(self) -> Mapping[str, Variable]:
        """All model variables by name (as read by the child)."""
        return self._vars

    def direct_feedthrough(self, output: str) -> bool | None:
        """From the FMU's ``ModelStructure/Outputs``."""
        return self._feedthrough.get(output)

    def reader(self, kind: str, references: Sequence[int], out: np.ndarray) -> Callable[[], None]:
        """A read of ``references`` into ``out``, from the values of the last round trip."""
        if kind not in BUFFER_DTYPES:
            raise ConfigError(f"component {self.name!r}: cannot exchange {kind} variables")
        rid = self._request(("reader", kind, [int(r) for r in references]), "reader")
        copyto = np.copyto

        def read() -> None:
            if not self._fresh:
                self._call("read", (), read=True)
            copyto(out, self._cache[rid])

        return read

    def writer(
        self, kind: str, references: Sequence[int], values: np.ndarray
    ) -> Callable[[], None]:
        """A write of ``values`` to ``references``, sent with the next round trip."""
        if kind not in BUFFER_DTYPES:
            raise ConfigError(f"component {self.name!r}: cannot exchange {kind} variables")
        wid = self._request(("writer", kind, [int(r) for r in references]), "writer")
        pending = self._pending

        def write() -> None:
            pending[wid] = values.copy()
            self._fresh = False

        return write

    def set_string(self, references: Sequence[int], values: Sequence[str]) -> None:
        """``fmi2SetString`` in the child."""
        self._fresh = False
        self._call("set_string", ([int(r) for r in references], [str(v) for v in values]))

    def setup(self, start: float, stop: float | None) -> None:
        """``fmi2SetupExperiment`` in the child [s]."""
        self._time = float(start)
        self._fresh = False
        self._call("setup", (start, stop))

    def enter_initialization(self) -> None:
        """``fmi2EnterInitializationMode`` in the child."""
        self._fresh = False
        self._call("enter_initialization")

    def exit_initialization(self) -> None:
        """``fmi2ExitInitializationMode`` in the child; brings back every reader's values."""
        self._fresh = False
        self._call("exit_initialization", read=True)

    def do_step(self, t: float, h: float) -> int:
        """``fmi2DoStep`` in the child within ``step_timeout`` [s]; one round trip."""
        self._time = t
        self._fresh = False
        status = self._call("do_step", (t, h), read=True)
        self._time = t + h
        return int(status)

    def terminate(self) -> None:
        """``fmi2Terminate`` in the child."""
        self._call("terminate")

    def free(self) -> None:
        """Free the FMU, end the child (killed if it does not answer), remove its folder."""
        conn, self._conn = self._conn, None
        try:
            if conn is not None and self._dead is None and self._proc is not None:
                try:
                    conn.send(("free",))
                    if conn.poll(10.0):
                        conn.recv()
                except (EOFError, OSError):
                    pass
            if self._proc is not None:
                try:
                    self._proc.wait(timeout=10.0)
                except subprocess.TimeoutExpired:
                    self._kill()
        finally:
            if conn is not None:
                conn.close()
            if self._tmp is not None:
                shutil.rmtree(self._tmp, ignore_errors=True)
                self._tmp = None

    @property
    def process(self) -> subprocess.Popen[bytes] | None:
        """The child process (None if it never started)."""
        return self._proc

    def get_log(self) -> list[str]:
        """The FMU log messages received so far, oldest first."""
        return list(self._log)


def _rebuild(payload: tuple) -> MasterError:
    kind, *rest = payload
    if kind == "FmuError":
        return FmuError(*rest)
    if kind == "ConfigError":
        return ConfigError(rest[0])
    return MasterError(rest[0])


# --------------------------------------------------------------------------- child


def _pack(exc: BaseException) -> tuple:
    if isinstance(exc, FmuError):
        return ("FmuError", exc.component, exc.time, exc.status, exc.log, exc.call)
    if isinstance(exc, ConfigError):
        return ("ConfigError", exc.message)
    text = " ".join(str(exc).split()) or type(exc).__name__
    return ("MasterError", f"{type(exc).__name__}: {text}")


def _child_main(fd: int) -> None:  # pragma: no cover - runs in the child process
    """Host one FmpySlave and serve requests on the connection ``fd`` until "free"."""
    faulthandler.enable()
    # Ctrl-C, SIGTERM and SIGHUP reach the whole process group: the parent handles them
    # (it ends the run cleanly and frees this child); the child must not die first.
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    conn = Connection(fd)
    slave = None
    readers: list[tuple[np.ndarray, Callable[[], None]]] = []
    writers: list[tuple[np.ndarray, Callable[[], None]]] = []
    sent = 0

    def new_logs() -> list[str]:
        nonlocal sent
        count = getattr(slave, "_count", 0)
        if slave is None or count == sent:
            return []
        fresh = [text for seq, text in slave._log if seq > sent]
        sent = count
        return fresh

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent is gone: free the FMU, remove our folder
            if slave is not None:
                slave.free()
            tmp = os.environ.get("TMPDIR", "")
            if Path(tmp).name.startswith("crane-iso-"):
                os.chdir("/")
                shutil.rmtree(tmp, ignore_errors=True)
            break
        op = msg[0]
        if op == "free":
            if slave is not None:
                slave.free()
            try:
                conn.send(("ok", None, new_logs()))
            except OSError:
                pass
            break
        try:
            if op == "open":
                from crane_cosim.master.engine.fmpy_slave3 import open_fmu_slave

                slave = open_fmu_slave(msg[1], msg[2])  # FMI 2.0 or 3.0
                variables = [
                    (v.name, v.kind, v.causality, v.variability, v.reference, v.start)
                    for v in slave.variables.values()
                ]
                feed = [(n, slave.direct_feedthrough(n)) for n in slave.variables]
                result: Any = (variables, feed)
            elif op in ("reader", "writer"):
                kind, refs = msg[1], msg[2]
                buf = np.zeros(len(refs), dtype=BUFFER_DTYPES[kind])
                if op == "reader":
                    readers.append((buf, slave.reader(kind, refs, buf)))
                    result = len(readers) - 1
                else:
                    writers.append((buf, slave.writer(kind, refs, buf)))
                    result = len(writers) - 1
            elif op == "call":
                _, method, args, writes, read = msg
                for wid, values in writes:
                    buf, write = writers[wid]
                    buf[:] = values
                    write()
                if method == "read":
                    value = None
                elif method == "set_string":
                    value = slave.set_string(*args)
                else:
                    value = getattr(slave, method)(*args)
                if read:
                    for _, r in readers:
                        r()
                    result = (value, [buf.copy() for buf, _ in readers])
                else:
                    result = value
            else:
                raise ConfigError(f"unknown request {op!r}")
            conn.send(("ok", result, new_logs()))
        except Exception as exc:
            try:
                conn.send(("err", _pack(exc), new_logs()))
            except OSError:
                break
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":  # pragma: no cover - the child's entry point
    _child_main(int(sys.argv[1]))
