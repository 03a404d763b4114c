"""The C controller's options beyond the paper (``native/controller_ext.c``) against Python.

``AntiSwayControllerNative.fmu`` with the input shapers (ZV, ZVD, EI), the schedule
on the rope length (``schedule_L``, ``L_scale``), ``design_L`` and ``keep_in`` (the
target's box and the hoist's lag feed-forward) is driven tick by tick with the same
targets and measurements as the Python core
(:class:`crane_cosim.crane_components.controller.AntiSwayController`), the
measurements from the Python nonlinear plant under the Python controller, the hoist
moving so that ``L`` changes at most ticks.

What must agree and how closely:

- ``u_z`` always, and ``u_x``, ``u_y`` in feed-forward mode, bit for bit: the
  trapezoids, shaper impulses and history, scheduled notch, keep-in clamp and hoist
  are the same operations in the same order, and none of these outputs depends on a
  design that C computes differently.
- Everything else within 1e-12 relative to ``max(1, |output|)`` (issue 17's bound):
  the LQR gains on the schedule's 16 rope lengths (Newton-Kleinman in C against
  ``control.lqr``, ~1e-13 relative, ``docs/native.md``), the exact ZOH (``cm_expm``
  against ``scipy.linalg.expm``, a few ulp) and the not-a-knot spline (a Thomas
  solve in C against scipy's banded solver) differ in rounding only. A wrong spline
  condition, impulse or tap would differ by 1e-6 or more.

The paper's fixed notch is left out here: its coefficients (closed form in C,
``scipy.signal.bilinear`` in Python) differ by a few ulp and its resonant
denominator amplifies that to ~1e-10 (``design_L = 0.5``); it has its own
sensitivity bound in ``tests/test_native_controller.py``. The scheduled notch is
the same operations on both sides and is held to 1e-12.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.controller import (
    SHAPERS,
    ControllerConfig,
    LqrWeights,
    keep_in_box,
)
from crane_cosim.crane_components.controller import AntiSwayController as Core
from crane_cosim.crane_components.plant import CranePlant
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.helpers import NativeInstance, built_native

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")

H = 1e-3
INPUTS = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "z_load", "L")
OUT = ("u_x", "u_y", "u_z", "x_r", "y_r", "z_r", "vx_r", "vy_r")
WEIGHTS = LqrWeights((500.0, 0.01, 20.0, 0.01), 1.0)  # beyond_paper's
KEEP_IN = (1.2, 0.75, 0.35, 0.05, 0.03, 0.004, 0.001)  # the FMU's default sizes and margins
FAST = {"v_max_x": 0.2, "v_max_y": 0.2, "v_max_z": 0.1, "a_max_z": 0.2}  # beyond_paper's
REL = 1e-12


@pytest.fixture(scope="module")
def native(native_fmus: dict[str, Path]) -> tuple:
    return built_native(native_fmus["controller"])


def pair(native: tuple, mode: int, shaper: int, sched: bool, keep: bool, **opt: float):
    """The Python core and an initialised FMU instance with the same options."""
    extra = {"keep_in": keep_in_box(*KEEP_IN), "hoist_lag_ff": True} if keep else {}
    cfg = ControllerConfig(
        mode=("feedforward", "2dof")[mode],
        weights=WEIGHTS,
        a_max_x=0.4,
        a_max_y=0.4,
        shaper=SHAPERS[shaper],
        schedule_L=sched,
        L_scale=opt.get("L_scale", 1.0),
        design_L=opt.get("design_L") or None,
        **FAST,
        **extra,
    )
    weights = {f"Q[{i + 1}]": q for i, q in enumerate(WEIGHTS.Q)}
    f = NativeInstance(
        native, "c", mode=mode, shaper=shaper, schedule_L=sched, keep_in=keep, a_max=0.4,
        R=WEIGHTS.R, **weights, **FAST, **opt,
    )  # fmt: skip
    return Core(config=cfg), f


def drive(native, targets, mode=1, shaper=3, sched=True, keep=True, **opt) -> tuple:
    """Both controllers on the same inputs; the outputs per tick ``(fmu, python)``."""
    core, f = pair(native, mode, shaper, sched, keep, **opt)
    plant = CranePlant(linear=False)
    names = [f.vr[k] for k in (*INPUTS, "x_n", "y_n", "z_n")]
    o = plant.outputs()
    f.s.setReal(names[: len(INPUTS)], [getattr(o, k) for k in INPUTS])
    assert f.init() == 0, f.log
    fmu, py = [], []
    for k, tgt in enumerate(targets):
        o = plant.outputs()
        f.s.setReal(names, [*(getattr(o, n) for n in INPUTS), *tgt])
        assert f.step(k * H, H) == 0, f.log
        u = core.step(tgt, o)
        plant.step(H, *u)
        fmu.append(f.s.getReal([f.vr[n] for n in OUT]))
        py.append([*u, *core.reference])
    f.free()
    return np.array(fmu), np.array(py)


def scripted(n: int = 4000) -> list[tuple[float, float, float]]:
    """A move, a new target while moving, one beyond the keep-in box; the hoist up and down."""
    seq = [(0.30, 0.25, 0.15), (0.10, 0.60, 0.02), (1.25, 0.15, 0.40)]
    return [seq[0] if k < 1500 else (seq[1] if k < 3000 else seq[2]) for k in range(n)]


def check(fmu: np.ndarray, py: np.ndarray, mode: int) -> None:
    assert np.array_equal(fmu[:, 2], py[:, 2])  # u_z
    if mode == 0:
        assert np.array_equal(fmu[:, :2], py[:, :2])  # u_x, u_y: no design enters
    err = np.abs(fmu - py) / np.maximum(1.0, np.abs(py))
    assert err.max() <= REL, (err.max(axis=0), OUT)


CASES = {  # name: (mode, shaper, schedule_L, keep_in, options)
    "beyond_paper: 2dof, sched ZVD, keep_in": (1, 3, True, True, {}),
    "2dof, fixed ZVD, keep_in": (1, 3, False, True, {}),
    "2dof, sched ZV": (1, 2, True, False, {}),
    "2dof, sched EI, L x1.2": (1, 4, True, False, {"L_scale": 1.2}),
    "2dof, sched notch": (1, 0, True, False, {}),
    "2dof, sched none, L x0.8": (1, 1, True, True, {"L_scale": 0.8}),
    "2dof, fixed ZV, keep_in, design_L": (1, 2, False, True, {"design_L": 0.5}),
    "feed-forward, sched ZVD, keep_in": (0, 3, True, True, {}),
    "feed-forward, fixed EI": (0, 4, False, False, {}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_scripted_run_matches_python(native, case):
    mode, shaper, sched, keep, opt = CASES[case]
    fmu, py = drive(native, scripted(), mode, shaper, sched, keep, **opt)
    assert np.ptp(py[:, 5]) > 0.1  # the hoist moved: L was scheduled over a range
    check(fmu, py, mode)


def test_the_shaper_and_schedule_matter(native):
    """The comparison is sensitive: the fixed design differs from the scheduled one by far
    more than the bound, so a schedule silently not applied would fail above."""
    a, _ = drive(native, scripted(2500), sched=True)
    b, _ = drive(native, scripted(2500), sched=False)
    assert np.abs(a[:, :2] - b[:, :2]).max() > 1e-4


@settings(
    max_examples=6,
    deadline=None,
    phases=(Phase.explicit, Phase.reuse, Phase.generate),  # no shrinking: seconds per example
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    legs=st.lists(
        st.tuples(
            st.integers(50, 700),
            st.floats(0.0, 1.3),
            st.floats(-0.05, 0.8),
            st.floats(0.0, 0.4),
        ),
        min_size=1,
        max_size=4,
    ),
    mode=st.sampled_from([0, 1]),
    shaper=st.sampled_from([0, 1, 2, 3, 4]),
    sched=st.booleans(),
    keep=st.booleans(),
)
def test_random_targets_match_python(native, legs, mode, shaper, sched, keep):
    sched = sched or shaper == 0  # the fixed notch: see the module's docstring
    targets = [(x, y, z) for n, x, y, z in legs for _ in range(n)]
    fmu, py = drive(native, targets, mode, shaper, sched, keep)
    check(fmu, py, mode)


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"shaper": 7}, "shaper = 7"),
        ({"ei_vtol": 1.5, "shaper": 4}, "ei_vtol = 1.5"),
        ({"L_scale": 0.0, "schedule_L": True}, "L_scale = 0"),
        ({"keep_in": True, "x_size": 0.0}, "x_size = 0"),
        ({"keep_in": True, "wall_margin": -1.0}, "wall_margin = -1"),
        ({"design_L": -0.5, "shaper": 3}, "design_L = -0.5"),
        ({"design_L": 0.05}, "design_L = 0.05"),
    ],
)
def test_bad_options_are_an_error_at_init(native, params, named):
    f = NativeInstance(native, "bad", **params)
    assert f.init() != 0
    assert any(named in msg for *_, msg in f.log), f.log
    f.s.freeInstance()


def test_fmu_state_roundtrip_with_the_shaper(native):
    """The shaper's history and the schedule are part of the FMU state (plain data)."""
    core, f = pair(native, 1, 3, True, True)
    plant = CranePlant(linear=False)
    names = [f.vr[k] for k in (*INPUTS, "x_n", "y_n", "z_n")]
    o = plant.outputs()
    f.s.setReal(names[: len(INPUTS)], [getattr(o, k) for k in INPUTS])
    assert f.init() == 0
    inputs = []
    for tgt in scripted(1200):
        o = plant.outputs()
        inputs.append([*(getattr(o, n) for n in INPUTS), *tgt])
        plant.step(H, *core.step(tgt, o))
    outs = [f.vr[n] for n in OUT]
    state = None
    run = []
    for k, vals in enumerate(inputs):
        if k == 600:
            state = f.s.getFMUstate()
        f.s.setReal(names, vals)
        assert f.step(k * H, H) == 0
        run.append(f.s.getReal(outs))
    f.s.setFMUstate(state)
    again = []
    for k, vals in enumerate(inputs[600:], start=600):
        f.s.setReal(names, vals)
        assert f.step(k * H, H) == 0
        again.append(f.s.getReal(outs))
    f.s.freeFMUstate(state)
    f.free()
    assert np.array_equal(np.array(again), np.array(run[600:]))
