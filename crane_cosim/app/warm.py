"""Warm workers: many runs in a few long-lived processes that load each FMU once.

A sweep or a benchmark of hundreds of runs spends much of each run starting a
Python interpreter, importing numpy and scipy, extracting four FMUs and
instantiating them. Here one *warm worker* process per concurrent run stays
alive across runs (``python -m crane_cosim.app.warm --serve``). It extracts and
instantiates each FMU once (:class:`FmuCache`); when a run ends cleanly
(``fmi2Terminate`` succeeded, no ``fmi2Fatal``) the instance is not freed but
``fmi2Reset``, and the next run sets its own parameters on it and initialises it
as usual. With pythonfmu 0.7.0 ``fmi2Reset`` constructs a new instance of the
FMU's Python class (the module stays imported), so every run starts from the
same state as in a fresh process: the results are the same bytes
(``tests/test_warm.py``).

Isolation is kept where it matters: a run never shares a process with another
run at the same time; a worker that crashes, hangs past the run's time limit
(it is killed) or is asked to load a different FMU under a model identifier it
has already imported (pythonfmu would reuse the old Python module) is replaced
by a fresh one. An instance whose run failed is freed, never reused.

:class:`WarmPool` is the parent side: :meth:`WarmPool.run` runs one prepared
run folder (as ``python -m crane_cosim.app.sweep --run-one`` would) in an idle worker,
starting one if none is idle. :func:`shared_pool` is the pool of the current
process, used by :func:`crane_cosim.app.sweep_run.execute_run` (``RunTask.warm``).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import queue
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crane_cosim.master.engine.fmpy_slave import FmpySlave
from crane_cosim.master.system import Component

__all__ = ["FmuCache", "WarmFmpySlave", "WarmPool", "WarmResult", "serve", "shared_pool"]

#: Exit code of a worker that found its parent gone.
_ORPHANED = 3


class StaleWorker(Exception):
    """This worker has imported another FMU under the same model identifier."""


# =========================================================================== worker side
class WarmFmpySlave(FmpySlave):
    """An :class:`FmpySlave` that is reset and kept for the next run instead of freed.

    :meth:`free` after a successful :meth:`terminate` calls ``fmi2Reset`` and
    hands the instance back to its :class:`FmuCache`; in every other case
    (failed run, ``fmi2Fatal``, reset refused) it frees it for good.
    """

    def __init__(self, fmu: str | Path, name: str, cache: FmuCache, key: tuple[str, str]) -> None:
        self._cache: FmuCache | None = None  # set once instantiated (free() may run before)
        self._ended_ok = False
        super().__init__(fmu, name)
        self._cache, self._key = cache, key

    def terminate(self) -> None:
        """``fmi2Terminate``; a run that gets here may hand its instance on."""
        super().terminate()
        self._ended_ok = True

    def free(self) -> None:
        """``fmi2Reset`` and back to the cache after a clean run, else ``fmi2FreeInstance``."""
        cache, ok = self._cache, self._ended_ok
        self._ended_ok = False
        if cache is not None and ok and not self._fatal and self._fmu is not None:
            try:
                self._call("fmi2Reset")
            except Exception:  # refused: this instance is not reused
                pass
            else:
                self._log.clear()
                self._count = self._mark = 0
                cache.give_back(self)
                return
        self.release()

    def release(self) -> None:
        """Free the instance for good (:meth:`FmpySlave.free`)."""
        self._cache = None
        super().free()


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class FmuCache:
    """The FMU instances of one worker process, kept across runs.

    Parameters
    ----------
    strict : bool
        Refuse (:class:`StaleWorker`) to load an FMU whose model identifier was
        already loaded from different bytes (pythonfmu imports its Python
        module once per process, so the new FMU would run the old code).
    """

    def __init__(self, strict: bool = True) -> None:
        self.strict = strict
        self._idle: dict[tuple[str, str], list[WarmFmpySlave]] = {}
        self._digests: dict[tuple[str, int, int, int], str] = {}
        self._identifiers: dict[str, str] = {}
        #: instances created and reused so far (for the tests and the benchmarks)
        self.created = 0
        self.reused = 0

    def _sha(self, fmu: Path) -> str:
        p = fmu.resolve()
        st = p.stat()
        key = (str(p), st.st_mtime_ns, st.st_size, st.st_ino)
        sha = self._digests.get(key)
        if sha is None:
            sha = self._digests[key] = _digest(p)
        return sha

    def slave(self, c: Component) -> WarmFmpySlave:
        """An initialisable instance of ``c``'s FMU: a reset one if idle, else a new one."""
        sha = self._sha(Path(c.fmu))
        key = (c.name, sha)
        idle = self._idle.get(key)
        if idle:
            self.reused += 1
            return idle.pop()
        s = WarmFmpySlave(c.fmu, c.name, self, key)
        ident = s.model_description.coSimulation.modelIdentifier
        if self._identifiers.setdefault(ident, sha) != sha and self.strict:
            s.release()
            raise StaleWorker(f"{c.fmu}: model identifier {ident!r} already loaded")
        self.created += 1
        return s

    def give_back(self, s: WarmFmpySlave) -> None:
        """Keep a reset instance for the next run."""
        self._idle.setdefault(s._key, []).append(s)

    def close(self) -> None:
        """Free every idle instance."""
        for group in self._idle.values():
            while group:
                group.pop().release()


