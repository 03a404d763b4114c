"""CranePlantNative.fmu (C, gcc) and the qfmu cross-check FMU against the Python plant.

The native FMU is built once per session into a temporary folder and run through
FMPy in this process (a compiled FMU has no Python module-name clash); other
masters (libcosim, Ecos) run it in fresh subprocesses. References: the Python core
``crane_cosim.crane_components.plant.CranePlant`` (same equations, independent
implementation), the closed-form servo response, and the declarations of the
Python CranePlant.fmu (the interface contract).

Agreement bounds (derived in docs/native.md):

* linear, per step from the same state: both sides compute ``Phi z + Gamma u``
  with the same operations; only the ZOH coefficients differ (two ``expm``
  implementations, each within a few ulp), so one step differs by at most
  ``~4 * c * eps * |z|``; asserted ``64 eps * scale``;
* linear, free run of N steps: these per-step differences add up at most linearly
  (the discrete system is stable apart from the position integrator, whose
  accumulated velocity error stays bounded), asserted ``16 N eps * scale``;
* nonlinear: the C code performs the same floating-point operations in the same
  order with the same libm, asserted ``1e-12`` (measured: bit-identical).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.plant import CranePlant as PlantCore
from crane_cosim.fmus.crane_plant import CranePlant as PlantDecl
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
)

from native.build import (
    MODEL_IDENTIFIER,
    QFMU_STEP,
    build_native_plant,
    build_qfmu_plant,
    qfmu_python,
)
from tests.helpers import NativeInstance, built_native, variable_table

ROOT = Path(__file__).resolve().parents[1]
EPS = np.finfo(float).eps
OUT = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "L")
OUT += ("x_load", "y_load", "z_load")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")


# ---- fixtures ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def native(native_fmus: dict[str, Path]) -> tuple[Path, object, str]:
    return built_native(native_fmus["plant"])


class Native(NativeInstance):
    """One FMPy instance of the native FMU, with a capturing logger and name access."""

    def __init__(self, built: tuple, name: str = "plant", **params: float | bool) -> None:
        super().__init__(built, name, **params)

    def set_u(self, u: tuple[float, float, float]) -> None:
        self.s.setReal([self.vr["u_x"], self.vr["u_y"], self.vr["u_z"]], list(u))

    def out(self) -> np.ndarray:
        return np.array(self.s.getReal([self.vr[n] for n in OUT]))


def core_out(p: PlantCore) -> np.ndarray:
    o = p.outputs()
    return np.array([getattr(o, n) for n in OUT])


def script(t: float, linear: bool) -> tuple[float, float, float]:
    """Scripted piecewise-constant voltages: moves, reversals, hoist to L_min and back."""
    ax = 3.0 if linear else 1.0
    ux = ax if t < 0.8 else (-ax if t < 1.6 else 0.4 * ax)
    uy = -0.5 * ax if t < 0.5 else (0.7 * ax if t < 2.2 else 0.0)
    uz = 3.0 if t < 2.1 else -3.0  # L: 0.65 -> L_min = 0.1 (stop) -> floor (stop)
    return ux, uy, uz


#: (number of steps, step size): variable communication step sizes
SCHEDULE = ((800, 1e-3), (60, 0.01), (30, 0.037), (400, 2.5e-3), (1000, 1e-3))


def _schedule():
    t = 0.0
    for n, h in SCHEDULE:
        for _ in range(n):
            yield t, h
            t += h


# ---- validation ----------------------------------------------------------------------
def test_archive_layout_and_exports(native):
    import zipfile

    names = set(zipfile.ZipFile(native[0]).namelist())
    assert f"binaries/linux64/{MODEL_IDENTIFIER}.so" in names
    assert {"modelDescription.xml", "documentation/index.html"} <= names
    assert {
        "sources/fmi2_layer.c",
        "sources/plant_fmu.c",
        "sources/crane_model.c",
        "sources/fmu_variables.h",
    } <= names
    md = native[1]
    assert md.coSimulation.modelIdentifier == MODEL_IDENTIFIER
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_build_is_reproducible(native, tmp_path):
    again = build_native_plant(tmp_path)
    assert again.read_bytes() == native[0].read_bytes()


def test_interface_equals_python_plant_fmu(native, tmp_path):
    """Same names, value references, types, causalities, variability, initial, units,
    start values and unit definitions as the Python CranePlant.fmu (built here)."""
    from crane_cosim.fmus.build import build_fmu

    py = read_model_description(str(build_fmu("CranePlant", tmp_path)))

    table = variable_table

    assert table(native[1]) == table(py)
    units = {u.name: str(u.baseUnit) for u in native[1].unitDefinitions}
    assert units == {u.name: str(u.baseUnit) for u in py.unitDefinitions}
    assert [o.variable.name for o in native[1].outputs] == [o.variable.name for o in py.outputs]
    assert all(o.dependencies == [] for o in native[1].outputs)
    assert {u.variable.name for u in native[1].initialUnknowns} == set(OUT)
    # the declarations themselves (independent of both builds): every one present
    assert set(table(native[1])) == {v.name for v in PlantDecl.VARIABLES}


# ---- physics against the Python core ---------------------------------------------------
@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_initial_outputs_match_core(native, linear):
    f = Native(native, linear=linear, L0=0.6, T_x=0.12)
    before = f.out()  # before exitInitializationMode: computed from the parameters set
    assert f.init() == 0
    p = PlantCore(DEFAULT_PARAMETERS.replace(L0=0.6, T_x=0.12), linear=linear)
    np.testing.assert_array_equal(f.out(), core_out(p))
    np.testing.assert_array_equal(before, core_out(p))
    f.free()


@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_free_run_matches_core(native, linear):
    """Scripted inputs, variable step sizes, hoist through both stops."""
    f = Native(native, linear=linear)
    assert f.init() == 0
    p = PlantCore(linear=linear)
    err, scale, n, L_seen = 0.0, 1.0, 0, []
    for t, h in _schedule():
        u = script(t, linear)
        f.set_u(u)
        assert f.step(t, h) == 0
        p.step(h, *u)
        a, b = f.out(), core_out(p)
        err = max(err, float(np.max(np.abs(a - b))))
        scale = max(scale, float(np.max(np.abs(b))))
        L_seen.append(b[OUT.index("L")])
        n += 1
    f.free()
    assert min(L_seen) == DEFAULT_PARAMETERS.L_min  # the hoist reached its upper stop
    assert L_seen[-1] == pytest.approx(PlantCore().L_max)  # and the floor
    bound = 16 * n * EPS * scale if linear else 1e-12
    assert err <= bound, (err, bound)


@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_per_step_matches_core(native, linear):
    """From the SAME state each step (the core is re-synchronised to the FMU)."""
    f = Native(native, linear=linear)
    assert f.init() == 0
    p = PlantCore(linear=linear)
    worst = 0.0
    for t, h in _schedule():
        a0 = f.out()
        s = p.get_state()
        # core state from the FMU outputs (v_z is not an output: the hoist is identical)
        s[3:11] = a0[[0, 2, 4, 6, 1, 3, 5, 7]]
        assert s[11] == a0[OUT.index("L")]
        p.set_state(s)
        u = script(t, linear)
        f.set_u(u)
        assert f.step(t, h) == 0
        p.step(h, *u)
        b = core_out(p)
        scale = max(1.0, float(np.max(np.abs(b))))
        worst = max(worst, float(np.max(np.abs(f.out() - b))) / scale)
    f.free()
    assert worst <= (64 * EPS if linear else 1e-12), worst


def test_servo_closed_form(native):
    """Independent of the Python core: vx_t(t) = K_x u (1 - exp(-t/T_x)), one 1 s step."""
    f = Native(native)
    assert f.init() == 0
    f.set_u((1.0, 0.0, 0.0))
    assert f.step(0.0, 1.0) == 0
    vx = f.out()[OUT.index("vx_t")]
    assert vx == pytest.approx(0.2242 * -math.expm1(-1.0 / 0.1), rel=1e-13)
    # position: K u (t - T (1 - e^{-t/T}))
    x = f.out()[OUT.index("x_t")]
    assert x - 0.05 == pytest.approx(0.2242 * (1.0 + 0.1 * math.expm1(-10.0)), rel=1e-12)
    f.free()


def test_long_step_equals_many_short(native):
    """Exact ZOH: one 0.5 s step equals 500 steps of 1 ms (linear)."""
    a, b = Native(native, "a"), Native(native, "b")
    assert a.init() == 0 and b.init() == 0
    for f in (a, b):
        f.set_u((1.5, -0.7, 0.0))
    assert a.step(0.0, 0.5) == 0
    for k in range(500):
        assert b.step(k * 1e-3, 1e-3) == 0
    np.testing.assert_allclose(a.out(), b.out(), rtol=0, atol=1e-12)
    a.free()
    b.free()


# ---- FMU state ---------------------------------------------------------------------------
@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_fmu_state_roundtrip(native, linear):
    f = Native(native, "s", linear=linear)
    assert f.init() == 0

    def run(fmu, k0, n):
        for k in range(k0, k0 + n):
            t = k * 2e-3
            fmu.set_u(script(t, linear))
            assert fmu.step(t, 2e-3) == 0
        return fmu.out()

    run(f, 0, 300)
    state = f.s.getFMUstate()
    blob = f.s.serializeFMUstate(state)
    first = run(f, 300, 200)
    f.s.setFMUstate(state)
    np.testing.assert_array_equal(run(f, 300, 200), first)  # bit-identical
    f.s.freeFMUstate(state)
    g = Native(native, "t", linear=not linear)  # other parameters: all restored
    assert g.init() == 0
    st2 = g.s.deSerializeFMUstate(blob)
    g.s.setFMUstate(st2)
    assert g.s.getBoolean([g.vr["linear"]]) == [linear]
    np.testing.assert_array_equal(run(g, 300, 200), first)
    g.s.freeFMUstate(st2)
    f.free()
    g.free()


# ---- bad calls -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["u_x", "u_y", "u_z"])
def test_nan_input_is_discarded_with_log(native, name):
    f = Native(native)
    assert f.init() == 0
    f.set_u((0.5, 0.5, 0.5))
    assert f.step(0.0, 0.01) == 0
    before = f.out()
    f.s.setReal([f.vr[name]], [math.nan])
    assert f.step(0.01, 0.01) == 2  # fmi2Discard
    np.testing.assert_array_equal(f.out(), before)  # nothing advanced
    (status, cat, msg) = f.log[-1]
    assert status == 2 and cat == "logStatusDiscard" and f"input {name} = nan" in msg
    assert f.s.getRealStatus(2) == pytest.approx(0.01)  # fmi2LastSuccessfulTime
    f.s.setReal([f.vr[name]], [0.5])  # recovers
    assert f.step(0.01, 0.01) == 0
    p = PlantCore()
    p.step(0.01, 0.5, 0.5, 0.5)
    p.step(0.01, 0.5, 0.5, 0.5)
    np.testing.assert_allclose(f.out(), core_out(p), rtol=0, atol=1e-14)
    f.free()


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size_is_an_error(native, h):
    f = Native(native)
    assert f.init() == 0
    before = f.out()
    assert f.step(0.0, h) == 3  # fmi2Error
    assert f.log[-1][0] == 3 and "communication step size" in f.log[-1][2]
    np.testing.assert_array_equal(f.out(), before)
    f.free()


@pytest.mark.parametrize(
    ("param", "value"), [("L0", 0.0), ("L0", -0.5), ("T_x", math.nan), ("max_substep", 0.0)]
)
def test_bad_parameter_is_an_error_at_init(native, param, value):
    f = Native(native, **{param: value})
    assert f.init() == 3
    status, cat, msg = f.log[-1]
    assert status == 3 and cat == "logStatusError" and f"invalid parameter {param} = " in msg
    assert f.step(0.0, 1e-3) == 3  # never steps
    f.s.freeInstance()


def test_l_min_must_be_below_l0(native):
    f = Native(native, L_min=0.7)
    assert f.init() == 3
    assert "L_min" in f.log[-1][2] and "must be < L0" in f.log[-1][2]
    f.s.freeInstance()


def test_parameters_fixed_after_init_outputs_not_settable(native):
    f = Native(native)
    assert f.init() == 0
    assert f.call(f.s.setReal, [f.vr["L0"]], [0.5]) == 3
    assert "fixed parameter" in f.log[-1][2] and "L0" in f.log[-1][2]
    assert f.s.getReal([f.vr["L0"]]) == [0.65]
    assert f.call(f.s.setReal, [f.vr["x_t"]], [1.0]) == 3
    assert "x_t is an output" in f.log[-1][2]
    assert (
        f.call(
            f.s.getReal,
            [999],
        )
        == 3
    )
    assert f.call(f.s.setBoolean, [f.vr["linear"]], [False]) == 3
    f.free()


def test_reset_returns_to_start_values(native):
    f = Native(native, L0=0.5)
    assert f.init() == 0
    f.set_u((1.0, 1.0, 1.0))
    assert f.step(0.0, 0.1) == 0
    f.s.reset()
    assert f.s.getReal([f.vr["L0"], f.vr["u_x"]]) == [0.65, 0.0]
    f.s.setupExperiment(startTime=0.0)
    f.s.enterInitializationMode()
    assert f.init() == 0
    np.testing.assert_array_equal(f.out(), core_out(PlantCore()))
    f.free()


# ---- other masters (fresh subprocesses) ------------------------------------------------------
@pytest.mark.parametrize("tool", ["libcosim", "ecos"])
def test_runs_in_other_masters(native, tool):
    mod = {"libcosim": "libcosimpy", "ecos": "ecospy"}[tool]
    import importlib.util

    if importlib.util.find_spec(mod) is None:
        pytest.skip(f"{mod} not installed")
    res = {}
    for scenario in ("linear", "nonlinear"):
        r = subprocess.run(
            [sys.executable, "-m", "native.run_tools", tool, str(native[0]), scenario],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr[-2000:]
        res[scenario] = json.loads(r.stdout.strip().splitlines()[-1])
    # libcosim passes h = 1e6 ns * 1e-9 (not always the double 1e-3): a few ulp per step
    for scenario, d in res.items():
        assert d["max_abs_diff"] <= 1e-12, (scenario, d["max_abs_diff"])
        assert d["outputs"]["x_t"] > 0.2  # it really moved (1 s at ~0.22 m/s)


# ---- qfmu -------------------------------------------------------------------------------------
def test_qfmu_plant_matches_core(tmp_path):
    if qfmu_python() is None:
        pytest.skip("qfmu not installed (native/install_qfmu.sh)")
    fmu = build_qfmu_plant(tmp_path)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(fmu)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="q",
    )
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    p = PlantCore()
    names = ["x_t", "vx_t", "alpha", "dalpha", "y_t", "vy_t", "beta", "dbeta"]
    ys = [vr[f"y{i + 1}"] for i in range(8)]
    h, t, err, n = QFMU_STEP, 0.0, 0.0, 3000
    o = p.outputs()
    np.testing.assert_array_equal(s.getReal(ys), [getattr(o, k) for k in names])
    for k in range(n):
        ux, uy, _ = script(k * h, True)
        s.setReal([vr["u1"], vr["u2"]], [ux, uy])
        s.doStep(t, h)
        t += h
        p.step(h, ux, uy, 0.0)
        o = p.outputs()
        err = max(
            err, float(np.max(np.abs(np.array(s.getReal(ys)) - [getattr(o, k) for k in names])))
        )
    s.terminate()
    s.freeInstance()
    # x += h * ((Ad - I)/h x + Bd/h u) rounds differently from x = Ad x + Bd u: a few
    # ulp per step, accumulating at most linearly
    assert err <= 16 * n * EPS * 5.0, err
