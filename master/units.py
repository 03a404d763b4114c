"""Units compared by meaning: SI base-unit exponents, factor and offset (FMI ``UnitDefinitions``).

FMI 2.0 and 3.0 both define a unit by a ``BaseUnit`` element: the exponents of
kg, m, s, A, K, mol, cd and rad, and ``factor`` / ``offset`` such that
``value_in_base_units = factor * value + offset``. Two units mean the same when
these eight exponents, the factor and the offset are equal, whatever their names
(``m/s`` and ``m.s-1`` are the same unit). The functions here read the table
from FMPy's model-description object (``md.unitDefinitions``, the same for both
FMI versions) and never raise on a foreign file.

The master does not convert between units: a connection or a contract variable
whose units differ in factor or offset is refused, never scaled.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["BASE_UNITS", "UnitMeaning", "describe", "unit_difference", "unit_table"]

#: The SI base units of FMI's ``BaseUnit`` element, plus rad, in FMI's order.
BASE_UNITS: tuple[str, ...] = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class UnitMeaning:
    """What a unit means: ``value_in_base_units = factor * value + offset``.

    Parameters
    ----------
    exponents : tuple of int
        Exponents of :data:`BASE_UNITS`, in that order.
    factor : float
        Scale to the base units (1 for SI units; 0.001 for mm).
    offset : float
        Offset to the base units (0 except for units such as degC).
    """

    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_base(cls, base: Mapping[str, Any] | Any) -> UnitMeaning:
        """From a mapping ``{"m": 1, "s": -1, "factor": 1.0}`` or an FMPy ``BaseUnit``."""
        get = base.get if isinstance(base, Mapping) else lambda k, d: getattr(base, k, d)
        exps = tuple(int(get(k, 0) or 0) for k in BASE_UNITS)
        return cls(exps, float(get("factor", 1.0) or 1.0), float(get("offset", 0.0) or 0.0))

    @property
    def dimensionless(self) -> bool:
        """True when every exponent is 0 and factor 1, offset 0."""
        return not any(self.exponents) and self.factor == 1.0 and self.offset == 0.0


def describe(meaning: UnitMeaning) -> str:
    """Compact text of a unit meaning, e.g. ``m.s-1`` or ``m (factor 0.001)``."""
    parts = [
        k if e == 1 else f"{k}{e}" for k, e in zip(BASE_UNITS, meaning.exponents, strict=True) if e
    ]
    text = ".".join(parts) or "1"
    extra = []
    if meaning.factor != 1.0:
        extra.append(f"factor {meaning.factor!r}")
    if meaning.offset != 0.0:
        extra.append(f"offset {meaning.offset!r}")
    return text + (f" ({', '.join(extra)})" if extra else "")


def unit_table(md: Any) -> dict[str, UnitMeaning | None]:
    """``{unit name: meaning}`` of an FMPy model description (None: no ``BaseUnit``)."""
    out: dict[str, UnitMeaning | None] = {}
    for u in getattr(md, "unitDefinitions", None) or []:
        base = getattr(u, "baseUnit", None)
        out[u.name] = None if base is None else UnitMeaning.from_base(base)
    return out


def unit_difference(
    a: str,
    a_units: Mapping[str, UnitMeaning | None],
    b: str,
    b_units: Mapping[str, UnitMeaning | None],
) -> str | None:
    """Why unit ``a`` (defined in ``a_units``) differs from ``b``; None when they are the same.

    The same name counts as the same unit when a side does not define it; a
    unit without a ``BaseUnit`` cannot be compared with a differently named one.

    Returns
    -------
    str or None
        E.g. ``"'mm' is m (factor 0.001), 'm' is m"``; None: the same unit.
    """
    ma, mb = a_units.get(a), b_units.get(b)
    if ma is None or mb is None:
        if a == b:
            return None
        missing = a if ma is None else b
        return f"units {a!r} and {b!r} differ and {missing!r} has no BaseUnit to compare by"
    if ma == mb:
        return None
    return f"{a!r} is {describe(ma)}, {b!r} is {describe(mb)}"
