"""Small argument checks shared by the cores (each names the parameter)."""

from __future__ import annotations

import math

from .errors import InputError, ParameterError


def finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if not finite."""
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be finite")
    return v


def positive(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` unless finite and > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise ParameterError(name, value, "must be > 0")
    return v


def nonnegative(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` unless finite and >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise ParameterError(name, value, "must be >= 0")
    return v


def finite_input(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`InputError` if NaN or infinite."""
    v = float(value)
    if not math.isfinite(v):
        raise InputError(name, value, "must be finite")
    return v
