"""The one progress bar of the project (runs, sweeps, benchmarks), drawn by tqdm.

A bar is drawn on stderr only when stderr is a terminal (never into a log file
or a pipe) and only once the work has taken ``delay`` seconds of wall time, so
short runs print nothing. Every caller uses :func:`progress_bar`, so every bar
looks the same: ``desc: 42%|####      | 25.2/60.0 s [00:03<00:04, 8.1 s/s]``.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm

__all__ = ["progress_bar"]


def progress_bar(
    total: float,
    *,
    unit: str,
    desc: str | None = None,
    initial: float = 0,
    enabled: bool = True,
    delay: float = 1.0,
) -> Any:
    """A tqdm bar on stderr; a disabled (silent) one when stderr is not a terminal.

    Parameters
    ----------
    total : float
        Amount of work, in ``unit`` (simulated seconds, runs).
    unit : str
        Unit shown after the counts and in the rate, e.g. ``" s"`` or ``" runs"``.
    desc : str, optional
        Label in front of the bar.
    initial : float
        Work already done (a resumed sweep).
    enabled : bool
        False: never draw (``--quiet``).
    delay : float
        Wall time [s] before the bar first appears.

    Returns
    -------
    tqdm.tqdm
        Use ``update(n)``, ``set_postfix_str(text)`` and ``close()``.
    """
    return tqdm(
        total=total,
        initial=initial,
        unit=unit,
        desc=desc,
        file=sys.stderr,
        disable=not (enabled and sys.stderr.isatty()),
        delay=delay,
        dynamic_ncols=True,
        leave=True,
    )