def _watch_parent(parent: int) -> None:
    """Exit when the process that started this worker is gone (checked every 0.5 s)."""

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(_ORPHANED)
            time.sleep(0.5)

    threading.Thread(target=watch, name="warm-parent-watch", daemon=True).start()


def serve() -> int:
    """``python -m crane_cosim.app.warm --serve``: run the run folders named on stdin, one per line.

    Each request is one JSON line ``{"run_dir": ..., "fresh": bool}``; each reply
    one JSON line on the original stdout: ``{"rc": int, "error": str, "created":
    int, "reused": int, "cpu_s": float}`` (``cpu_s``: this process's CPU time of
    the run [s]) or ``{"restart": true}`` (:class:`StaleWorker`).
    Anything else printed goes to stderr.
    """
    from .sweep_run import run_one

    parent = int(os.environ.get("CRANE_WARM_PARENT", "0") or 0)
    if parent:
        _watch_parent(parent)
    reply = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    cache = FmuCache()
    try:
        for line in sys.stdin:
            req = json.loads(line)
            cache.strict = not req.get("fresh", False)
            out: dict[str, Any] = {}
            before = cache.reused
            cpu0 = time.process_time()
            try:
                out["rc"] = run_one(Path(req["run_dir"]), cache.slave)
            except StaleWorker:
                reply.write(json.dumps({"restart": True}) + "\n")
                break
            except BaseException as exc:  # a bad run is a failed row, never a dead worker
                out = {"rc": 1, "error": " ".join(f"{type(exc).__name__}: {exc}".split())}
                print(f"crane-cosim warm worker: {out['error']}", file=sys.stderr)
            out.update(
                created=cache.created,
                reused=cache.reused - before,
                cpu_s=time.process_time() - cpu0,
            )
            reply.write(json.dumps(out) + "\n")
    finally:
        with contextlib.suppress(Exception):
            cache.close()
        sys.stderr.flush()
    os._exit(0)  # no interpreter teardown with pythonfmu libraries loaded


# =========================================================================== parent side
@dataclass(frozen=True)
class WarmResult:
    """What a worker reported for one run.

    Parameters
    ----------
    returncode : int or None
        The run's exit code (0 ok, 1 run error, 2 bad scenario), a negative
        signal number when the worker died, None on a timeout (worker killed).
    stderr : str
        What the worker wrote to stderr during the run.
    reused : bool
        The run started from instances of an earlier run (reset, not loaded).
    cpu_s : float or None
        CPU time of the worker process during the run [s] (None: no reply).
    """

    returncode: int | None
    stderr: str
    reused: bool = False
    cpu_s: float | None = None


