"""Exceptions raised by the co-simulation master.

Every message is one line. Classes subclass the fitting builtin so that callers
may catch ``ValueError`` / ``RuntimeError`` as well as :class:`MasterError`.

- :class:`SystemFileError`: an SSP / SSD / SSV file is missing or malformed.
- :class:`ValidationError`: a system read fine but is inconsistent; carries the
  full list of problems (each one line naming file, component and variable).
- :class:`FmuError`: an FMU call failed during a run.
- :class:`ConfigError`: bad run configuration (step sizes, stop before start, ...).
- :class:`NonFiniteError`, :class:`StepTimeoutError`, :class:`SlaveCrashError`:
  the kinds of :class:`FmuError` that the run guards detect (a NaN or infinite
  output, a step over its wall-time limit, a host process that died).

Exit codes of the command line (:data:`EXIT_CODES`): 0 success, 1 a run that
started and was stopped by a fault (its results are kept), 2 bad input or
configuration (nothing ran), 3 a run that completed without success by its
application's verdict (for the crane: stuck, time limit, collision or out of
bounds; ``summary.json`` says which),
130 interrupted; ``validate`` exits with the number of problems. Every message
is catalogued in ``docs/errors.md``.
"""

from __future__ import annotations

import errno
import signal
from collections.abc import Iterable
from pathlib import Path

from .numbers import plain_text

__all__ = [
    "EXIT_CODES",
    "EXIT_FAULT",
    "EXIT_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_NO_SUCCESS",
    "EXIT_OK",
    "ConfigError",
    "FmuError",
    "MasterError",
    "NonFiniteError",
    "OutputError",
    "RunInterrupted",
    "SlaveCrashError",
    "StepTimeoutError",
    "SystemFileError",
    "ValidationError",
]

#: Exit code of a command that succeeded.
EXIT_OK = 0
#: A run started and was stopped by a fault; results.csv and summary.json are written.
EXIT_FAULT = 1
#: Bad input or configuration: nothing was run.
EXIT_INPUT = 2
#: A run completed, but the application's verdict is not success (the crane:
#: stuck, time limit, collision or out of bounds; ``summary.json``: ``outcome``).
EXIT_NO_SUCCESS = 3
#: Interrupted by the user (Ctrl-C).
EXIT_INTERRUPTED = 130
#: Exit codes by name (see ``docs/errors.md``).
EXIT_CODES: dict[str, int] = {
    "ok": EXIT_OK,
    "fault": EXIT_FAULT,
    "input": EXIT_INPUT,
    "no_success": EXIT_NO_SUCCESS,
    "interrupted": EXIT_INTERRUPTED,
}


def _one_line(text: str) -> str:
    """Collapse ``text`` onto one line (newlines and runs of blanks -> one space).

    Numpy scalar reprs (``np.float64(0.5)``) are printed as plain numbers.
    """
    return plain_text(" ".join(str(text).split()))


class MasterError(Exception):
    """Base class of every error raised by :mod:`master`.

    Parameters
    ----------
    message : str
        One-line description (newlines are collapsed).
    problems : iterable of str, optional
        Individual one-line problems behind this error (default: none).
    """

    def __init__(self, message: str, problems: Iterable[str] = ()) -> None:
        self.problems: list[str] = [_one_line(p) for p in problems]
        self.message = _one_line(message)
        super().__init__(self.message)


class SystemFileError(MasterError, ValueError):
    """An SSP archive, SSD or SSV file is missing, unsafe or malformed.

    Parameters
    ----------
    file : str or Path
        The offending file (named first in the message).
    reason : str
        What is wrong with it.
    """

    def __init__(self, file: str | Path, reason: str) -> None:
        self.file = str(file)
        self.reason = _one_line(reason)
        super().__init__(f"{self.file}: {self.reason}", [f"{self.file}: {self.reason}"])


class ValidationError(MasterError, ValueError):
    """A system is inconsistent; ``problems`` lists every problem found.

    Parameters
    ----------
    problems : iterable of str
        One line per problem, each naming file, component and variable.
    source : str or Path, optional
        The system file, used in the summary message.
    """

    def __init__(self, problems: Iterable[str], source: str | Path | None = None) -> None:
        plist = list(problems)
        where = f"{source}: " if source is not None else ""
        n = len(plist)
        first = _one_line(plist[0]) if plist else "no details"
        more = f" (+{n - 1} more)" if n > 1 else ""
        super().__init__(f"{where}{n} problem(s): {first}{more}", plist)


