"""The scheduled designs' rope-length tolerance (``axis_control.L_SCHEDULE_TOL``).

With ``schedule_L`` the shaper's impulses, the LQR gains and the reference
model are redesigned only when the rope length moved by more than the
tolerance since the last design; a move beyond it gives exactly the design a
fresh controller makes at the new length.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from crane_cosim.crane_components.axis_control import L_SCHEDULE_TOL
from crane_cosim.crane_components.controller import AntiSwayController, ControllerConfig
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.shapers import zvd_shaper

CFG = ControllerConfig(shaper="zvd", schedule_L=True)
TARGET = (0.3, 0.2, 0.0)


def _meas(L: float) -> SimpleNamespace:
    return SimpleNamespace(
        x_t=0.0, y_t=0.0, vx_t=0.0, vy_t=0.0, alpha=0.0, beta=0.0,
        dalpha=0.0, dbeta=0.0, z_load=0.0, L=L,
    )  # fmt: skip


def _design(ctrl: AntiSwayController) -> tuple[object, ...]:
    """The objects of both axes' current design: impulses, gains, model rows."""
    return tuple(x for a in (ctrl._x, ctrl._y) for x in (a.shaper.impulses, a._gains, a._model))


def _stepped(L: float, ctrl: AntiSwayController | None = None) -> AntiSwayController:
    ctrl = AntiSwayController(config=CFG) if ctrl is None else ctrl
    ctrl.step(TARGET, _meas(L))
    return ctrl


def test_tolerance_is_far_below_a_measurable_frequency_change() -> None:
    # relative change of sqrt(g/L) for dL = tol at the shortest rope
    assert L_SCHEDULE_TOL / (2.0 * P.L_min) < 1e-8


@pytest.mark.parametrize("L", [0.3, 0.6])
def test_design_kept_within_tolerance_and_fresh_beyond(L: float) -> None:
    ctrl = _stepped(L)
    first = _design(ctrl)
    w = math.sqrt(P.g / L)
    assert ctrl._x.shaper.impulses.times == zvd_shaper(w, ctrl._x._zeta).times
    # a creep of 1e-12 m per tick, 100 ticks (1e-10 m < tol): the same objects
    for k in range(1, 101):
        _stepped(L + k * 1e-12, ctrl)
        assert all(a is b for a, b in zip(_design(ctrl), first, strict=True))
    # a move of 1 mm: a new design, equal to a fresh controller's at that length
    _stepped(L + 1e-3, ctrl)
    moved = _design(ctrl)
    assert all(a is not b for a, b in zip(moved, first, strict=True))
    assert moved == _design(_stepped(L + 1e-3))
    assert moved[0] != first[0] and moved[1] != first[1] and moved[2] != first[2]


def test_drift_accumulating_past_the_tolerance_redesigns() -> None:
    L = 0.5
    ctrl = _stepped(L)
    first = _design(ctrl)
    _stepped(L + 0.5 * L_SCHEDULE_TOL, ctrl)
    assert _design(ctrl)[0] is first[0]
    # measured from the last design's length, not the previous tick's
    _stepped(L + 1.5 * L_SCHEDULE_TOL, ctrl)
    assert _design(ctrl)[0] is not first[0]
    assert _design(ctrl) == _design(_stepped(L + 1.5 * L_SCHEDULE_TOL))


def test_reset_redesigns_at_the_next_tick() -> None:
    ctrl = _stepped(0.5)
    first = _design(ctrl)
    ctrl.reset()
    _stepped(0.5, ctrl)
    # new gain and model lists (the impulses of equal arguments may be one memoised object)
    assert _design(ctrl)[1] is not first[1] and _design(ctrl)[2] is not first[2]
    assert _design(ctrl) == first


def test_shared_grid_lookup_equals_each_table() -> None:
    ctrl = AntiSwayController(config=CFG)
    a = ctrl._x
    assert a._same_grid
    for L in (0.1, 0.2345, 0.65, 0.9, 2.0):
        j, d = a._model_table.locate(L)
        assert a._model_table.at(j, d) == a._model_table(L)
        assert a.schedule._table.at(j, d) == a.schedule._table(L)
