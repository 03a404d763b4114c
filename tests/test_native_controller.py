"""AntiSwayControllerNative.fmu (C, gcc) against the Python controller and control.lqr.

The native FMU is built once per module into a temporary folder and run through
FMPy in this process. References: ``control.lqr`` (gains), the paper's printed
gains, the Python core ``crane_cosim.crane_components.controller.AntiSwayController`` (same
algorithm, independent implementation), the declarations of the Python
AntiSwayController.fmu (the interface contract), and a scenario run with the
Python FMU under the same master.

Agreement bound (derived in docs/native.md, "AntiSwayControllerNative"): both
sides do the same operations in the same order (the trapezoid, the hoist servo
and, without the notch, the feed-forward are bit-identical; asserted exactly);
they differ only through the gains F (Riccati solvers), the notch coefficients
(closed form vs scipy's polynomial arithmetic) and the ZOH coefficients (two
expm), each coefficient to a relative ``KAPPA * eps``. :func:`sensitivity_bound` turns
that into a first-order bound per tick, from the actual signals.
"""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import control
import numpy as np
import pytest
from crane_cosim.crane_components.controller import CASE1, CASE2, ControllerConfig, LqrWeights
from crane_cosim.crane_components.controller import AntiSwayController as Core
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.crane_components.plant import CranePlant as PlantCore
from crane_cosim.fmus.anti_sway_controller import EXTENSION_PARAMETERS
from crane_cosim.fmus.anti_sway_controller import AntiSwayController as Decl
from fmpy import read_model_description

from native.build import CONTROLLER_IDENTIFIER, build_native_controller
from tests.helpers import NativeInstance, built_native, run_with_and_without_swap, variable_table

ROOT = Path(__file__).resolve().parents[1]
EPS = float(np.finfo(float).eps)
KAPPA = 16.0  # |c_native - c_python| / |c| of a notch or ZOH coefficient, in eps (8 each)
H = 1e-3
INPUTS = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "z_load")
OUT = ("u_x", "u_y", "u_z", "x_r", "y_r", "z_r", "vx_r", "vy_r")
GAINS = tuple(f"F_{a}[{i}]" for a in "xy" for i in range(1, 5))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")


# ---- fixtures and helpers ---------------------------------------------------------------
@pytest.fixture(scope="module")
def native(native_fmus: dict[str, Path]) -> tuple[Path, object, str]:
    return built_native(native_fmus["controller"])


class Native(NativeInstance):
    """One FMPy instance of the native controller, with a capturing logger."""

    def __init__(self, built: tuple, **params: float | bool | int) -> None:
        super().__init__(built, "controller", **params)

    def set(self, **values: float) -> None:
        self.s.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, names: tuple[str, ...]) -> np.ndarray:
        return np.array(self.s.getReal([self.vr[n] for n in names]))


def weights_params(w: LqrWeights) -> dict[str, float]:
    return {**{f"Q[{i + 1}]": w.Q[i] for i in range(4)}, "R": w.R}


def target(t: float) -> tuple[float, float, float]:
    """Scripted next positions: a move, a new target while moving (replan), a reversal."""
    if t < 1.5:
        return (0.30, 0.25, 0.05)
    if t < 3.0:
        return (0.10, 0.40, 0.0)
    return (0.45, 0.15, 0.08)


def targets(tgt: tuple[float, float, float]) -> dict[str, float]:
    return dict(zip(("x_n", "y_n", "z_n"), tgt, strict=True))


NOTCH_COEFS = ("_b0", "_b1", "_b2", "_a1", "_a2")
ZOH_COEFS = ("a01", "b0", "a11", "b1", "a21", "a22", "a23", "b2", "a31", "a32", "a33", "b3")
REL = 1e-6  # relative finite-difference perturbation of one coefficient


def _replay(core: Core, records: list) -> np.ndarray:
    rows = []
    for tgt, meas in records:
        u = core.step(tgt, meas)
        rows.append([u[0], u[1], *core.reference])
    return np.array(rows)


