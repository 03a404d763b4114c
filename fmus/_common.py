"""Declarations shared by several adapters: the crane parameters (plant, controller)."""

from __future__ import annotations

from crane_cosim.crane_components.params import DEFAULT_PARAMETERS

from ._slave import Var

__all__ = ["CRANE_PARAMETERS", "crane_parameter_vars"]

#: CraneParameters field -> (unit, description); order = CraneParameters.names().
CRANE_PARAMETERS: dict[str, tuple[str, str]] = {
    "K_x": ("m/(s.V)", "girder X velocity-servo gain"),
    "K_y": ("m/(s.V)", "cart Y velocity-servo gain"),
    "T_x": ("s", "girder X servo time constant"),
    "T_y": ("s", "cart Y servo time constant"),
    "K_z": ("m/(s.V)", "hoist velocity-servo gain (up > 0)"),
    "T_z": ("s", "hoist servo time constant"),
    "D_x": ("kg.m2/s", "swing friction of alpha"),
    "D_y": ("kg.m2/s", "swing friction of beta"),
    "L0": ("m", "initial rope length, suspension point to load centre of mass"),
    "L_min": ("m", "shortest rope length the hoist reaches"),
    "g": ("m/s2", "gravitational acceleration"),
    "m": ("kg", "load mass"),
    "load_radius": ("m", "load column radius"),
    "load_height": ("m", "load column height"),
    "x0": ("m", "initial load x (centre of its bottom face)"),
    "y0": ("m", "initial load y (centre of its bottom face)"),
    "z0": ("m", "initial load z (bottom face above the floor)"),
}


def crane_parameter_vars(first_vr: int, names: tuple[str, ...] | None = None) -> tuple[Var, ...]:
    """Parameter declarations for CraneParameters fields, value references from ``first_vr``.

    The value reference of a field is ``first_vr`` + its index in
    :data:`CRANE_PARAMETERS` (stable even when ``names`` selects a subset).
    """
    order = list(CRANE_PARAMETERS)
    return tuple(
        Var(
            n,
            first_vr + order.index(n),
            "Real",
            "parameter",
            getattr(DEFAULT_PARAMETERS, n),
            *CRANE_PARAMETERS[n],
        )
        for n in (names or order)
    )
