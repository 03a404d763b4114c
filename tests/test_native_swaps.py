"""The paper's experiment with the native (C) FMUs swapped in (issue 6).

1. ``crane-cosim run scenarios/paper_2dof_case2 --swap plant=CranePlantNative.fmu``
   against the same run with the Python plant, under our master: the planner's
   decisions are identical and every column agrees within a bound derived below
   (measured on this machine: bit-identical).
2. ``crane-cosim crosscheck ... --swap ...`` with the native plant, the native
   controller, and both (a Python-free plant + controller loop with the Python
   sensor and planner): ours, libcosim and Ecos agree by the cross-check's rule.
3. The qfmu cross-check of the linear plant (``tests/test_native_plant.py``) runs
   in CI: the CI script installs qfmu before pytest, and with ``CI`` or
   ``CRANE_REQUIRE_QFMU`` set a missing qfmu is a failure, not a skip.

Bound of item 1 (derivation in ``docs/crosscheck.md``, "Swapped FMUs"). The C plant
performs the same floating-point operations in the same order as the Python core.
Only a libm other than CPython's could differ: at most 1 ulp per ``sin``/``cos``/
``exp``/``expm1`` result. This gives at most ``DELTA_EPS * eps * scale`` per 1-ms
step (``scale = max(1, max |plant output|)``). Such a per-step state error passes
through the sampled closed loop plant + LQR, whose l1 gain from a state
disturbance to (states, voltage) is ``G`` (:func:`state_disturbance_gain`, the
largest of the x, y and hoist loops). The bound is ``MARGIN * G * DELTA_EPS * eps *
scale``, with ``MARGIN = 10`` for the nonlinear plant and the planner's continuous
outputs, as in ``tests/test_native_controller.py``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import scipy.linalg
from crane_cosim.crane_components.controller import AntiSwayController as ControllerCore
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.master.othertools import tool_missing

from crane_cosim.app.crosscheck import read_trajectories
from native.build import qfmu_python
from tests.helpers import ROOT, SCENARIO, run_with_and_without_swap

EPS = float(np.finfo(float).eps)
H = 1e-3  # base step = plant and controller step of the scenario [s]
DELTA_EPS = 16.0  # per-step plant difference, in eps * scale (4 libm calls x 4 RK4 stages)
MARGIN = 10.0  # nonlinear plant, planner feedback
STOP = "10"  # simulated seconds of every run here
DISCRETE = ("planner.status", "planner.reason_code", "planner.sensor_faults")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not available")


def state_disturbance_gain(params: CraneParameters, n: int) -> float:
    """l1 gain (``n`` ticks) of the sampled closed loops from a state disturbance.

    For each loop (x and y: eq. (12) with the LQR gain; hoist: the rope-speed lag
    with the proportional height servo) with ``x_{k+1} = M x_k + d_k``, ``|d_k|_inf
    <= 1``, returns the largest ``1 + sum_k ||C M^k||_inf``, ``C = [I; K]`` (the states
    and the feedback voltage ``K x``) [-, V/m].
    """
    core = ControllerCore()
    loops = []
    for axis, F in (("x", core.F_x), ("y", core.F_y)):
        A, B = axis_state_space(params, axis)
        Z = np.zeros((5, 5))
        Z[:4, :4], Z[:4, 4:] = A * H, B * H
        E = scipy.linalg.expm(Z)
        loops.append((E[:4, :4] - np.outer(E[:4, 4], F), np.asarray(F, dtype=float)))
    # hoist, in error coordinates (e, de/dt): T_z e'' + e' + K_z k_z e = 0
    kz = core.z_gain
    Az = np.array([[0.0, 1.0], [-params.K_z * kz / params.T_z, -1.0 / params.T_z]])
    loops.append((scipy.linalg.expm(Az * H), np.array([kz, 0.0])))
    gains = []
    for M, K in loops:
        C = np.vstack([np.eye(M.shape[0]), K[None, :]])
        X, g = np.eye(M.shape[0]), 1.0
        for _ in range(n):
            g += float(np.max(np.sum(np.abs(C @ X), axis=1)))
            X = M @ X
        gains.append(g)
    return max(gains)


# ---- 1. run: native plant against the Python plant -------------------------------------
def test_native_plant_run_equals_python_plant_run(native_fmus, built_fmus, tmp_path):
    common = ["run", str(SCENARIO), "--stop-time", STOP, "--no-plots", "--quiet"]
    swap = ["--swap", f"plant={native_fmus['plant']}"]
    head, py, nat = run_with_and_without_swap(tmp_path, common, swap, timeout=300)
    assert py.shape[0] == round(float(STOP) / H) + 1  # every 1-ms tick, with t = 0
    col = {n: i for i, n in enumerate(head)}
    # discrete decisions first: one flip and no bound holds
    for name in DISCRETE:
        np.testing.assert_array_equal(nat[:, col[name]], py[:, col[name]], err_msg=name)
    plant_cols = [col[n] for n in head if n.startswith("plant.")]
    scale = max(1.0, float(np.max(np.abs(py[:, plant_cols]))))
    gain = state_disturbance_gain(DEFAULT_PARAMETERS, py.shape[0])
    tol = MARGIN * gain * DELTA_EPS * EPS * scale
    diff = {n: float(np.max(np.abs(nat[:, col[n]] - py[:, col[n]]))) for n in head[1:]}
    worst = max(diff, key=diff.get)
    assert diff[worst] <= tol, (worst, diff[worst], tol)
    # the bound is far below the smallest semantic error, a one-tick (1 ms) delay
    pos = [col[n] for n in ("plant.x_t", "plant.y_t", "plant.x_load", "plant.y_load")]
    one_tick = float(np.max(np.abs(np.diff(py[:, pos], axis=0))))
    assert tol < 1e-3 * one_tick, (tol, one_tick)
    assert np.ptp(py[:, col["plant.x_load"]]) > 0.05  # the crane really moved


# ---- 2. crosscheck with the native FMUs swapped in -------------------------------------
def _need(tool: str) -> None:
    why = tool_missing(tool)  # ecospy cannot be imported in this process (libtbb)
    if why:
        pytest.skip(why)


@pytest.mark.parametrize("swapped", [("plant",), ("controller",), ("plant", "controller")])
def test_crosscheck_with_native_fmus_agrees_in_three_masters(
    swapped, native_fmus, built_fmus, tmp_path, capsys
):
    _need("libcosim")
    _need("ecos")
    from crane_cosim.app.cli import main

    out = tmp_path / "xc"
    args = ["crosscheck", str(SCENARIO), "--stop-time", STOP, "--out", str(out)]
    for inst in swapped:
        args += ["--swap", f"{inst}={native_fmus[inst]}"]
    rc = main(args)
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "verdict: PASS" in printed
    # every tool really ran the native FMUs: they are what system.ssp holds
    with zipfile.ZipFile(out / "system.ssp") as z:
        names = set(z.namelist())
    python_fmu = {"plant": "CranePlant.fmu", "controller": "AntiSwayController.fmu"}
    for inst in swapped:
        assert f"resources/{native_fmus[inst].name}" in names
        assert f"resources/{python_fmu[inst]}" not in names
    doc = json.loads((out / "crosscheck.json").read_text())
    ours = read_trajectories(out / "ours.csv")
    lib = [c for c in doc["comparisons"] if c["tool"] == "libcosim"]
    eco = [c for c in doc["comparisons"] if c["tool"] == "ecos"]
    assert len(lib) == len(eco) == len(ours) - 1  # every output of every component
    assert all(c["passed"] and c["max_rel"] < 1e-6 for c in lib)
    assert all(c["reference"] == "ours-early" and c["passed"] for c in eco)
    assert np.ptp(ours["plant.x_load"]) > 0.05  # a real comparison: the crane moved


# ---- 3. the qfmu check does not skip silently in CI -------------------------------------
def test_ci_installs_qfmu_before_the_tests():
    script = (ROOT / "scripts" / "test.sh").read_text().splitlines()
    install = [i for i, s in enumerate(script) if "install_qfmu.sh" in s and ".venv-qfmu" in s]
    pytest_line = [i for i, s in enumerate(script) if "-m pytest" in s]
    assert install and pytest_line and install[0] < pytest_line[0]
    assert "scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    py = qfmu_python()
    if py is None:
        if os.environ.get("CI") or os.environ.get("CRANE_REQUIRE_QFMU"):
            pytest.fail("qfmu is not installed (native/install_qfmu.sh) but CI requires it")
        pytest.skip("qfmu not installed (native/install_qfmu.sh); CI installs it")
    if py == sys.executable:
        assert importlib.util.find_spec("qfmu") is not None
    else:  # a separate interpreter: it must really import qfmu 0.2.9
        r = subprocess.run(
            [py, "-c", "import qfmu; print(qfmu.__version__)"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip() == "0.2.9"