def sensitivity_bound(config: ControllerConfig, records: list, fmu_F: np.ndarray) -> np.ndarray:
    """Per-tick bound on |native - python| of (u_x, u_y, x_r, y_r, z_r, vx_r, vy_r).

    Both implementations perform the same operations in the same order, so with equal
    coefficients they give the same doubles (checked exactly below without the notch);
    the differences come only from the coefficients: the gains F (known: both are read),
    the notch's five and the ZOH's twelve coefficients (closed form / cm_expm against
    scipy, each within KAPPA eps relative). To first order the output difference is
    ``sum_c dy/dc dc``; ``|dy/dc| |c|`` is measured by re-running the Python core on the
    same targets and measurements with c perturbed by REL (both axes at once: they are
    independent), and the gains enter as ``sum_i |dF_i| |e_i|`` exactly.
    """
    base_core = Core(config=config)
    base = _replay(base_core, records)
    bound = np.zeros_like(base)
    for group, names in (("notch", NOTCH_COEFS), ("zoh", ZOH_COEFS)):
        if group == "notch" and not config.notch:
            continue
        for name in names:
            core = Core(config=config)
            for ax in (core._x, core._y):
                obj = ax.notch if group == "notch" else ax
                setattr(obj, name, getattr(obj, name) * (1.0 + REL))
            bound += np.abs(_replay(core, records) - base) / REL * KAPPA * EPS
    if config.mode == "2dof":  # gains: u = u_ff - F e, e from the Python reference state
        core = Core(config=config)
        for k, (tgt, meas) in enumerate(records):
            if core._initialised:
                for col, ax, p, v, th, om, dF in (
                    (0, core._x, meas.x_t, meas.vx_t, meas.alpha, meas.dalpha, fmu_F[:4]),
                    (1, core._y, meas.y_t, meas.vy_t, meas.beta, meas.dbeta, fmu_F[4:]),
                ):
                    e = np.array([p - ax.pr, v - ax.vr, th, om])
                    bound[k, col] += float(np.sum(np.abs(dF - ax.F) * np.abs(e)))
            core.step(tgt, meas)
    return bound + 4.0 * EPS * (np.abs(base) + 1.0)  # rounding of the final result