class _Worker:
    """One ``crane_cosim.app.warm --serve`` process, its temporary folder and its log."""

    def __init__(self, python: str, env: Mapping[str, str] | None) -> None:
        self.tmp = Path(tempfile.mkdtemp(prefix="crane-warm-"))
        self.log = open(self.tmp / "stderr.log", "w+b")  # closed in stop()
        full = {**(env or os.environ), "TMPDIR": str(self.tmp)}
        full["CRANE_WARM_PARENT"] = str(os.getpid())
        full.pop("CRANE_SWEEP_PARENT", None)  # its prctl would tie us to one thread
        self.proc = subprocess.Popen(
            [python, "-m", "crane_cosim.app.warm", "--serve"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log,
            env=full,
            start_new_session=True,
        )
        self.buf = b""
        self.runs = 0

    def request(self, run_dir: Path, fresh: bool, timeout: float) -> dict[str, Any] | None:
        """Send one run; its reply, or None on timeout or death (then the worker is dead)."""
        start = self.log.seek(0, os.SEEK_END)
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            req = json.dumps({"run_dir": str(run_dir), "fresh": fresh}) + "\n"
            self.proc.stdin.write(req.encode())
            self.proc.stdin.flush()
        except OSError:
            return None
        deadline = time.monotonic() + timeout
        fd = self.proc.stdout.fileno()
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return None  # (the caller kills it)
            chunk = os.read(fd, 65536)
            if not chunk:  # died
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.proc.wait(timeout=10)
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        self.runs += 1
        msg = json.loads(line)
        self.log.seek(start)
        msg["stderr"] = self.log.read().decode("utf-8", "replace")
        return msg

    def stderr_tail(self) -> str:
        self.log.seek(0)
        return self.log.read()[-4000:].decode("utf-8", "replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, kill: bool = False) -> None:
        """End the worker (closing its stdin lets it free its FMUs) and remove its folder."""
        with contextlib.suppress(OSError):
            if self.proc.stdin:
                self.proc.stdin.close()
        if kill:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        with contextlib.suppress(OSError):
            if self.proc.stdout:
                self.proc.stdout.close()
        self.log.close()
        shutil.rmtree(self.tmp, ignore_errors=True)


class WarmPool:
    """Warm worker processes, started on demand, one per run in flight.

    Parameters
    ----------
    python : str, optional
        Interpreter of the workers (default: this one).
    env : mapping, optional
        Environment of the workers (default: this process's).
    on_run : callable, optional
        Called with every :class:`WarmResult` (e.g. to count the reuses).

    Notes
    -----
    Thread-safe: :meth:`run` may be called from several threads at once; each
    call gets a worker of its own. Use as a context manager, or call
    :meth:`close`.
    """

    def __init__(
        self,
        python: str | None = None,
        env: Mapping[str, str] | None = None,
        on_run: Callable[[WarmResult], None] | None = None,
    ) -> None:
        self.python = python or sys.executable
        self.env = dict(env) if env is not None else None
        self.on_run = on_run
        self._idle: queue.SimpleQueue[_Worker] = queue.SimpleQueue()
        self._all: set[_Worker] = set()
        self._lock = threading.Lock()
        self._closed = False

    def _take(self) -> _Worker:
        while True:
            try:
                w = self._idle.get_nowait()
            except queue.Empty:
                break
            if w.alive():
                return w
            self._drop(w)
        w = _Worker(self.python, self.env)
        with self._lock:
            self._all.add(w)
        return w

    def _drop(self, w: _Worker, kill: bool = False) -> None:
        with self._lock:
            self._all.discard(w)
        w.stop(kill=kill)

    def run(self, run_dir: str | os.PathLike[str], timeout: float) -> WarmResult:
        """Run the prepared run folder ``run_dir`` (see ``.sweep_run``) in a warm worker.

        Parameters
        ----------
        run_dir : path
            A folder written by :func:`crane_cosim.app.sweep.execute_run` (``run.json`` and
            the scenario).
        timeout : float
            Wall-time limit [s]; the worker is killed when it is exceeded.
        """
        if self._closed:
            raise RuntimeError("the warm pool is closed")
        fresh = False
        for _ in range(2):  # a second time in a new worker after a StaleWorker refusal
            w = self._take()
            msg = w.request(Path(run_dir), fresh, timeout)
            if msg is None:  # timed out (still running: killed) or died by itself
                tail, code = w.stderr_tail(), w.proc.poll()
                self._drop(w, kill=True)
                res = WarmResult(code, tail)
                break
            if msg.get("restart"):
                self._drop(w)
                fresh = True
                continue
            self._idle.put(w)
            res = WarmResult(
                int(msg["rc"]), msg.get("stderr", ""), bool(msg.get("reused")), msg.get("cpu_s")
            )
            break
        if self.on_run is not None:
            self.on_run(res)
        return res

    def close(self) -> None:
        """Stop every worker (idempotent)."""
        self._closed = True
        with self._lock:
            workers = list(self._all)
            self._all.clear()
        for w in workers:
            w.stop()

    def __enter__(self) -> WarmPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SHARED: WarmPool | None = None
_SHARED_LOCK = threading.Lock()


def shared_pool() -> WarmPool:
    """The warm pool of this process (created on first use, closed at exit)."""
    global _SHARED
    with _SHARED_LOCK:
        if _SHARED is None or _SHARED._closed:
            _SHARED = WarmPool()
            atexit.register(_SHARED.close)
        return _SHARED


def main(argv: list[str] | None = None) -> int:
    """``python -m crane_cosim.app.warm --serve`` (the worker; see :func:`serve`)."""
    args = sys.argv[1:] if argv is None else argv
    if args != ["--serve"]:
        print("usage: python -m crane_cosim.app.warm --serve", file=sys.stderr)
        return 2
    return serve()


if __name__ == "__main__":
    raise SystemExit(main())
