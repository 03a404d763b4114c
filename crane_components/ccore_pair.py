"""The 1 ms pair of compiled cores stepped in one C call (see ``docs/native.md``).

:func:`run_pair` makes many ticks of a :class:`~crane_components.ccore.NativeCranePlant`
and a :class:`~crane_components.ccore.NativeAntiSwayController` in one call of
``ccpair_run`` (``native/ccore_api.c``): the same per-tick C calls as stepping the two
cores from Python, without two crossings per tick.
"""

from __future__ import annotations

import ctypes

from .ccore import _INPUT_NAMES, NativeAntiSwayController, NativeCranePlant, _doubles
from .errors import InputError

__all__ = ["run_pair"]


def run_pair(
    plant: NativeCranePlant,
    ctrl: NativeAntiSwayController,
    h: float,
    target: tuple[float, float, float],
    u: tuple[float, float, float],
    n: int,
) -> tuple[float, float, float]:
    """``n`` ticks of the native plant and controller in one C call.

    Each tick is ``plant.step(h, *u)``, then ``u = ctrl.step(target, meas)`` with
    ``meas`` the plant outputs from before that tick's step (a Jacobi master's
    order): the same C calls as ``n`` rounds of the two methods, so the same numbers.

    Parameters
    ----------
    plant, ctrl : NativeCranePlant, NativeAntiSwayController
        The cores; they advance by ``n`` ticks of ``h`` [s] (finite, > 0).
    h : float
        Step size [s].
    target, u : tuple of float
        The target ``(x, y, z)`` [m] held over the ticks; the voltages
        ``(u_x, u_y, u_z)`` [V] of the first tick's plant step.
    n : int
        Number of ticks, >= 0.

    Returns
    -------
    tuple of float
        The controller's voltages ``(u_x, u_y, u_z)`` [V] after the last tick.

    Raises
    ------
    ParameterError, InputError
        As ``plant.step`` / ``ctrl.step`` at the tick that fails (the ticks before
        it are made).
    """
    if n > 0 and h != plant._h_coef:  # the first tick in Python: checks h, sets coefficients
        before = plant.outputs()
        plant.step(h, *u)
        u = ctrl.step(target, before)
        n -= 1
    if n <= 0:
        return u
    buf = ctrl._pair_in
    buf[0], buf[1], buf[2] = target
    uv, why = _doubles(u), ctypes.c_int()
    done = plant._lib.ccpair_run(plant._addr, ctrl._addr, h, buf, uv, n, ctypes.byref(why))
    code = why.value
    plant._advance_clock(h, done + (code >= 16))
    ctrl._ticks += done
    if code >= 16:
        raise InputError(_INPUT_NAMES[code - 17], buf[code - 17], "must be finite")
    if code:
        plant.step(h, uv[0], uv[1], uv[2])  # raises the plant's error for that tick
    return uv[0], uv[1], uv[2]