def run_scripted(native, mode: int, notch: bool, comm_ticks: int = 1, n_ticks: int = 3000):
    """Drive both controllers with the same targets and measurements (a Python linear
    plant driven by the Python controller); return the outputs per communication step and
    the bound per step."""
    f = Native(native, mode=mode, notch=notch)
    p0 = PlantCore(linear=True)
    o = p0.outputs()
    f.set(**{n: getattr(o, n) for n in INPUTS}, **targets(target(0.0)))
    assert f.init() == 0
    config = ControllerConfig(mode=("feedforward", "2dof")[mode], notch=notch)
    core = Core(config=config)
    fmu_F = f.get(GAINS)
    rows_fmu, rows_py, records = [], [], []
    t = 0.0
    for k in range(n_ticks // comm_ticks):
        tgt = target(t)
        o = p0.outputs()
        f.set(**{n: getattr(o, n) for n in INPUTS}, **targets(tgt))
        assert f.step(t, comm_ticks * H) == 0
        for _ in range(comm_ticks):
            u = core.step(tgt, o)
            records.append((tgt, o))
        p0.step(comm_ticks * H, *u)
        rows_fmu.append(f.get(OUT))
        rows_py.append(np.array([*u, *core.reference]))
        t = (k + 1) * comm_ticks * H
    f.free()
    bound = sensitivity_bound(config, records, fmu_F)[comm_ticks - 1 :: comm_ticks]
    return np.array(rows_fmu), np.array(rows_py), bound


# ---- validation and interface -------------------------------------------------------------
def test_archive_layout_and_reproducible(native, tmp_path):
    names = set(zipfile.ZipFile(native[0]).namelist())
    assert f"binaries/linux64/{CONTROLLER_IDENTIFIER}.so" in names
    shipped = {"fmi2_layer.c", "controller_fmu.c", "controller_core.c", "controller_ext.c"}
    shipped |= {"crane_model.c"}
    assert {f"sources/{n}" for n in shipped} <= names
    assert "sources/fmu_variables.h" in names
    md = native[1]
    assert md.coSimulation.modelIdentifier == CONTROLLER_IDENTIFIER
    assert md.coSimulation.needsExecutionTool is False
    assert build_native_controller(tmp_path).read_bytes() == native[0].read_bytes()


def test_interface_equals_python_controller_fmu(native, tmp_path):
    from crane_cosim.fmus.build import build_fmu

    py = read_model_description(str(build_fmu("AntiSwayController", tmp_path)))

    table = variable_table

    # every variable of the Python FMU, the parameters beyond the paper (input shapers,
    # scheduling on L, keep_in) included: controller_ext.c (tests/test_native_controller_ext.py)
    assert table(native[1]) == table(py)
    units = {u.name: str(u.baseUnit) for u in native[1].unitDefinitions}
    assert units == {u.name: str(u.baseUnit) for u in py.unitDefinitions}
    assert [o.variable.name for o in native[1].outputs] == [o.variable.name for o in py.outputs]
    assert {u.variable.name for u in native[1].initialUnknowns} == {
        u.variable.name for u in py.initialUnknowns
    }
    assert set(table(native[1])) == {v.name for v in Decl.VARIABLES} >= set(EXTENSION_PARAMETERS)


# ---- LQR gains ---------------------------------------------------------------------------
PARAM_SETS = {
    "default": {},
    "L0=0.3": {"L0": 0.3},
    "L0=0.45": {"L0": 0.45},
    "L0=1.2": {"L0": 1.2},
    "other": {"K_x": 0.3, "K_y": 0.05, "T_x": 0.2, "T_y": 0.05, "D_x": 1e-3, "m": 2.5},
}


@pytest.mark.parametrize("weights", [CASE1, CASE2, LqrWeights((3.0, 0.5, 1.0, 0.2), 0.1)])
@pytest.mark.parametrize("pset", list(PARAM_SETS))
def test_gains_equal_control_lqr(native, pset, weights):
    changes = PARAM_SETS[pset]
    f = Native(native, **changes, **weights_params(weights))
    assert f.init() == 0
    F = f.get(GAINS)
    f.free()
    params = DEFAULT_PARAMETERS.replace(**changes)
    for k, axis in enumerate("xy"):
        A, B = axis_state_space(params, axis)
        K, _, _ = control.lqr(A, B, np.diag(weights.Q), np.array([[weights.R]]))
        ref = np.asarray(K).ravel()
        np.testing.assert_allclose(F[4 * k : 4 * k + 4], ref, rtol=1e-9, atol=0)


def test_gains_reproduce_the_paper(native):
    """Paper §4.4 (F_x,4 of case 2 printed as -1.5658: a misprint of -0.5658)."""
    printed = {
        "case1": (CASE1, (3.1623, 1.1746, 13.9871, 0.5470, 3.1623, 0.7775, 13.7073, 0.9018)),
        "case2": (CASE2, (22.3607, 3.1368, 3.9146, -0.5658, 22.3607, 2.8927, 4.4057, -0.2216)),
    }
    for w, ref in printed.values():
        f = Native(native, **weights_params(w))
        assert f.init() == 0
        np.testing.assert_allclose(f.get(GAINS), ref, rtol=0, atol=5e-5)
        f.free()


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"Q[1]": 0.0}, "Q = (0, "),  # position integrator unweighted: no stabilising P
        ({"Q[1]": 0.0, "Q[2]": 0.0, "Q[3]": 0.0, "Q[4]": 0.0}, "Q = (0, 0, 0, 0)"),
        ({"Q[2]": -1.0}, "Q[2] = -1"),
        ({"Q[3]": math.nan}, "Q[3] = nan"),
        ({"R": 0.0}, "R = 0"),
        ({"R": -2.0}, "R = -2"),
        ({"mode": 3}, "mode = 3"),
        ({"L0": 0.0}, "L0 = 0"),
    ],
)
def test_bad_weights_are_an_error_at_init(native, params, named):
    f = Native(native, **params)
    assert f.init() == 3  # fmi2Error
    status, cat, msg = f.log[-1]
    assert status == 3 and cat == "logStatusError", f.log
    assert "invalid parameter" in msg and named in msg, msg
    assert f.step(0.0, H) == 3  # never steps
    f.s.freeInstance()


def test_unsolvable_weights_are_unsolvable_for_control_too():
    """The reference agrees the first two weight sets above have no stabilising LQR."""
    from crane_cosim.crane_components.controller import lqr_gains
    from crane_cosim.crane_components.errors import ParameterError

    for q in ((0.0, 0.01, 20.0, 0.01), (0.0, 0.0, 0.0, 0.0)):
        with pytest.raises(ParameterError, match="Q"):
            lqr_gains(DEFAULT_PARAMETERS, "x", q, 1.0)


