"""Fan phases of the route mode (``RouteConfig.fan_phases_deg``): cones that graze a tall edge.

A 15 degree cone whose axis points at a cell beside a tall wall's face also
contains the wall's top edge and echoes from it first: the cell stays unknown.
Turned by about half the sensor spacing, a cone's boundary passes between
the edge and the cell, and the cell is seen free (the geometry the phases
rely on, checked with the sensor model and the recognizer); the planner
cycles its fan bearing through the phases only while it looks at unknown
cells.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.planner import PlanStatus, PlanStep
from crane_cosim.crane_components.route_policy import RouteConfig, RoutePlanner
from crane_cosim.crane_components.uss import UltrasonicArray

#: a tall wall; the cells beside its +x face are the band
WALL = Box(0.50, 0.54, 0.0, 0.40, 0.34)
#: the trolley, looking back along the wall's face [m]
SENSOR = (0.60, 0.47)
#: what the load needs at its travel height: free below 0.31 m - margin [m]
CRUISE_FREE = 0.31 - RouteConfig().margin()


def _bound_after_one_reading(cell: tuple[float, float], phase_deg: float) -> float:
    """Guard-map bound at ``cell`` after one reading aimed at it, turned by ``phase_deg``."""
    rec = OccupancyRecognizer()
    arr = UltrasonicArray([WALL], config=rec.config)
    h = math.atan2(cell[1] - SENSOR[1], cell[0] - SENSOR[0]) + math.radians(phase_deg)
    rec.update(arr.measure(*SENSOR, h), *SENSOR, h)
    return float(rec.bound()[int(cell[0] / rec.fine), int(cell[1] / rec.fine)])


@pytest.mark.parametrize("gap", [0.02, 0.03, 0.04])
def test_a_cone_aimed_at_a_cell_beside_a_tall_face_does_not_see_it(gap: float) -> None:
    cell = (WALL.x_max + gap, 0.20)
    assert _bound_after_one_reading(cell, 0.0) > CRUISE_FREE


@pytest.mark.parametrize("gap", [0.02, 0.03, 0.04])
def test_a_cone_turned_by_half_the_spacing_sees_it(gap: float) -> None:
    cell = (WALL.x_max + gap, 0.20)
    seen = [ph for ph in (-10.0, 10.0) if _bound_after_one_reading(cell, ph) <= CRUISE_FREE]
    assert seen, "neither half-spacing phase saw the cell beside the face"


def _planner(phases: tuple[float, ...]) -> tuple[RoutePlanner, OccupancyRecognizer]:
    rec = OccupancyRecognizer()
    pl = RoutePlanner(
        np.array([1.05, 0.65, 0.32]), config=RouteConfig(fan_phases_deg=phases), fine=rec.fine
    )
    return pl, rec


def test_the_fan_cycles_through_the_phases_while_it_looks_at_unknown_cells() -> None:
    pl, rec = _planner((0.0, 10.0, -10.0))
    P = np.array([0.05, 0.1, 0.0])
    bearings = []
    for k in range(12):
        pl.update(P, 0.0, rec, t=0.05 * k)
        bearings.append(pl.fan_heading(P[0], P[1], 0.0))
    look = pl._look
    assert look is not None and pl._look_unknown  # nothing seen yet: the route is unknown
    base = math.atan2(look[1] - P[1], look[0] - P[0])
    offs = {round(math.degrees(b - base)) for b in bearings}
    assert offs == {0, 10, -10}


def test_phase_zero_only_is_the_plain_aim() -> None:
    pl, rec = _planner((0.0,))
    P = np.array([0.05, 0.1, 0.0])
    for k in range(8):
        pl.update(P, 0.0, rec, t=0.05 * k)
        look = pl._look
        assert look is not None
        assert pl.fan_heading(P[0], P[1], 0.0) == pytest.approx(
            math.atan2(look[1] - P[1], look[0] - P[0])
        )


@pytest.mark.parametrize("bad", [(), (0.0, math.nan), [0.0, 10.0], ("a",)])
def test_bad_phases_name_the_field(bad: object) -> None:
    with pytest.raises(ParameterError, match="fan_phases_deg"):
        RouteConfig(fan_phases_deg=bad)  # type: ignore[arg-type]


# ---------------------------------------------------------------- held_step_min


def _on_the_way_to_a_viewpoint(
    held_step_min: float,
    step: float,
    why: str = "step along the route",
    tick: int = 1,
    been: float = 0.0,
) -> tuple[RoutePlanner, np.ndarray, np.ndarray]:
    """A planner whose load is on the way to a viewpoint 0.08 m away (within the
    hand-over distance), offered a way on of ``step`` m along the route; the plan after one period
    (``tick`` 1: a hand-over re-plan; a multiple of ``LOOK_EVERY``: the periodic one).
    ``been``: how far along the route beyond P the load has already been [m]."""
    rec = OccupancyRecognizer()
    pl = RoutePlanner(
        np.array([1.05, 0.65, 0.32]),
        config=RouteConfig(held_step_min=held_step_min),
        fine=rec.fine,
    )
    P = np.array([0.30, 0.30, 0.31])
    for k in range(3):  # a route, and a plan to hold on
        pl.update(P, 0.0, rec, t=0.05 * k)
    view = P + np.array([0.0, -0.08, 0.0])
    pl._view, pl._view_heading = view, 0.5
    pl._step = PlanStep(view, PlanStatus.MOVING, 0.08, None, "held: moving to a viewpoint", 0)
    xy = pl.route.xy  # the offer: ``step`` m along the route's first stretch
    u = xy[min(10, len(xy) - 1)] - P[:2]
    offer = P + step * np.append(u / np.hypot(*u), 0.0)
    pl._choose = lambda *a, **k: (offer.copy(), why)  # type: ignore[method-assign]
    pl._tick = tick
    pl._best = pl._advance + been
    out = pl.update(P, 0.05, rec, t=0.2)
    return pl, out.np, view


@pytest.mark.parametrize("tick", [1, 4])
@pytest.mark.parametrize(
    "why", ["step along the route", "backing off to look at the unseen route ahead"]
)
def test_a_short_step_does_not_interrupt_the_way_to_a_viewpoint(why: str, tick: int) -> None:
    pl, np_, view = _on_the_way_to_a_viewpoint(0.05, 0.02, why, tick)
    assert np.allclose(np_, view)
    assert pl._view is not None


def test_without_held_step_min_the_short_step_is_taken() -> None:
    pl, np_, view = _on_the_way_to_a_viewpoint(0.0, 0.02, tick=4)
    assert not np.allclose(np_, view)
    assert pl._view is None


def test_a_step_that_makes_progress_is_taken_on_the_way_to_a_viewpoint() -> None:
    pl, np_, _ = _on_the_way_to_a_viewpoint(0.05, 0.10, tick=4)
    assert np.hypot(np_[0] - 0.30, np_[1] - 0.30) == pytest.approx(0.10)
    assert pl._view is None


def test_a_step_back_to_where_the_load_was_held_does_not_interrupt_the_viewpoint() -> None:
    """The 10 cm step that is taken above is not, when the load has already been
    0.10 m farther along the route (held there; it is on its way back to a
    viewpoint): the step would only lead back (tuning drive pocket 0: held,
    viewpoint, step back, held, every 0.6 s for 30 s)."""
    pl, np_, view = _on_the_way_to_a_viewpoint(0.05, 0.10, tick=4, been=0.10)
    assert np.allclose(np_, view)
    assert pl._view is not None
