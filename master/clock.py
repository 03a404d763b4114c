"""Integer time: the one rule that turns seconds into base ticks and back.

Time is never accumulated as a float. Every time the engine handles is a whole
number of *base ticks*; the decimal values the user wrote (``repr`` of the
floats) are read as exact fractions, so ``0.3 / 0.1`` is exactly 3 ticks and
``0.1 * 3`` (``0.30000000000000004``) is accepted as 3 ticks too (within a
relative tolerance of :data:`TICK_TOLERANCE`). The time of tick ``n`` is
``(S + n B) / D`` in integer arithmetic, a correctly rounded float.

The engine (:mod:`crane_cosim.master.engine`), the SSP checks and the cross-check drivers
all use :class:`Clock`; this module imports nothing else of the master.
"""

from __future__ import annotations

import math
from fractions import Fraction

from crane_cosim.master.errors import ConfigError

__all__ = ["TICK_TOLERANCE", "Clock", "exact"]


#: Relative tolerance when a time or step is converted to a whole number of ticks.
TICK_TOLERANCE = 1e-9


def exact(value: float, what: str = "value") -> Fraction:
    """Read ``value`` as the exact decimal it prints as (``repr``)."""
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{what} = {value!r} must be finite")
    return Fraction(repr(v))


class Clock:
    """Converts between seconds and integer base ticks.

    Parameters
    ----------
    start : float
        Start time [s] (tick 0).
    base_step : float
        Base tick [s], > 0.
    """

    def __init__(self, start: float, base_step: float) -> None:
        base = exact(base_step, "base_step")
        if base <= 0:
            raise ConfigError(f"base_step = {base_step!r} s must be > 0")
        self.start = float(start)
        self.base_step = float(base_step)
        self._start = exact(start, "start_time")
        self._base = base
        den = math.lcm(self._start.denominator, base.denominator)
        self._s = int(self._start * den)
        self._b = int(base * den)
        self._d = den

    def time(self, tick: int) -> float:
        """Time of ``tick`` [s], correctly rounded (integer arithmetic only)."""
        return (self._s + tick * self._b) / self._d

    def duration(self, ticks: int) -> float:
        """Length of ``ticks`` base steps [s], correctly rounded."""
        return ticks * self._b / self._d

    def whole_ticks(self, duration: float, what: str = "duration") -> int | None:
        """``duration`` [s] in base ticks, or None if it is not a whole number of them.

        ``duration`` is read as the exact decimal it prints as; it may miss a
        whole number ``n`` by :data:`TICK_TOLERANCE` ``* max(1, |n|)`` ticks.
        """
        q = exact(duration, what) / self._base
        n = round(q)
        if abs(q - n) > TICK_TOLERANCE * max(1, abs(n)):
            return None
        return int(n)

    def ticks(self, duration: float, what: str) -> int:
        """Whole number of base ticks in ``duration`` [s] (ConfigError if not whole)."""
        n = self.whole_ticks(duration, what)
        if n is None:
            q = exact(duration, what) / self._base
            raise ConfigError(
                f"{what} = {duration!r} s is not a whole number of base steps "
                f"({self.base_step!r} s): {float(q):.12g} ticks"
            )
        return n

    def tick_of(self, t: float, what: str) -> int:
        """Tick of the time ``t`` [s] (ConfigError if ``t`` is not on the tick grid)."""
        q = (exact(t, what) - self._start) / self._base
        n = round(q)
        if abs(q - n) > TICK_TOLERANCE * max(1, abs(n)):
            raise ConfigError(
                f"{what} = {t!r} s is not on the grid of base steps {self.base_step!r} s "
                f"from {self.start!r} s"
            )
        return int(n)
