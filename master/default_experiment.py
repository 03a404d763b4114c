"""Steps and stop time of a system that does not state them: the FMUs' ``DefaultExperiment``.

An SSD without our ``org.crane-cosim`` or the OSP annotation has no base step
(SSP 1.0's ``ssd:DefaultExperiment`` holds only ``startTime`` and
``stopTime``). Every FMU, though, may state a ``DefaultExperiment``
``stepSize`` and ``stopTime`` in its ``modelDescription.xml``. The rule
(``docs/master.md``, "Where the steps come from"):

1. ``--step`` (``base_step=`` of :func:`crane_cosim.master.ssp.open_system`) sets the base
   step; components without a step annotation step at it.
2. Otherwise the SSD annotation (ours or OSP's) gives the base step and the
   component steps.
3. Otherwise the FMUs' ``DefaultExperiment`` ``stepSize`` values: each
   component without a step annotation steps at its own FMU's step (one that
   states none at the base step), and the base step is the greatest common
   divisor of those steps on the exact decimal grid. Steps whose divisor would
   make one of them more than :data:`MAX_DEFAULT_RATIO` base steps long are
   *not commensurable* and refused, naming the components and their steps.
   No FMU stating a step is refused too (use ``--step``).

The stop time: the SSD's ``DefaultExperiment`` ``stopTime`` or ``--stop-time``;
otherwise the largest ``stopTime`` the FMUs state (every FMU's default run is
then covered).

Times are in seconds [s].
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import replace
from fractions import Fraction
from math import gcd
from pathlib import Path
from typing import Any

from .system import SystemSpec

__all__ = ["MAX_DEFAULT_RATIO", "fmu_default_experiment", "resolve_default_experiment"]

#: Largest ratio (component step / base step) the greatest common divisor may give.
MAX_DEFAULT_RATIO = 1000


def fmu_default_experiment(fmu: Path) -> tuple[float | None, float | None]:
    """``(stepSize, stopTime)`` of an FMU's ``DefaultExperiment`` [s], None where not stated.

    Never raises: an FMU that cannot be read states nothing (its problems are
    reported by :func:`crane_cosim.master.ssp.validate_system`).
    """
    try:
        if not zipfile.is_zipfile(fmu):
            return None, None
        import fmpy  # local import: only needed when the SSD states no step

        md: Any = fmpy.read_model_description(str(fmu), validate=False)
    except Exception:  # a foreign file: its reading problems are validate_system's
        return None, None
    exp = md.defaultExperiment
    if exp is None:
        return None, None
    return _positive(exp.stepSize), _positive(exp.stopTime)


def _positive(raw: Any) -> float | None:
    try:
        v = float(raw)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def _exact(x: float) -> Fraction:
    return Fraction(repr(float(x)))


def _fraction_gcd(values: list[Fraction]) -> Fraction:
    """Greatest common divisor of positive fractions (exact)."""
    out = values[0]
    for v in values[1:]:
        den = out.denominator * v.denominator // gcd(out.denominator, v.denominator)
        out = Fraction(gcd(int(out * den), int(v * den)), den)
    return out


def resolve_default_experiment(
    spec: SystemSpec, *, steps: bool = True
) -> tuple[SystemSpec, list[str]]:
    """Fill a missing base step (and stop time) from the FMUs' ``DefaultExperiment``.

    Parameters
    ----------
    spec : SystemSpec
        A spec as read from the SSD. Its steps are kept if it has a base step.
    steps : bool
        False: fill only a missing stop time (``--step`` gives the base step).

    Returns
    -------
    spec : SystemSpec
        With ``base_step``, the component steps and (if missing) ``stop_time``
        taken from the FMUs; ``spec`` unchanged when they state nothing usable.
    problems : list of str
        One line when the FMUs' steps are not commensurable (naming each
        component and its step); empty otherwise.
    """
    want_steps = steps and math.isnan(spec.base_step)
    if not want_steps and not math.isnan(spec.stop_time):
        return spec, []
    given: dict[str, float] = {}
    stops: list[float] = []
    for c in spec.components:
        step, stop = fmu_default_experiment(c.fmu)
        if stop is not None:
            stops.append(stop)
        if c.step_size is not None:
            given[c.name] = c.step_size
        elif step is not None:
            given[c.name] = step
    changes: dict[str, Any] = {}
    if math.isnan(spec.stop_time) and stops:
        changes["stop_time"] = max(stops)
    if not want_steps or not given:
        return replace(spec, **changes), []
    base = _fraction_gcd([_exact(h) for h in given.values()])
    worst = max(given.values(), key=lambda h: _exact(h) / base)
    if _exact(worst) / base > MAX_DEFAULT_RATIO:
        listed = ", ".join(f"{n} {h!r} s" for n, h in given.items())
        src = spec.source or spec.name
        return replace(spec, **changes), [
            f"{src}: no base step, and the FMUs' DefaultExperiment steps are not "
            f"commensurable ({listed}; their common divisor {float(base)!r} s is more than "
            f"{MAX_DEFAULT_RATIO} times smaller than {worst!r} s): set --step"
        ]
    comps = tuple(
        replace(c, step_size=given[c.name]) if c.name in given else c for c in spec.components
    )
    return replace(spec, base_step=float(base), components=comps, **changes), []
