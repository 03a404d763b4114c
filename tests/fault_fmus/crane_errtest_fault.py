"""Fault-injection FMU for tests/test_faults.py and tests/test_errors.py (built with pythonfmu).

Outputs: ``t_out`` = the time at the end of the last step [s], ``y`` = the
input ``u`` (direct feedthrough). From the first step that starts at or after
``fault_time`` [s] the step misbehaves as ``fault`` says:

0 none, 1 return False (fmi2Discard), 2 raise (fmi2Fatal), 3 y = NaN,
4 y = +inf, 5 hang ``hang_s`` [s] of wall time, 6 ``os.abort()``,
7 segmentation fault (read address 0), 8 ``os._exit(3)``.

Every fault logs ``fault <n> at t=<t>`` first (fmi2Error category).
"""

import ctypes
import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class crane_errtest_fault(Fmi2Slave):
    author = "crane-cosim tests"
    description = "fault injection: discard, fatal, NaN, inf, hang, abort, segfault, exit"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.t_out = 0.0
        self.fault = 0
        self.fault_time = 0.0
        self.hang_s = 30.0
        fixed = Fmi2Variability.fixed
        par = Fmi2Causality.parameter
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("t_out", causality=Fmi2Causality.output))
        self.register_variable(Integer("fault", causality=par, variability=fixed))
        self.register_variable(Real("fault_time", causality=par, variability=fixed))
        self.register_variable(Real("hang_s", causality=par, variability=fixed))

    def do_step(self, current_time, step_size):
        self.t_out = current_time + step_size
        self.y = self.u
        if self.fault and current_time >= self.fault_time - 1e-9:
            self.log(f"fault {self.fault} at t={current_time:.6g}", Fmi2Status.error)
            mode = self.fault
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
