"""Output folders: one run at a time, never two runs mixed, no truncated file.

- :class:`OutputFolder` takes an exclusive lock (``fcntl.flock``) on
  ``<folder>/.crane-cosim.lock`` and writes its PID into it. A second run
  into the same folder is refused with one line naming the folder and the
  holder's PID. The lock ends with the process, however it ends.
- It keeps a manifest, ``<folder>/.crane-cosim-files.json``, of every file
  the run wrote (each name is added *before* the file is created). A rerun
  of the same kind first removes what the manifest lists and the kind's own
  file names, so the folder never holds files of two runs (for example the
  figures of an earlier run beside results of a run with ``--no-plots``).
  Only plain file names in the folder itself are ever removed.
- :func:`atomic_write` and :func:`atomic_target` write a file through a
  temporary name in the same folder and ``os.replace`` it into place: a
  reader sees the old file or the complete new one, never a truncated one.
- An ``OSError`` while writing becomes :class:`~crane_cosim.master.errors.OutputError`
  (the path, the reason, exit code 1).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import signal
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from .errors import ConfigError, OutputError, RunInterrupted

__all__ = [
    "LOCK_NAME",
    "MANIFEST_NAME",
    "OutputFolder",
    "atomic_target",
    "atomic_write",
    "check_stop",
    "lock_folder",
    "signals_interrupt",
]

#: Lock file of a folder in use (holds the PID of the holder).
LOCK_NAME = ".crane-cosim.lock"
#: Manifest of the files the last run wrote into the folder.
MANIFEST_NAME = ".crane-cosim-files.json"


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On an exception the temporary file is removed and ``path`` is untouched;
    an ``OSError`` is raised as :class:`~crane_cosim.master.errors.OutputError` naming ``path``.
    """
    final = Path(path)
    tmp = _tmp_name(final)
    try:
        yield tmp
        os.replace(tmp, final)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(final, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    Raises
    ------
    OutputError
        The file could not be written (disk full, permission, read-only).
    """
    final = Path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_target(final) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
    return final


def lock_folder(path: Path, name: str = LOCK_NAME, who: str = "run") -> int:
    """Take the exclusive lock ``path/name`` (created with ``path``) and write our PID in it.

    Returns
    -------
    int
        The locked file descriptor; closing it releases the lock (so does the
        end of the process, however it ends).

    Raises
    ------
    ConfigError
        The folder cannot be written, or another process holds the lock: the
        message names the folder and the holder's PID.
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd = os.open(path / name, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ConfigError(
            f"output directory {path}: cannot be written ({exc.strerror or exc})"
        ) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
        os.close(fd)
        raise ConfigError(
            f"output directory {path}: in use by another {who} (PID {holder}); "
            "wait for it to end or choose another --out"
        ) from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError as exc:  # a full disk: a fault of the environment
        os.close(fd)
        raise OutputError(path / name, exc) from None
    return fd


class OutputFolder:
    """An output folder held by one run: lock, manifest and clean-up of the last run.

    Parameters
    ----------
    path : Path
        The folder (created if missing).
    kind : str
        What writes into it, e.g. ``"run"``; a rerun of the same kind cleans up.
    names : iterable of str
        The file names that kind writes (removed too when a folder has no
        manifest yet, e.g. one written by an older version).

    Use as a context manager; :meth:`add` records a file before it is written.
    """

    def __init__(self, path: str | os.PathLike[str], kind: str, names: Iterable[str] = ()) -> None:
        self.path = Path(path)
        self.kind = kind
        self.names = tuple(names)
        self.files: list[str] = []
        self._lock: Any = None

    # -- lock ---------------------------------------------------------------
    def _acquire(self) -> None:
        self._lock = lock_folder(self.path, LOCK_NAME, "run")

    def _release(self) -> None:
        fd, self._lock = self._lock, None
        if fd is not None:
            os.close(fd)  # closing the descriptor releases the flock

    # -- manifest -----------------------------------------------------------
    def _manifest(self) -> Path:
        return self.path / MANIFEST_NAME

    def _remove_previous(self) -> None:
        old: list[str] = []
        try:
            data = json.loads(self._manifest().read_text(encoding="utf-8"))
            if isinstance(data, dict) and data.get("kind") == self.kind:
                old = [n for n in data.get("files", []) if isinstance(n, str)]
        except (OSError, ValueError):
            pass
        for name in {*old, *self.names}:
            if not name or Path(name).name != name or name in (LOCK_NAME, MANIFEST_NAME):
                continue  # only plain names in this folder
            target = self.path / name
            if target.is_file() or target.is_symlink():
                try:
                    target.unlink()
                except OSError as exc:
                    raise OutputError(target, exc) from None

    def add(self, *paths: str | os.PathLike[str]) -> None:
        """Record files of this run in the manifest (call before writing them)."""
        new = [Path(p).name for p in paths if Path(p).name not in self.files]
        if not new:
            return
        self.files.extend(new)
        atomic_write(
            self._manifest(),
            json.dumps({"kind": self.kind, "pid": os.getpid(), "files": self.files}, indent=1)
            + "\n",
        )

    def __enter__(self) -> OutputFolder:
        self._acquire()
        try:
            self._remove_previous()
            self.files = []
            atomic_write(
                self._manifest(), json.dumps({"kind": self.kind, "files": []}, indent=1) + "\n"
            )
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._release()


#: Signals that stop a run the way Ctrl-C does.
STOP_SIGNALS = tuple(
    getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n)
)


class _StopRequest:
    """The stop signal received while :func:`signals_interrupt` is active."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.raised = False


_STOP = _StopRequest()


def check_stop() -> None:
    """Raise :class:`~crane_cosim.master.errors.RunInterrupted` if a stop signal has arrived.

    A run loop calls this between steps: the signal handler itself only
    records the signal, because raising inside an FMU's own code (a
    pythonfmu FMU runs Python in this process) would make it fail with
    ``fmi2Fatal`` instead of stopping the run cleanly.
    """
    if _STOP.signum is not None and not _STOP.raised:
        _STOP.raised = True
        raise RunInterrupted(_STOP.signum)


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """While inside, SIGINT, SIGTERM and SIGHUP stop a run the way Ctrl-C does.

    The first signal is recorded and raised as
    :class:`~crane_cosim.master.errors.RunInterrupted` by the next :func:`check_stop`
    (or when the block ends); a second one raises at once (a run stuck in a
    long FMU call); later ones are ignored, so that the clean-up (finishing
    observers, freeing FMUs, removing temporary folders, writing the summary)
    is not cut short. Outside the main thread this does nothing (Python
    delivers signals to the main thread only).
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = (_STOP.signum, _STOP.raised)
    _STOP.signum, _STOP.raised = None, False

    def handler(signum: int, frame: object) -> None:
        if _STOP.signum is None:
            _STOP.signum = signum
        elif not _STOP.raised:
            _STOP.raised = True
            raise RunInterrupted(_STOP.signum)

    old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
        check_stop()  # a signal that came while no loop was checking
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _STOP.signum, _STOP.raised = saved
