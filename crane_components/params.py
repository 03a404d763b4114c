"""The one parameter set shared by the plant and the controller's design model.

The defaults are the parameterisation that reproduces the LQR gains printed in
§4.4 of the paper from the printed Q and R (15 of the 16 printed values to the
4 printed decimals; the 16th is a misprint). It differs from the printed
Table 1 in the motor time constant (0.1 s, not 0.01 s), in where the motor gain
enters (K_d multiplies both rows of B) and in g (9.8 m/s²). The evidence is in
``docs/model.md``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from ._checks import finite, nonnegative, positive

__all__ = ["DEFAULT_PARAMETERS", "CraneParameters"]


@dataclass(frozen=True)
class CraneParameters:
    """Physical parameters of the overhead crane (SI units).

    Parameters
    ----------
    K_x, K_y : float
        Motor (velocity-servo) gains of girder X and cart Y [m/(s·V)].
    T_x, T_y : float
        Motor time constants of X and Y [s].
    K_z : float
        Hoist velocity-servo gain [m/(s·V)] (not in the paper; our choice).
    T_z : float
        Hoist time constant [s] (not in the paper; our choice).
    D_x, D_y : float
        Swing friction of alpha and beta [kg·m²/s]; enters as ``D/(m L²)``.
    L0 : float
        Initial rope length, suspension point to the load's centre of mass [m].
    L_min : float
        Shortest rope length the hoist can reach [m].
    g : float
        Gravitational acceleration [m/s²].
    m : float
        Load mass [kg].
    load_radius, load_height : float
        Load column radius and height [m] (paper §5.1: 50 mm, 30 mm).
    x0, y0, z0 : float
        Initial load position [m]: centre of the load's bottom face, world frame
        with z up from the floor (paper start S(50, 100, 0) mm).
    """

    K_x: float = 0.2242
    K_y: float = 0.1118
    T_x: float = 0.1
    T_y: float = 0.1
    K_z: float = 0.1
    T_z: float = 0.1
    D_x: float = 1e-7
    D_y: float = 1e-7
    L0: float = 0.65
    L_min: float = 0.1
    g: float = 9.8
    m: float = 1.0
    load_radius: float = 0.05
    load_height: float = 0.03
    x0: float = 0.05
    y0: float = 0.10
    z0: float = 0.0

    def __post_init__(self) -> None:
        for name in ("K_x", "K_y", "K_z", "T_x", "T_y", "T_z", "L0", "L_min", "g", "m"):
            positive(name, getattr(self, name))
        for name in ("D_x", "D_y", "load_radius", "load_height"):
            nonnegative(name, getattr(self, name))
        for name in ("x0", "y0", "z0"):
            finite(name, getattr(self, name))
        if self.L_min >= self.L0:
            from .errors import ParameterError

            raise ParameterError("L_min", self.L_min, f"must be < L0 = {self.L0}")

    def axis(self, axis: str) -> tuple[float, float, float]:
        """Return ``(K, T, D)`` of one horizontal axis.

        Parameters
        ----------
        axis : {"x", "y"}
            The axis: ``"x"`` (girder, swing alpha) or ``"y"`` (cart, swing beta).

        Returns
        -------
        tuple of float
            Motor gain [m/(s·V)], time constant [s], swing friction [kg·m²/s].
        """
        if axis == "x":
            return self.K_x, self.T_x, self.D_x
        if axis == "y":
            return self.K_y, self.T_y, self.D_y
        from .errors import ParameterError

        raise ParameterError("axis", axis, "must be 'x' or 'y'")

    @property
    def suspension_height(self) -> float:
        """Height of the rope's suspension point above the floor [m] (constant)."""
        return self.z0 + 0.5 * self.load_height + self.L0

    def replace(self, **changes: float) -> CraneParameters:
        """Return a copy with some parameters changed (validated again)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Return the parameters as a plain ``{name: value}`` dict."""
        return asdict(self)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Names of all parameters, in declaration order."""
        return tuple(f.name for f in fields(cls))


DEFAULT_PARAMETERS = CraneParameters()