# ---- behaviour against the Python core --------------------------------------------------
def test_initial_outputs(native):
    f = Native(native, L0=0.5)
    f.set(x_t=0.2, y_t=0.3, z_load=0.04)
    assert f.init() == 0
    np.testing.assert_array_equal(f.get(OUT), [0.0, 0.0, 0.0, 0.2, 0.3, 0.04, 0.0, 0.0])
    f.free()


@pytest.mark.parametrize(("mode", "notch"), [(1, True), (0, True), (1, False), (0, False)], ids=str)
def test_scripted_run_matches_core(native, mode, notch):
    fmu, py, bound = run_scripted(native, mode, notch)
    # trapezoid and hoist servo: the same operations -> the same doubles
    np.testing.assert_array_equal(fmu[:, 2], py[:, 2])  # u_z
    np.testing.assert_array_equal(fmu[:, 5], py[:, 5])  # z_r
    if mode == 0 and not notch:
        np.testing.assert_array_equal(fmu[:, :2], py[:, :2])  # u = v_k / K exactly
    # u_x, u_y, x_r, y_r, vx_r, vy_r: every step within the first-order bound
    cols = [0, 1, 3, 4, 6, 7]
    bcols = [0, 1, 2, 3, 5, 6]
    diff = np.abs(fmu[:, cols] - py[:, cols])
    assert np.all(diff <= bound[:, bcols]), np.max(diff / bound[:, bcols])
    assert np.max(np.abs(py[:, 0])) > 0.1  # it really moved


def test_multi_tick_communication_step(native):
    """10 ms communication steps = 10 controller ticks with the inputs held."""
    fmu, py, bound = run_scripted(native, 1, True, comm_ticks=10, n_ticks=3000)
    np.testing.assert_array_equal(fmu[:, 2], py[:, 2])
    diff = np.abs(fmu[:, [0, 1, 3, 4, 6, 7]] - py[:, [0, 1, 3, 4, 6, 7]])
    assert np.all(diff <= bound[:, [0, 1, 2, 3, 5, 6]])


def test_step_not_a_multiple_is_discarded(native):
    f = Native(native)
    assert f.init() == 0
    assert f.step(0.0, 1.5e-3) == 2
    assert "multiple of control_period" in f.log[-1][2]
    assert f.step(0.0, 2e-3) == 0
    f.free()


@pytest.mark.parametrize("name", ["x_n", "alpha", "z_load", "L"])
def test_nan_input_is_discarded_with_log(native, name):
    f = Native(native)
    assert f.init() == 0
    f.set(x_n=0.3)
    assert f.step(0.0, 0.01) == 0
    before = f.get(OUT)
    f.set(**{name: math.nan})
    assert f.step(0.01, 0.01) == 2  # fmi2Discard
    np.testing.assert_array_equal(f.get(OUT), before)
    status, cat, msg = f.log[-1]
    assert status == 2 and cat == "logStatusDiscard" and f"input {name} = nan" in msg
    assert f.s.getRealStatus(2) == pytest.approx(0.01)  # fmi2LastSuccessfulTime
    f.set(**{name: 0.3 if name == "x_n" else DEFAULT_PARAMETERS.L0 if name == "L" else 0.0})
    assert f.step(0.01, 0.01) == 0  # recovers, continues from the kept state
    core = Core()
    meas = type("M", (), {n: 0.0 for n in INPUTS})()
    meas.x_t, meas.y_t = DEFAULT_PARAMETERS.x0, DEFAULT_PARAMETERS.y0
    for _ in range(20):
        u = core.step((0.3, DEFAULT_PARAMETERS.y0, 0.0), meas)
    np.testing.assert_allclose(f.get(OUT)[:3], u, rtol=0, atol=1e-12)
    f.free()


