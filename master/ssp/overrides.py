"""Overrides of a loaded system: stop time, base step, algorithm and swapped FMUs.

The values come from the command line (``--stop-time``, ``--step``,
``--algorithm``, ``--swap``) or from a caller's keywords; messages name the
option so that a user sees what to change.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import ConfigError, ValidationError
from ..system import SystemSpec
from .timing import ALGORITHMS, timing_problems
from .validate import validate_system

__all__ = ["apply_overrides", "parse_swaps"]


def apply_overrides(
    spec: SystemSpec,
    *,
    stop_time: float | None = None,
    base_step: float | None = None,
    algorithm: str | None = None,
    swaps: Mapping[str, str | os.PathLike[str]] | Iterable[str] | None = None,
    parameter_units: Mapping[tuple[str, str], str] | None = None,
) -> SystemSpec:
    """Return a copy of ``spec`` with command-line overrides applied.

    Parameters
    ----------
    spec : SystemSpec
    stop_time : float, optional
        New stop time [s] (``--stop-time``).
    base_step : float, optional
        New base step [s] (``--step``); component steps are kept.
    algorithm : {"jacobi", "gauss-seidel"}, optional
        New orchestration algorithm (``--algorithm``).
    swaps : mapping or iterable of str, optional
        ``{instance: fmu_path}`` or ``["INSTANCE=FILE.fmu", ...]`` (``--swap``):
        replace the FMU of a component. The new FMU is checked at once against the connections
        and parameters of that component.
    parameter_units : mapping, optional
        SSV units, passed on to the swap check.

    Returns
    -------
    SystemSpec

    Raises
    ------
    ConfigError
        A value is invalid (non-finite, <= 0, unknown algorithm or instance)
        or the resulting timing is inconsistent (steps not multiples, stop
        before start).
    ValidationError
        A swapped FMU does not fit; the message gives the first reason, and
        ``problems`` all of them.
    """
    changes: dict[str, Any] = {}
    if stop_time is not None:
        st = _finite("--stop-time", stop_time)
        changes["stop_time"] = st
    if base_step is not None:
        h = _finite("--step", base_step)
        if h <= 0:
            raise ConfigError(f"--step {base_step!r}: base step must be > 0 s")
        changes["base_step"] = h
    if algorithm is not None:
        if algorithm not in ALGORITHMS:
            raise ConfigError(f"--algorithm {algorithm!r}: must be one of {', '.join(ALGORITHMS)}")
        changes["algorithm"] = algorithm
    swapped: list[str] = []
    swap_map = parse_swaps(swaps)
    if swap_map:
        names = {c.name for c in spec.components}
        comps = list(spec.components)
        for inst, fmu in swap_map.items():
            if inst not in names:
                raise ConfigError(
                    f"--swap {inst}={fmu}: no component named {inst!r} "
                    f"(known: {', '.join(sorted(names))})"
                )
            path = Path(fmu).absolute()
            if not path.is_file():
                raise ConfigError(f"--swap {inst}={fmu}: file not found")
            comps = [replace(c, fmu=path) if c.name == inst else c for c in comps]
            swapped.append(inst)
        changes["components"] = tuple(comps)
    new = replace(spec, **changes)
    timing = timing_problems(new)
    if timing and changes.keys() & {"stop_time", "base_step", "algorithm"}:
        given = ", ".join(
            f"{opt} {changes[key]!r}" if key != "algorithm" else f"{opt} {changes[key]}"
            for key, opt in (
                ("stop_time", "--stop-time"),
                ("base_step", "--step"),
                ("algorithm", "--algorithm"),
            )
            if key in changes
        )
        raise ConfigError(
            f"after {given}: {timing[0]}"
            + (f" (+{len(timing) - 1} more)" if len(timing) > 1 else ""),
            timing,
        )
    if swapped:
        problems = validate_system(new, parameter_units=parameter_units, components=swapped)
        if problems:
            inst = swapped[0] if len(swapped) == 1 else ",".join(swapped)
            err = ValidationError(problems, new.source)
            err.message = f"--swap {inst} refused: {problems[0]}" + (
                f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
            )
            err.args = (err.message,)
            raise err
    return new


def parse_swaps(
    items: Mapping[str, str | os.PathLike[str]] | Iterable[str] | None,
) -> dict[str, Path]:
    """Turn ``--swap INSTANCE=FILE.fmu`` strings (or a mapping) into ``{instance: Path}``.

    Raises
    ------
    ConfigError
        An item is not ``INSTANCE=FILE`` or an instance is given twice.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        return {str(k): Path(v) for k, v in items.items()}
    out: dict[str, Path] = {}
    for item in items:
        inst, sep, file = str(item).partition("=")
        if not sep or not inst.strip() or not file.strip():
            raise ConfigError(f"--swap {item!r}: expected INSTANCE=FILE.fmu")
        if inst.strip() in out:
            raise ConfigError(f"--swap {item!r}: instance {inst.strip()!r} swapped twice")
        out[inst.strip()] = Path(file.strip())
    return out


def _finite(opt: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{opt} {value!r}: not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{opt} {value!r}: must be finite")
    return v


# --------------------------------------------------------------------------- writer
