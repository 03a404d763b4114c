"""The one pythonfmu FMU of the tests: a gain with fault injection (``tests/conftest.py``
builds it once per session as the fixture ``fault_fmu``).

Outputs: ``t_out`` = the time at the end of the last step [s], ``y`` = ``k`` times
the input ``u`` (direct feedthrough; ``k`` a tunable parameter, 1 by default).
From the first step that starts at or after ``fault_time`` [s] the step
misbehaves as ``fault`` says:

0 none, 1 return False (fmi2Discard), 2 raise (fmi2Fatal), 3 y = NaN,
4 y = +inf, 5 hang ``hang_s`` [s] of wall time, 6 ``os.abort()``,
7 segmentation fault (read address 0), 8 ``os._exit(3)``, 9 raise as 2 does,
without logging first.

Every fault but 9 logs ``fault <n> at t=<t>: 100% injected, %s %d stay as
written`` first (fmi2Error category): the ``%`` signs test that a master passes
an FMU's message on as text, never as a format string. pythonfmu reports an
exception's text in its fmi2Fatal message only when nothing was logged in the
step (fault 9); after a logged message it reports "unknown error" (fault 2).
"""

import ctypes
import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

_IN, _OUT, _PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
_FIXED, _TUNABLE = Fmi2Variability.fixed, Fmi2Variability.tunable
#: name, type, causality, variability (None: the default), start value
VARIABLES = (
    ("u", Real, _IN, None, 0.0),
    ("y", Real, _OUT, None, 0.0),
    ("t_out", Real, _OUT, None, 0.0),
    ("k", Real, _PAR, _TUNABLE, 1.0),
    ("fault", Integer, _PAR, _FIXED, 0),
    ("fault_time", Real, _PAR, _FIXED, 0.0),
    ("hang_s", Real, _PAR, _FIXED, 30.0),
)


class crane_errtest_fault(Fmi2Slave):
    author = "crane-cosim tests"
    description = "y = k u; faults: discard, fatal, NaN, inf, hang, abort, segfault, exit"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, kind, causality, variability, start in VARIABLES:
            setattr(self, name, start)
            extra = {} if variability is None else {"variability": variability}
            self.register_variable(kind(name, causality=causality, **extra))

    def do_step(self, current_time, step_size):
        self.t_out = current_time + step_size
        self.y = self.k * self.u
        if self.fault and current_time >= self.fault_time - 1e-9:
            mode = self.fault
            if mode == 9:
                raise RuntimeError(f"injected exception at t={current_time:.6g}")
            self.log(
                f"fault {mode} at t={current_time:.6g}: 100% injected, %s %d stay as written",
                Fmi2Status.error,
            )
            if mode == 1:
                return False
            if mode == 2:
                raise RuntimeError(f"injected exception at t={current_time:.6g}")
            if mode == 3:
                self.y = math.nan
            elif mode == 4:
                self.y = math.inf
            elif mode == 5:
                end = time.monotonic() + self.hang_s
                while time.monotonic() < end:
                    time.sleep(0.01)
            elif mode == 6:
                os.abort()
            elif mode == 7:
                ctypes.string_at(0)
            elif mode == 8:
                os._exit(3)
        return True
