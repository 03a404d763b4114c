"""Exceptions raised by the crane component cores.

Every exception names the parameter (or variable) that is at fault, so that an
FMU adapter or the master can turn it into a one-line message.
"""

from __future__ import annotations

__all__ = ["CraneError", "InputError", "ParameterError"]


def _plain(value: object) -> object:
    """A numpy scalar as the Python number it holds (messages print ``0.5``, not ``np.float64``)."""
    item = getattr(value, "item", None)
    if callable(item) and getattr(value, "ndim", None) == 0:
        return item()
    return value


class CraneError(Exception):
    """Base class of every error raised by :mod:`crane_components`."""


class _NamedValueError(CraneError, ValueError):
    """A value that is at fault, with the name it goes by and the rule it breaks."""

    kind = "value"  # the word that starts the message

    def __init__(self, name: str, value: object, reason: str) -> None:
        """The error ``"<kind> '<name>' = <value>: <reason>"``.

        Parameters
        ----------
        name : str
            Name of the offending parameter or input, e.g. ``"L0"``, ``"u_x"``.
        value : object
            The rejected value.
        reason : str
            What the value must satisfy, e.g. ``"must be > 0"``, ``"must be finite"``.
        """
        self.name = name
        self.value = value
        self.reason = reason
        super().__init__(f"{self.kind} {name!r} = {_plain(value)!r}: {reason}")


class ParameterError(_NamedValueError):
    """A parameter out of its valid range (e.g. a rope length <= 0): ``(name, value, reason)``."""

    kind = "parameter"


class InputError(_NamedValueError):
    """An input signal is invalid (NaN, infinite, wrong shape): ``(name, value, reason)``."""

    kind = "input"
