"""Plain-Python cores of the autonomous overhead crane (no FMI imports).

Modules
-------
params      the shared physical parameter set
model       the per-axis design model, eq. (12)
plant       the 3-axis crane with swinging load (linear and nonlinear)
geometry    workspace, box obstacles, ray casting
uss         ultrasonic sensor array and height-grid obstacle recognition
planner     on-line 3-D Srinivas planner (feasible circle, next position)
controller  trapezoidal reference, notch filter, LQR: the 2-DOF controller
"""

from .errors import CraneError, InputError, ParameterError
from .params import DEFAULT_PARAMETERS, CraneParameters

__all__ = [
    "DEFAULT_PARAMETERS",
    "CraneError",
    "CraneParameters",
    "InputError",
    "ParameterError",
]
