"""The pythonfmu (FMI 2.0) names the adapters use, provided on top of pythonfmu3 (FMI 3.0).

Only the FMI 3.0 FMUs bundle this module (``crane_cosim.fmus.build3``): there, every
``from pythonfmu... import`` of the bundled ``_slave.py`` is rewritten to import
from here, so that the SAME adapter classes, variable declarations and cores
run under pythonfmu3's native wrapper. What differs between the two runtimes is
mapped here, once:

* the base class: :class:`Fmi2Slave` is a :class:`pythonfmu3.Fmi3Slave` whose
  ``get_float64`` / ``set_float64`` / ``get_int32`` / ``set_int32`` (what the
  FMI 3.0 wrapper calls) forward to the adapters' ``get_real`` / ``set_real`` /
  ``get_integer`` / ``set_integer``; ``get_boolean`` / ``set_boolean`` keep
  their names;
* the variable classes: ``Real`` = ``Float64``, ``Integer`` = ``Int32``;
* the enumerations: FMI 3.0's have the same member names and the same numbers
  for every member the adapters use (``Fmi2Status.ok`` .. ``fatal`` = 0 .. 4).

Time and initialisation are handed over as with FMI 2.0: pythonfmu3 calls
``do_step(current_time, step_size)`` and ``enter/exit_initialization_mode()``
exactly like pythonfmu; the start time given to ``fmi3EnterInitializationMode``
is not passed to Python (the adapters do not use it). A ``do_step`` returning
False is ``fmi3Discard``; an exception would be ``fmi3Fatal`` (the adapters
raise none).
"""

from __future__ import annotations

from typing import Any

from pythonfmu3 import Fmi3Slave
from pythonfmu3.enums import Fmi3Causality as Fmi2Causality
from pythonfmu3.enums import Fmi3Initial as Fmi2Initial
from pythonfmu3.enums import Fmi3Status as Fmi2Status
from pythonfmu3.enums import Fmi3Variability as Fmi2Variability
from pythonfmu3.variables import Boolean, String
from pythonfmu3.variables import Float64 as Real
from pythonfmu3.variables import Int32 as Integer

__all__ = [
    "TIME_VR",
    "Boolean",
    "Fmi2Causality",
    "Fmi2Initial",
    "Fmi2Slave",
    "Fmi2Status",
    "Fmi2Variability",
    "Fmi3Entry",
    "Integer",
    "Real",
    "String",
]


#: Value reference of the independent variable ``time`` (FMI 3.0 requires one); unused
#: by every declaration (checked by the build).
TIME_VR = 1_000_000


class Fmi3Entry:
    """Mixin of the generated FMI 3.0 entry class: the independent variable ``time``.

    ``time`` reads the end of the last completed step (0.0 before the first one:
    pythonfmu3 does not hand the start time to Python).
    """

    _time = 0.0

    def do_step(self, current_time: float, step_size: float) -> bool:
        ok = super().do_step(current_time, step_size)
        if ok:
            self._time = current_time + step_size
        return ok

    def get_float64(self, vrs: list[int]) -> list[float]:
        if TIME_VR not in vrs:
            return self.get_real(vrs)
        others = [vr for vr in vrs if vr != TIME_VR]
        values = iter(self.get_real(others) if others else [])
        return [self._time if vr == TIME_VR else next(values) for vr in vrs]


class Fmi2Slave(Fmi3Slave):
    """pythonfmu3's slave under the FMI 2.0 method names the adapters implement."""

    def get_float64(self, vrs: list[int]) -> list[float]:
        return self.get_real(vrs)

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        self.set_real(vrs, values)

    def get_int32(self, vrs: list[int]) -> list[int]:
        return self.get_integer(vrs)

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        self.set_integer(vrs, values)

    def setup_experiment(self, *args: Any) -> None:
        """pythonfmu3 calls it with the start time only (FMI 2.0: start, stop, tolerance)."""
