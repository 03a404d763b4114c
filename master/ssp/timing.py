"""Timing checks of a system: experiment, base step, component steps (no FMU needed).

Step sizes become whole numbers of base ticks by the engine clock's rule
(:class:`crane_cosim.master.clock.Clock`): the decimals the user wrote
are read exactly, and a quotient may miss an integer by ``STEP_RTOL`` relative.
:func:`step_factors` also reproduces how libcosim and Ecos turn the written
steps into factors. Times are in seconds [s].
"""

from __future__ import annotations

import math
from fractions import Fraction

from ..clock import Clock
from ..errors import ConfigError
from ..system import (
    ALGORITHMS,  # the one definition
    SystemSpec,
)
from .annotations import ANNOTATION_TYPE, OSP_ANNOTATION_TYPE

__all__ = ["ALGORITHMS", "MAX_TICK_COUNT", "step_factors", "timing_problems"]

#: Largest number of base ticks in a run or a component step (a signed 64-bit count).
MAX_TICK_COUNT = 2**63 - 1


def timing_problems(spec: SystemSpec) -> list[str]:
    """Problems of the experiment and step sizes (no FMU needed).

    Checks: start/stop finite and stop > start; base step finite and > 0; each
    component step finite, > 0 and an integer multiple of the base step
    (relative tolerance ``STEP_RTOL``); the interval a whole number of base
    steps; a known algorithm.

    Returns
    -------
    list of str
        One line per problem, naming the file and component.
    """
    src = spec.source or spec.name
    out: list[str] = []
    if not math.isfinite(spec.start_time):
        out.append(f"{src}: start time {spec.start_time!r} s is not finite")
    if math.isnan(spec.stop_time):
        out.append(f"{src}: no stop time (set DefaultExperiment stopTime or --stop-time)")
    elif not math.isfinite(spec.stop_time):
        out.append(f"{src}: stop time {spec.stop_time!r} s is not finite")
    elif math.isfinite(spec.start_time) and spec.stop_time <= spec.start_time:
        out.append(
            f"{src}: stop time {spec.stop_time!r} s is not after start time {spec.start_time!r} s"
        )
    base = spec.base_step
    base_ok = math.isfinite(base) and base > 0
    if math.isnan(base):
        out.append(
            f"{src}: no base step (set the {ANNOTATION_TYPE} or {OSP_ANNOTATION_TYPE} "
            "annotation, a DefaultExperiment stepSize in the FMUs, or --step)"
        )
    elif not base_ok:
        out.append(f"{src}: base step {base!r} s must be finite and > 0")
    if spec.algorithm not in ALGORITHMS:
        out.append(f"{src}: algorithm {spec.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    if base_ok and math.isfinite(spec.start_time) and math.isfinite(spec.stop_time):
        span = spec.stop_time - spec.start_time
        exact_span = _exact(spec.stop_time) - _exact(spec.start_time)
        too_many = _tick_range(exact_span, base) if exact_span > 0 else ""
        if too_many:
            out.append(
                f"{src}: stop time {spec.stop_time!r} s is {too_many} after the start time "
                f"{spec.start_time!r} s, more than the limit of {MAX_TICK_COUNT} ticks"
            )
        elif span > 0 and _ticks(span, base) is None:
            out.append(f"{src}: interval {span!r} s is not a whole number of base steps {base!r} s")
    for c in spec.components:
        h = c.step_size
        if h is None:
            continue
        where = f"{src}: component {c.name!r}"
        if not (math.isfinite(h) and h > 0):
            out.append(f"{where}: step size {h!r} s must be finite and > 0")
        elif base_ok and _tick_range(h, base):
            out.append(
                f"{where}: step size {h!r} s is {_tick_range(h, base)}, more than the limit "
                f"of {MAX_TICK_COUNT} ticks"
            )
        elif base_ok and _ticks(h, base) is None:
            out.append(
                f"{where}: step size {h!r} s is not an integer multiple of the base step {base!r} s"
            )
    return out


def _exact(x: float) -> Fraction:
    """``x`` as the exact decimal it prints as (``repr``), as the tick arithmetic reads it."""
    return Fraction(repr(float(x)))


def _tick_range(duration: float | Fraction, base: float) -> str:
    """``"<n> base steps of <base> s"`` if ``duration / base`` exceeds
    :data:`MAX_TICK_COUNT` (a signed 64-bit count), else ``""``.

    ``duration`` (> 0) may be an exact Fraction (a span whose float overflows).
    """
    d = duration if isinstance(duration, Fraction) else _exact(duration)
    ratio = d / _exact(base)
    if ratio <= MAX_TICK_COUNT:
        return ""
    digits = str(int(ratio))  # no float: the count may exceed the float range
    return f"{digits[0]}.{digits[1:3]}e+{len(digits) - 1} base steps of {base!r} s"


def _ticks(duration: float, base: float) -> int | None:
    """``duration / base`` as a positive integer, or None if not a whole multiple.

    The engine's own rule (:meth:`crane_cosim.master.clock.Clock.whole_ticks`), so
    that what validates here is what the engine runs.
    """
    if not (math.isfinite(duration) and math.isfinite(base) and base > 0):
        return None
    n = Clock(0.0, base).whole_ticks(duration, "step")
    return n if n is not None and 1 <= n <= MAX_TICK_COUNT else None


def step_factors(spec: SystemSpec) -> dict[str, dict[str, int | None]]:
    """Decimation factor (component step / base step) as each master computes it.

    Reproduces, in the same floating-point arithmetic, how our engine (integer
    ticks, rounding with ``STEP_RTOL``), libcosim (times truncated to integer
    nanoseconds, then integer division) and Ecos 0.7 (``ceil(hint / base)``)
    turn the written step sizes into a factor.

    Returns
    -------
    dict
        ``{component: {"ours": k, "libcosim": k, "ecos": k}}``; None where the
        factor is undefined (no positive finite step).
    """
    out: dict[str, dict[str, int | None]] = {}
    base = spec.base_step
    for c in spec.components:
        h = base if c.step_size is None else c.step_size
        if not (math.isfinite(base) and base > 0 and math.isfinite(h) and h > 0):
            out[c.name] = {"ours": None, "libcosim": None, "ecos": None}
            continue
        ours = 1 if c.step_size is None else _ticks(h, base)
        base_ns = int(base * 1e9)  # std::chrono::duration_cast truncates toward zero
        h_ns = int(h * 1e9)
        if c.step_size is None:
            lib = 1
        elif base_ns <= 0:
            lib = None
        else:
            lib = max(1, h_ns // base_ns) if h_ns % base_ns == 0 else None
        ecos = 1 if c.step_size is None else max(1, math.ceil(h / base))
        out[c.name] = {"ours": ours, "libcosim": lib, "ecos": ecos}
    return out


def _check_compat(spec: SystemSpec) -> None:
    bad = []
    for name, f in step_factors(spec).items():
        if f["ours"] is None:
            continue  # timing_problems reports it at validation
        if f["libcosim"] != f["ours"] or f["ecos"] != f["ours"]:
            bad.append(
                f"component {name!r}: step factor ours={f['ours']} libcosim={f['libcosim']} "
                f"ecos={f['ecos']}"
            )
    if bad:
        raise ConfigError("libcosim/Ecos would run different steps: " + "; ".join(bad), bad)
