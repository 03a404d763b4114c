"""Resource bounds of a run, checked before anything runs.

A scenario can be valid and still ask for more than a machine has: a base
step of ``1e-9`` s over a minute is 6e10 ticks, hours of stepping and a
results file of terabytes. :class:`Limits` refuses such a run before the
first step, with one line naming the parameter, its value and the limit:

========================  =======  ==============================================
name                      default  what is counted
========================  =======  ==============================================
``ticks``                 1e8      base ticks from the start to the stop time
``steps``                 4e8      ``fmi2DoStep`` calls of all components together
``result_bytes``          4e9      upper estimate of ``results.csv`` [bytes]
========================  =======  ==============================================

The estimate of the results is ``rows * (columns + 1) * 25`` bytes: a float
prints in at most 24 characters plus its separator. A limit is lifted on
purpose with ``--limit NAME=VALUE`` (``RunOptions(limits=Limits(ticks=1e9))``)
or all of them with ``--no-limits``. The limits are generic: a bound that
depends on what an FMU does with its parameters (e.g. the size of a grid it allocates) is the
FMU's own check (see ``docs/errors.md``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, fields, replace

from .errors import ConfigError
from .numbers import xs_double
from .ssp.timing import _ticks as ticks_of
from .system import SystemSpec

__all__ = ["BYTES_PER_VALUE", "NO_LIMITS", "LimitError", "Limits"]

#: Upper bound of the characters of one value in results.csv (``repr`` of a float and a comma).
BYTES_PER_VALUE = 25


class LimitError(ConfigError):
    """A run would exceed a resource bound of :class:`Limits` (bad input: nothing ran).

    Parameters
    ----------
    name : str
        The bound, e.g. ``"ticks"``.
    value : float
        What the run would take.
    limit : float
        The bound.
    why : str
        What makes the value (the parameters behind it).
    """

    def __init__(self, name: str, value: float, limit: float, why: str) -> None:
        self.name = name
        self.value = value
        self.limit = limit
        super().__init__(
            f"{why}: {_count(value)} {name.replace('_', ' ')} exceed the limit of "
            f"{_count(limit)} (lift it with --limit {name}=N or --no-limits)"
        )


def _count(x: float) -> str:
    return f"{int(x)}" if x < 1e15 else f"{x:.3g}"


@dataclass(frozen=True)
class Limits:
    """Upper bounds of a run (``inf`` switches a bound off).

    Parameters
    ----------
    ticks : float
        Base ticks from the start to the stop time.
    steps : float
        ``do_step`` calls of all components together.
    result_bytes : float
        Estimated size of ``results.csv`` [bytes] (:data:`BYTES_PER_VALUE` per value).
    """

    ticks: float = 1e8
    steps: float = 4e8
    result_bytes: float = 4e9

    @classmethod
    def parse(cls, items: Iterable[str] = (), *, none: bool = False) -> Limits:
        """Limits from ``NAME=VALUE`` strings (``--limit``); ``none``: no limits at all.

        Raises
        ------
        ConfigError
            An unknown name, or a value that is not a number > 0.
        """
        lim = NO_LIMITS if none else cls()
        names = [f.name for f in fields(cls)]
        for item in items:
            name, sep, raw = str(item).partition("=")
            name = name.strip()
            if not sep or name not in names:
                raise ConfigError(
                    f"--limit {item}: expected NAME=VALUE with NAME one of {', '.join(names)}"
                )
            try:
                value = xs_double(raw)
            except ValueError:
                value = math.nan
            if not value > 0:  # also NaN
                raise ConfigError(f"--limit {item}: the value must be a number > 0 (or INF)")
            lim = replace(lim, **{name: value})
        return lim

    def check_spec(self, spec: SystemSpec) -> int:
        """Refuse a (validated) system whose run takes too many ticks or steps.

        Returns
        -------
        int
            The number of base ticks of the run.

        Raises
        ------
        LimitError
        """
        span = spec.stop_time - spec.start_time
        ticks = ticks_of(span, spec.base_step) or 0
        steps = 0
        for c in spec.components:
            k = 1 if c.step_size is None else ticks_of(c.step_size, spec.base_step) or 1
            steps += ticks // k
        why = f"stop time {spec.stop_time!r} s, base step {spec.base_step!r} s"
        if ticks > self.ticks:
            raise LimitError("ticks", ticks, self.ticks, why)
        if steps > self.steps:
            raise LimitError(
                "steps", steps, self.steps, f"{why}, {len(spec.components)} components"
            )
        return ticks

    def check_results(self, rows: int, columns: int, why: str) -> None:
        """Refuse a results file of ``rows`` rows of ``columns`` values plus time (LimitError)."""
        size = rows * (columns + 1) * BYTES_PER_VALUE
        if size > self.result_bytes:
            raise LimitError(
                "result_bytes",
                size,
                self.result_bytes,
                f"{why} ({rows} rows of {columns + 1} columns)",
            )


#: No bound at all (``--no-limits``).
NO_LIMITS = Limits(math.inf, math.inf, math.inf)
