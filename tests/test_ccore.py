"""The compiled plant and controller cores (``crane_components.ccore``) against the Python
reference cores: the paper run, crafted cases (hoist on its stops, saturation, mode
and step-size changes), bad input, state save/restore, and the fallback without gcc.

The C cores get the Python cores' coefficients and do the same operations in the
same order, so the numbers agree to <= 1e-12 (on this machine: bit for bit).
"""

from __future__ import annotations

import logging
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components import ccore, ccore_pair
from crane_cosim.crane_components.controller import CASE1, AntiSwayController, ControllerConfig
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.plant import CranePlant

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-12

pytestmark = pytest.mark.skipif(not ccore.native_available(), reason="no gcc: no native core")


def _inputs(k: int) -> tuple[float, float, float]:
    """Voltages that move both axes back and forth and drive the hoist onto both stops."""
    u_z = 8.0 if k < 900 else (-9.0 if k < 2400 else 0.0)  # up to L_min, down to the floor
    return 3.0 * math.sin(2e-3 * k), -2.5 * math.cos(1.3e-3 * k), u_z


@pytest.mark.parametrize("linear", [True, False])
def test_plant_matches_python(linear: bool) -> None:
    py, c = CranePlant(P, linear=linear), ccore.NativeCranePlant(P, linear=linear)
    assert c.output_values() == py.output_values()
    hit_top = hit_floor = False
    worst = 0.0
    for k in range(3000):
        h = (1e-3, 2.5e-3, 4e-4)[(k // 700) % 3]  # new coefficients (and sub-steps) mid-run
        u = _inputs(k)
        py.step(h, *u)
        c.step(h, *u)
        a, b = np.array(py.output_values()), np.array(c.output_values())
        worst = max(worst, float(np.max(np.abs(a - b))))
        hit_top |= py.output_values()[8] == P.L_min
        hit_floor |= py.output_values()[8] == py.L_max
    assert hit_top and hit_floor  # the hoist's stops were exercised
    assert worst <= TOL
    assert np.max(np.abs(py.get_state() - c.get_state())) <= TOL
    assert c.time == py.time
    assert c.outputs() == py.outputs()


def test_plant_state_restore_and_pickle() -> None:
    c = ccore.NativeCranePlant(P, linear=False)
    for k in range(500):
        c.step(1e-3, *_inputs(k))
    saved, frozen = c.get_state(), pickle.dumps(c)
    twin = pickle.loads(frozen)
    for k in range(500, 900):
        c.step(1e-3, *_inputs(k))
        twin.step(1e-3, *_inputs(k))
    assert twin.output_values() == c.output_values()
    after = c.output_values()
    c.set_state(saved)
    for k in range(500, 900):
        c.step(1e-3, *_inputs(k))
    assert c.output_values() == after
    c.reset(alpha=0.01)
    py = CranePlant(P, linear=False)
    py.reset(alpha=0.01)
    assert c.output_values() == py.output_values()


def test_plant_bad_input_named_state_unchanged() -> None:
    c = ccore.NativeCranePlant(P, linear=False)
    c.step(1e-3, 1.0, 1.0, 0.0)
    before = c.get_state()
    for i, name in enumerate(("u_x", "u_y", "u_z")):
        u = [0.5, 0.5, 0.5]
        u[i] = math.nan
        with pytest.raises(InputError) as exc:
            c.step(1e-3, *u)
        assert exc.value.name == name
    for h in (0.0, -1e-3, math.inf, math.nan):
        with pytest.raises(ParameterError) as err:
            c.step(h, 0.0, 0.0, 0.0)
        assert err.value.name == "h"
    assert np.array_equal(c.get_state(), before)
    with pytest.raises(InputError):
        c.set_state(np.zeros(3))


CONFIGS = {
    "2dof": ControllerConfig(),
    "2dof_case1": ControllerConfig(weights=CASE1),
    "feedforward": ControllerConfig(mode="feedforward"),
    "no_notch": ControllerConfig(notch=False),
    "saturating": ControllerConfig(u_max=0.4),
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_controller_matches_python_closed_loop(name: str) -> None:
    cfg = CONFIGS[name]
    loops = []
    for make in (AntiSwayController, ccore.NativeAntiSwayController):
        loops.append((CranePlant(P, linear=False), make(P, cfg)))
    (p_py, c_py), (p_c, c_c) = loops
    assert c_c.F_x.tolist() == c_py.F_x.tolist() and c_c.z_gain == c_py.z_gain
    targets = [(0.6, 0.4, 0.1), (0.3, 0.45, 0.25), (0.9, 0.1, 0.02)]
    worst, clipped = 0.0, 0
    for k in range(9000):
        target = targets[min(k // 2500, 2)]  # new targets while moving, one reversal
        u_py = c_py.step(target, p_py.outputs())
        u_c = c_c.step(target, p_c.outputs())
        p_py.step(1e-3, *u_py)
        p_c.step(1e-3, *u_c)
        dev = np.abs(np.subtract((*u_py, *c_py.reference), (*u_c, *c_c.reference)))
        worst = max(
            worst, float(np.max(dev)), *np.abs(np.subtract(p_py.get_state(), p_c.get_state()))
        )
        clipped += max(abs(v) for v in u_py) == cfg.u_max
    assert worst <= TOL
    assert c_c.time == c_py.time and c_c.profile_done == c_py.profile_done
    if name == "saturating":
        assert clipped > 100  # the clipping was exercised
    else:
        assert clipped == 0


def test_controller_state_and_pickle() -> None:
    c = ccore.NativeAntiSwayController(P)
    plant = CranePlant(P, linear=False)
    for _ in range(700):
        plant.step(1e-3, *c.step((0.5, 0.4, 0.1), plant.outputs()))
    meas = plant.outputs()
    saved, twin = c.get_state(), pickle.loads(pickle.dumps(c))
    first = [c.step((0.5, 0.4, 0.1), meas) for _ in range(50)]
    assert [twin.step((0.5, 0.4, 0.1), meas) for _ in range(50)] == first
    c.set_state(saved)
    assert [c.step((0.5, 0.4, 0.1), meas) for _ in range(50)] == first
    with pytest.raises(InputError):
        c.set_state(saved[:-1])


def test_controller_bad_input_and_unsupported_config() -> None:
    c = ccore.NativeAntiSwayController(P)
    meas = CranePlant(P).outputs()
    with pytest.raises(InputError) as exc:
        c.step((0.1, math.inf, 0.0), meas)
    assert exc.value.name == "target[1]"
    with pytest.raises(InputError):
        c.step((0.1, 0.2), meas)
    assert c.time == 0.0
    for cfg, named in (
        (ControllerConfig(shaper="zv"), "shaper"),
        (ControllerConfig(schedule_L=True), "schedule_L"),
        (ControllerConfig(a_max_y=0.1), "a_max_x != a_max_y"),
    ):
        with pytest.raises(ParameterError) as err:
            ccore.NativeAntiSwayController(P, cfg)
        assert named in str(err.value)
    with pytest.raises(ParameterError):
        ccore.make_plant(core=2)


def test_fallback_without_gcc(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, caplog) -> None:
    monkeypatch.setattr(ccore, "_LIBS", {})
    monkeypatch.setattr(ccore._fallback, "said", False, raising=False)
    monkeypatch.setenv("CRANE_COSIM_CACHE", str(tmp_path))  # nothing cached there
    monkeypatch.setattr(ccore.shutil, "which", lambda name: None)
    with caplog.at_level(logging.WARNING, logger=ccore.__name__):
        plant = ccore.make_plant(P, linear=False, core=ccore.NATIVE)
        ctrl = ccore.make_controller(P, core=ccore.NATIVE)
    assert type(plant) is CranePlant and type(ctrl) is AntiSwayController
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "gcc not found" in lines[0] and "Python core" in lines[0]
    with pytest.raises(ccore.NativeCoreUnavailable):
        ccore.NativeCranePlant(P)


def _paper_run(tmp_path: Path, stop: float, core: int) -> np.ndarray:
    from benchmarks.cosim_contenders import drive_direct  # the root: pytest's pythonpath
    from crane_cosim.app.crosscheck import _outputs
    from crane_cosim.app.scenario import CraneScenario, crane_system

    spec = crane_system(CraneScenario(stop_time=stop), ROOT / "fmus" / "build")
    signals, _ = _outputs(spec)
    csv = tmp_path / f"direct_{core}.csv"
    job = {"ssp": spec, "csv": str(csv), "signals": signals, "interval_ticks": 50}
    drive_direct(job, core=core)
    return np.loadtxt(csv, delimiter=",", skiprows=1)


@pytest.mark.parametrize(
    "stop", [pytest.param(5.0, id="5s"), pytest.param(60.0, id="60s", marks=pytest.mark.slow)]
)
def test_paper_run_native_cores_match_python(tmp_path: Path, stop: float) -> None:
    """The paper's experiment (Case 2, nonlinear plant) in the direct loop, both ways:
    every recorded column (plant states and outputs, controller voltages and reference,
    sensor, planner) agrees to <= 1e-12."""
    py, c = _paper_run(tmp_path, stop, 0), _paper_run(tmp_path, stop, 1)
    assert py.shape == c.shape and py.shape[0] == round(stop / 0.05) + 1
    assert np.max(np.abs(py[:, 1:]).max(axis=0)) > 0.1  # the crane did move
    assert np.max(np.abs(py - c)) <= TOL


def test_run_pair_matches_python_tick_by_tick() -> None:
    """``ccore_pair.run_pair`` (n ticks in one C call) against the Python cores stepped one tick
    at a time in the same (Jacobi) order, over target changes and a fresh step size."""
    p_py, c_py = CranePlant(P, linear=False), AntiSwayController(P)
    p_c, c_c = ccore.NativeCranePlant(P, linear=False), ccore.NativeAntiSwayController(P)
    u_py = u_c = (0.0, 0.0, 0.0)
    targets = [(0.6, 0.4, 0.1), (0.3, 0.45, 0.25)]
    worst = 0.0
    for block in range(80):  # 80 blocks of 50 ticks; the first one sets the coefficients
        target = targets[block // 40]
        for _ in range(50):
            meas = p_py.outputs()
            p_py.step(1e-3, *u_py)
            u_py = c_py.step(target, meas)
        u_c = ccore_pair.run_pair(p_c, c_c, 1e-3, target, u_c, 50)
        dev = np.abs(np.subtract((*u_py, *p_py.output_values()), (*u_c, *p_c.output_values())))
        worst = max(worst, float(np.max(dev)))
    assert worst <= TOL and max(abs(v) for v in u_py) > 0.1  # it moved
    assert p_c.time == p_py.time and c_c.time == c_py.time
    assert ccore_pair.run_pair(p_c, c_c, 1e-3, target, u_c, 0) == u_c
    assert p_c.time == p_py.time


def test_run_pair_bad_input_named() -> None:
    p, c = ccore.NativeCranePlant(P, linear=False), ccore.NativeAntiSwayController(P)
    ccore_pair.run_pair(p, c, 1e-3, (0.5, 0.4, 0.1), (0.0, 0.0, 0.0), 10)
    with pytest.raises(InputError) as exc:
        ccore_pair.run_pair(p, c, 1e-3, (0.5, math.nan, 0.1), (0.0, 0.0, 0.0), 10)
    assert exc.value.name == "target[1]"
    assert p.time == pytest.approx(11e-3) and c.time == pytest.approx(10e-3)  # plant stepped
    with pytest.raises(InputError) as exc:
        ccore_pair.run_pair(p, c, 1e-3, (0.5, 0.4, 0.1), (0.0, math.inf, 0.0), 10)
    assert exc.value.name == "u_y" and p.time == pytest.approx(11e-3)