class FmuError(MasterError, RuntimeError):
    """An FMU call failed (non-OK FMI status or exception in the FMU).

    Parameters
    ----------
    component : str
        Instance name of the FMU.
    time : float
        Simulation time of the failing call [s].
    status : str
        FMI status name, e.g. ``"fmi2Error"`` / ``"fmi2Discard"`` / ``"fmi2Fatal"``.
    log : str, optional
        The FMU's last log message(s), if any.
    call : str, optional
        The FMI function that failed, e.g. ``"fmi2DoStep"``.
    """

    def __init__(
        self,
        component: str,
        time: float,
        status: str,
        log: str = "",
        call: str = "",
    ) -> None:
        self._record(component, time, status, log, call)
        what = f"{call} " if call else ""
        tail = f": {self.log}" if self.log else ""
        super().__init__(f"{self._where()}: {what}returned {self.status}{tail}")

    def _record(self, component: str, time: float, status: str, log: str, call: str) -> None:
        """Set the fields that every kind of FmuError has."""
        self.component = component
        self.time = float(time)
        self.status = str(status)
        self.log = _one_line(log)
        self.call = call

    def _reword(self, what: str, variable: str = "") -> None:
        """The message of the kinds below: ``component 'c' [variable 'v'] at t=... s: WHAT``.

        Followed by ``; FMU log: LOG`` when there is a log.
        """
        tail = f"; FMU log: {self.log}" if self.log else ""
        MasterError.__init__(self, f"{self._where(variable)}: {what}{tail}")

    def _where(self, variable: str = "") -> str:
        var = f" variable {variable!r}" if variable else ""
        return f"component {self.component!r}{var} at t={self.time:.9g} s"


class ConfigError(MasterError, ValueError):
    """Bad run configuration: step sizes, stop before start, unknown algorithm, ...

    Parameters
    ----------
    message : str
        One-line description naming the offending setting.
    problems : iterable of str, optional
        Individual problems, if several.
    """


class NonFiniteError(FmuError):
    """An FMU reported a NaN or infinite output value.

    Parameters
    ----------
    component, time, log
        As for :class:`FmuError`; ``time`` is when the value was read [s].
    variable : str
        The (first) non-finite output.
    value : float
        The value read (nan, inf or -inf).
    """

    def __init__(
        self, component: str, variable: str, time: float, value: float, log: str = ""
    ) -> None:
        self._record(component, time, "non-finite output", log, "fmi2GetReal")
        self.variable = variable
        self.value = float(value)
        self._reword(f"non-finite output {self.value!r}", variable)


class StepTimeoutError(FmuError):
    """A call of an isolated FMU took longer than its wall-time limit; its process was killed.

    Parameters
    ----------
    component, time, call, log
        As for :class:`FmuError`; ``time`` is the start of the call [s].
    limit : float
        The wall-time limit [s].
    """

    def __init__(self, component: str, time: float, limit: float, call: str, log: str = "") -> None:
        self._record(component, time, "timeout", log, call)
        self.limit = float(limit)
        self._reword(
            f"{call} took longer than {self.limit:g} s (wall time); its process was killed"
        )


class SlaveCrashError(FmuError):
    """The process hosting an isolated FMU died during a call.

    Parameters
    ----------
    component, time, call
        As for :class:`FmuError`; ``time`` is the start of the call [s].
    how : str
        How the process ended, e.g. ``"killed by signal SIGSEGV"``.
    log : str, optional
        The FMU's recent log messages and the last line the process wrote.
    """

    def __init__(self, component: str, time: float, call: str, how: str, log: str = "") -> None:
        self._record(component, time, "crashed", log, call)
        self.how = _one_line(how)
        self._reword(f"the FMU's process crashed in {call} ({self.how})")


class OutputError(MasterError):
    """Writing a result file failed: disk full, no permission, read-only file system.

    A fault of the environment, not bad input: the command line exits with
    :data:`EXIT_FAULT`. What was written before stays on disk.

    Parameters
    ----------
    path : str or Path
        The file (or folder) being written.
    exc : OSError
        The operating system's error.
    """

    def __init__(self, path: str | Path, exc: OSError) -> None:
        self.path = str(path)
        self.errno = exc.errno
        self.strerror = exc.strerror or str(exc)
        code = errno.errorcode.get(exc.errno or -1)
        tail = f" ({code})" if code else ""
        super().__init__(f"{self.path}: I/O error while writing results: {self.strerror}{tail}")


class RunInterrupted(KeyboardInterrupt):
    """A run was stopped by a signal (SIGINT, SIGTERM or SIGHUP).

    A :class:`KeyboardInterrupt`, so that code handling Ctrl-C handles all of
    them. The command line exits with ``128 + signum`` (130 for SIGINT).

    Parameters
    ----------
    signum : int
        The signal number.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        try:
            self.signal = signal.Signals(self.signum).name
        except ValueError:
            self.signal = f"signal {self.signum}"
        super().__init__(self.signal)