def test_parameters_fixed_after_init_outputs_not_settable(native):
    f = Native(native)
    assert f.init() == 0
    assert f.call(f.s.setReal, [f.vr["Q[1]"]], [1.0]) == 3
    assert "fixed parameter" in f.log[-1][2]
    assert f.call(f.s.setReal, [f.vr["F_x[1]"]], [1.0]) == 3
    assert "calculated parameter" in f.log[-1][2]
    assert f.call(f.s.setReal, [f.vr["u_x"]], [1.0]) == 3
    assert f.call(f.s.setInteger, [f.vr["mode"]], [0]) == 3
    assert f.s.getInteger([f.vr["mode"]]) == [1]
    f.free()


def test_fmu_state_roundtrip(native):
    f = Native(native)
    assert f.init() == 0
    f.set(x_n=0.4, y_n=0.3, z_n=0.05, vx_t=0.01, alpha=0.002)
    for k in range(50):
        assert f.step(k * H, H) == 0
    state = f.s.getFMUstate()
    blob = f.s.serializeFMUstate(state)
    ref = []
    for k in range(50, 100):
        assert f.step(k * H, H) == 0
        ref.append(f.get(OUT))
    g = Native(native, L0=0.9)  # other parameters: the state carries everything
    assert g.init() == 0
    g.s.setFMUstate(g.s.deSerializeFMUstate(blob))
    got = []
    for k in range(50, 100):
        assert g.step(k * H, H) == 0
        got.append(g.get(OUT))
    np.testing.assert_array_equal(np.array(got), np.array(ref))
    f.s.freeFMUstate(state)
    f.free()
    g.free()


# ---- swapped into the paper scenario ------------------------------------------------------
def closed_loop_gain(params: CraneParameters, F: np.ndarray, axis: str, n: int) -> float:
    """l1 norm (n ticks) of the linear closed loop from a voltage disturbance to (x, u)."""
    A, B = axis_state_space(params, axis)
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4:] = A * H, B * H
    import scipy.linalg

    E = scipy.linalg.expm(M)
    Ad, Bd = E[:4, :4], E[:4, 4]
    Acl = Ad - np.outer(Bd, F)
    x, g = Bd.copy(), 1.0
    for _ in range(n):
        g += float(np.max(np.abs(x))) + abs(float(F @ x))
        x = Acl @ x
    return g


def test_swapped_into_paper_scenario(native, built_fmus, tmp_path):
    """crane-cosim run ... --swap controller=AntiSwayControllerNative.fmu: accepted, runs,
    and the 5-s trajectory equals the Python controller's run under the same master."""
    scenario = str(ROOT / "scenarios" / "paper_2dof_case2")
    common = ["run", scenario, "--stop-time", "5", "--no-plots", "--quiet"]
    swap = ["--swap", f"controller={native[0]}"]
    head, py, nat = run_with_and_without_swap(tmp_path, common, swap, timeout=120)
    assert py.shape[0] >= 5000  # not arrived in 5 s: every tick
    col = {n: i for i, n in enumerate(head)}
    # the planner's decisions are discrete: no decision may flip (else no bound holds)
    np.testing.assert_array_equal(nat[:, col["planner.status"]], py[:, col["planner.status"]])
    # bound: the controller's own per-tick difference on the Python run's signals
    # (sensitivity_bound), through the linear closed loop (l1 gain), x10 for the
    # nonlinear plant and the planner's continuous outputs
    from types import SimpleNamespace

    records = [
        (
            (row[col["planner.x_n"]], row[col["planner.y_n"]], row[col["planner.z_n"]]),
            SimpleNamespace(**{n: row[col[f"plant.{n}"]] for n in INPUTS}),
        )
        for row in py
    ]
    f = Native(native)
    assert f.init() == 0
    F = f.get(GAINS)
    f.free()
    core = Core()
    delta = float(np.max(sensitivity_bound(ControllerConfig(), records, F)[:, :2]))
    gain = max(
        closed_loop_gain(DEFAULT_PARAMETERS, core.F_x, "x", len(records)),
        closed_loop_gain(DEFAULT_PARAMETERS, core.F_y, "y", len(records)),
    )
    tol = 10.0 * gain * delta
    names = [n for n in head if n.startswith(("plant.", "controller.", "planner."))]
    diff = max(float(np.max(np.abs(nat[:, col[n]] - py[:, col[n]]))) for n in names)
    assert diff <= tol, (diff, tol)
    assert np.max(np.abs(py[:, col["controller.u_x"]])) > 0.05  # the crane really moved
