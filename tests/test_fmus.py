"""End-to-end tests of the four FMUs: build, validate, simulate through FMPy.

Every build and every simulation runs in a FRESH subprocess: pythonfmu FMUs run
inside the host's interpreter, and a reused process would keep old modules.
The cores are called directly in the same subprocess as the FMU, so the FMU
results are compared with them for exact (bit-identical) equality.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import control
import numpy as np
import pytest
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from fmpy import read_model_description
from fmpy.validation import validate_fmu

ROOT = Path(__file__).resolve().parents[1]
RUNNER = "tests.fmu_helpers.runner"  # run as python -m from ROOT
PLANT_NAMES = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "L")
PLANT_NAMES += ("x_load", "y_load", "z_load")  # = fmu_helpers.runner.PLANT_OUT
NAMES = ("CranePlant", "UltrasonicSensor", "PathPlanner", "AntiSwayController")

#: The sensor model's parameters, pinned alike in the sensor and the planner.
_SENSING = (
    "heading=200 spacing=201 beam_width=202 r_min=203 r_max=204 resolution=205 "
    "noise_std=206 dropout_prob=207 seed=208 depression=209 mount_height=210 "
    "mount_offset=211 spurious_prob=212 dead_mask=213 x_size=220 y_size=221 z_size=222 "
    "obstacle_count=230 "
    "obstacle[1].x_min=300 obstacle[1].x_max=301 obstacle[1].y_min=302 "
    "obstacle[1].y_max=303 obstacle[1].height=304 obstacle[2].x_min=310 "
    "obstacle[2].x_max=311 obstacle[2].y_min=312 obstacle[2].y_max=313 "
    "obstacle[2].height=314 obstacle[3].x_min=320 obstacle[3].x_max=321 "
    "obstacle[3].y_min=322 obstacle[3].y_max=323 obstacle[3].height=324 "
    "obstacle[4].x_min=330 obstacle[4].x_max=331 obstacle[4].y_min=332 "
    "obstacle[4].y_max=333 obstacle[4].height=334 obstacle[5].x_min=340 "
    "obstacle[5].x_max=341 obstacle[5].y_min=342 obstacle[5].y_max=343 "
    "obstacle[5].height=344 obstacle[6].x_min=350 obstacle[6].x_max=351 "
    "obstacle[6].y_min=352 obstacle[6].y_max=353 obstacle[6].height=354 "
    "obstacle[7].x_min=360 obstacle[7].x_max=361 obstacle[7].y_min=362 "
    "obstacle[7].y_max=363 obstacle[7].height=364 obstacle[8].x_min=370 "
    "obstacle[8].x_max=371 obstacle[8].y_min=372 obstacle[8].y_max=373 "
    "obstacle[8].height=374 "
)

#: Pinned value references: changing one breaks every SSP file and master that uses it.
PINNED = {
    "CranePlant": (
        "u_x=0 u_y=1 u_z=2 x_t=100 y_t=101 vx_t=102 vy_t=103 alpha=104 beta=105 dalpha=106 "
        "dbeta=107 L=108 x_load=109 y_load=110 z_load=111 K_x=200 K_y=201 T_x=202 T_y=203 "
        "K_z=204 T_z=205 D_x=206 D_y=207 L0=208 L_min=209 g=210 m=211 load_radius=212 "
        "load_height=213 x0=214 y0=215 z0=216 linear=230 max_substep=231 "
    ),
    "UltrasonicSensor": (
        "x_t=0 y_t=1 heading_cmd=2 r[1]=100 r[2]=101 r[3]=102 r[4]=103 r[5]=104 r[6]=105 "
        "r[7]=106 fan_heading=107 fan_steering=214 fan_rate=215 " + _SENSING
    ),
    "PathPlanner": (
        "r[1]=0 r[2]=1 r[3]=2 r[4]=3 r[5]=4 r[6]=5 r[7]=6 x_t=10 y_t=11 vx_t=12 vy_t=13 "
        "x_load=14 y_load=15 z_load=16 fan_heading=17 x_n=100 y_n=101 z_n=102 status=103 "
        "r_fc=104 reason_code=105 sensor_faults=106 heading_cmd=107 "
        + _SENSING
        + "x_g=400 y_g=401 z_g=402 C_o=403 r_fc_max=404 "
        "swing_angle_max=405 tracking_margin=406 sensor_margin=407 goal_tol=408 "
        "arrive_tol=409 settle_speed=410 max_steps=411 stuck_window=412 stuck_progress=413 "
        "influence_range=414 unknown_as_obstacle=415 slide=416 cell=417 known_map=418 "
        "slide_below=419 mode=420 escape=421 lookahead=422 continuous_margin=423 "
        "unknown_policy=424 start_zone=425 start_zone_height=426 fan_steering=427 "
        "fan_lookahead=428 stuck_time=429 time_limit=430 algorithm=431 route_step=432 "
        "route_shadow=433 max_grid_cells=490 "
        "L0=508 load_radius=512 load_height=513 "
    ),
    "AntiSwayController": (
        "x_n=0 y_n=1 z_n=2 x_t=10 y_t=11 vx_t=12 vy_t=13 alpha=14 beta=15 dalpha=16 dbeta=17 "
        "L=18 z_load=19 u_x=100 u_y=101 u_z=102 x_r=103 y_r=104 z_r=105 vx_r=106 vy_r=107 "
        "K_x=200 K_y=201 T_x=202 T_y=203 K_z=204 T_z=205 D_x=206 D_y=207 L0=208 g=210 m=211 "
        "Q[1]=400 Q[2]=401 Q[3]=402 Q[4]=403 R=404 mode=405 v_max_x=406 v_max_y=407 "
        "v_max_z=408 a_max=409 a_max_z=410 u_max=411 notch=412 control_period=413 "
        "shaper=414 schedule_L=415 design_L=416 ei_vtol=417 L_scale=418 keep_in=419 "
        "wall_margin=420 top_margin=421 x_size=422 y_size=423 z_size=424 load_radius=425 "
        "load_height=426 F_x[1]=500 "
        "F_x[2]=501 F_x[3]=502 F_x[4]=503 F_y[1]=510 F_y[2]=511 F_y[3]=512 F_y[4]=513 "
    ),
}


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def _build(out: Path) -> None:
    code = (
        "from pathlib import Path; from crane_cosim.fmus.build import build_all;"
        f"build_all(Path({str(out)!r}))"
    )
    p = _run("-c", code)
    assert p.returncode == 0, p.stderr


@pytest.fixture(scope="module")
def built(built_fmus: Path) -> Path:
    """The session's build (``crane-cosim build`` into fmus/build, tests/conftest.py); the
    rebuild test compares it with a build by :func:`build_all` in a fresh folder."""
    return built_fmus


def _scenario(name: str, built: Path) -> dict:
    p = _run("-m", RUNNER, name, str(built))
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validation_finds_no_problem(built: Path, name: str) -> None:
    assert validate_fmu(str(built / f"{name}.fmu")) == []


@pytest.mark.skipif(
    shutil.which("fmutool", path=str(Path(sys.executable).parent)) is None,
    reason="fmu-manipulation-toolbox not installed",
)
def test_fmutool_check_reports_nothing(built: Path) -> None:
    tool = shutil.which("fmutool", path=str(Path(sys.executable).parent))
    for name in NAMES:
        p = subprocess.run(
            [tool, "-input", str(built / f"{name}.fmu"), "-check"], capture_output=True, text=True
        )
        text = p.stdout + p.stderr
        assert p.returncode == 0, text
        assert "compliant with FMI-2.0" in text and "No semantic error" in text, text
        assert not re.search(r"WARNING|ERROR", text), text


@pytest.mark.parametrize("name", NAMES)
def test_value_references_are_pinned(built: Path, name: str) -> None:
    md = read_model_description(str(built / f"{name}.fmu"))
    got = {v.name: v.valueReference for v in md.modelVariables}
    want = dict(item.split("=") for item in "".join(PINNED[name]).split())
    if name in ("UltrasonicSensor", "PathPlanner"):  # slots 9-32 at 1000 + 10 (k - 9) + j
        for k in range(9, 33):
            for j, f in enumerate(("x_min", "x_max", "y_min", "y_max", "height")):
                want[f"obstacle[{k}].{f}"] = str(1000 + 10 * (k - 9) + j)
    assert got == {k: int(v) for k, v in want.items()}


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_complete(built: Path, name: str) -> None:
    md = read_model_description(str(built / f"{name}.fmu"))
    units = {u.name for u in md.unitDefinitions}
    assert {"m"} <= units
    for v in md.modelVariables:
        assert v.causality in ("input", "output", "parameter", "calculatedParameter")
        assert v.variability and v.description
        if v.causality != "input":
            assert v.initial in ("exact", "calculated")
        if v.type == "Real" and v.name.split("[")[0] in ("x_t", "y_t", "x_n", "L0", "r"):
            assert v.unit == "m", v.name
        if v.unit:
            assert v.unit in units
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    calculated = [v for v in md.modelVariables if v.initial == "calculated"]
    assert [u.variable for u in md.initialUnknowns] == calculated
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate and cs.modelIdentifier == name
    assert float(md.defaultExperiment.startTime) == 0.0
    assert float(md.defaultExperiment.stepSize) > 0
    with zipfile.ZipFile(built / f"{name}.fmu") as z:
        page = z.read("documentation/index.html").decode()
        assert "Python" in page and "numpy" in page
        for v in md.modelVariables:
            assert v.name in page


def test_controller_declares_calculated_lqr_gains(built: Path) -> None:
    md = read_model_description(str(built / "AntiSwayController.fmu"))
    gains = [v for v in md.modelVariables if v.name.startswith("F_")]
    assert len(gains) == 8
    assert all(v.causality == "calculatedParameter" and v.variability == "fixed" for v in gains)
    assert [v.unit for v in gains[:4]] == ["V/m", "V.s/m", "V/rad", "V.s/rad"]


def test_rebuild_is_byte_identical_and_names_are_unique(built: Path, tmp_path: Path) -> None:
    _build(tmp_path)
    guids, modules = set(), set()
    for name in NAMES:
        a = (built / f"{name}.fmu").read_bytes()
        assert a == (tmp_path / f"{name}.fmu").read_bytes(), name
        md = read_model_description(str(built / f"{name}.fmu"))
        assert re.fullmatch(r"\{[0-9a-f-]{36}\}", md.guid)
        assert md.generationDateAndTime is None
        guids.add(md.guid)
        with zipfile.ZipFile(built / f"{name}.fmu") as z:
            module = z.read("resources/slavemodule.txt").decode()
            assert re.fullmatch(rf"{name.lower()}_[0-9a-f]{{8}}", module)
            modules.add(module)
            files = z.namelist()
            assert f"resources/crane_components_{module}/__init__.py" in files
            assert not any(f.startswith("resources/crane_components/") for f in files)
            for f in files:
                if f.endswith(".py") and not f.startswith("resources/pythonfmu/"):
                    src = z.read(f).decode()
                    assert not re.search(
                        r"^\s*(from|import)\s+(crane_components|fmus)\b", src, re.M
                    )
            assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert len(guids) == len(modules) == 4


def test_fmus_reproduce_the_cores_exactly(built: Path) -> None:
    r = _scenario("exact", built)
    for key in (
        "plant_init_True",
        "plant_True",
        "plant_init_False",
        "plant_False",
        "sensor",
        "planner",
        "gains",
        "controller",
        "controller_10ms",
    ):
        fmu, core = r[key]
        assert fmu == core, key
    # the runs are not trivial
    assert max(abs(row[2]) for row in r["plant_False"][0]) > 0.05  # vx_t moved
    assert any(x != 4.0 for row in r["sensor"][0] for x in row)  # echoes seen
    assert r["planner"][0][-1][3] == 1  # the planner reached the goal ...
    assert r["planner"][0][-1][:3] == [1.05, 0.65, 0.32]
    assert len({round(row[0], 6) for row in r["controller"][0]}) > 100  # u_x varies
    # independent references: the servo step response and control.lqr
    K_x, T_x = DEFAULT_PARAMETERS.K_x, DEFAULT_PARAMETERS.T_x
    assert r["plant_vx_1s"] == pytest.approx(K_x * (1.0 - math.exp(-1.0 / T_x)), abs=1e-12)
    for i, axis in enumerate("xy"):
        A, B = axis_state_space(DEFAULT_PARAMETERS, axis)
        K, _, _ = control.lqr(A, B, np.diag([500.0, 0.01, 20.0, 0.01]), 1.0)
        np.testing.assert_allclose(r["gains"][0][4 * i : 4 * i + 4], K[0], rtol=1e-9)


def test_state_save_restore_continues_identically(built: Path) -> None:
    r = _scenario("state", built)
    a, b, c = r["plant"]
    assert a == b == c  # restore, and restore from serialised bytes
    s1, s2 = r["sensor"]
    assert s1 == s2 and any(x != s1[0][0] for row in s1 for x in row)  # noise repeats
    c1, c2 = r["controller"]
    assert c1 == c2


def test_steered_sensor_matches_core_and_turret_and_restores_mid_turn(built: Path) -> None:
    r = _scenario("steer", built)
    fmu, core = r["exact"]
    assert fmu == core  # ranges at the bearing reported, bit for bit
    h = np.unwrap([row[-1] for row in fmu])
    assert np.max(np.abs(np.diff(h))) <= 1.5 * 0.05 + 1e-12  # fan_rate 1.5 rad/s
    # 3.0 -> -2.5 rad the short way: on through +pi (0.78 rad), not back (5.5 rad)
    assert h[-1] == pytest.approx(-2.5 + 2 * math.pi) and np.all(np.diff(h) >= 0)
    a, b, first = r["state"]
    assert a == b == first


def test_instances_and_fmus_are_independent(built: Path) -> None:
    r = _scenario("independent", built)
    fmu, core = r["plants"]
    assert fmu == core
    assert fmu[-1][:12] != fmu[-1][12:]
    fmu, core = r["init"]  # read between fmi2EnterInitializationMode and ExitInitializationMode
    assert fmu == core
    assert fmu[12 + PLANT_NAMES.index("x_load")] == 0.3 != fmu[PLANT_NAMES.index("x_load")]


def test_bad_calls_give_fmi_statuses_and_messages(built: Path) -> None:
    r = _scenario("bad", built)
    p = r["plant"]
    # NaN, inf, h = 0, h < 0 -> discard; then OK; then h = NaN, t = NaN -> discard
    assert p["statuses"] == [2, 2, 2, 2, 0, 2, 2]
    assert p["before"] == p["after"]  # a refused step leaves the state intact
    assert p["final"] == p["ref"]
    msgs = [m[3] for m in p["logs"]]
    assert "u_x" in msgs[0] and "nan" in msgs[0] and "u_x" in msgs[1]
    assert all(m[2] == "logStatusDiscard" and m[1] == 2 for m in p["logs"])
    # invalid parameters: an Error message at initialisation, then every step discarded
    for key, var in (("L0", "'L0'"), ("Q", "'Q'"), ("Qneg", "'Q[2]'"), ("slot", "obstacle[1]")):
        assert r[key]["step"] == 2, key
        status, category, text = r[key]["logs"][0][1:]
        assert (status, category) == (3, "logStatusError") and var in text, (key, text)
    assert r["L0"]["exit_ok"]
    # wrong state
    assert r["early"]["step"] == 2 and r["early"]["ok"] == 0
    assert r["early"]["L"] == DEFAULT_PARAMETERS.L0  # parameter set after init ignored
    assert any("cannot be set after initialisation" in m[3] for m in r["early"]["logs"])
    assert r["frac"]["step"] == 2 and "multiple" in r["frac"]["logs"][0][3]
    assert r["planner_nan"]["step"] == 2 and "r[4]" in r["planner_nan"]["logs"][0][3]


def test_interfaces_doc_is_up_to_date() -> None:
    from crane_cosim.fmus.interfaces import INTERFACES, render

    assert INTERFACES.read_text(encoding="utf-8") == render(), (
        "run: python -m crane_cosim.fmus.interfaces"
    )


def test_changed_sources_get_new_module_names_and_both_load(built: Path, tmp_path: Path) -> None:
    """A rebuild with changed code must not silently run the old code in the same process."""
    src = tmp_path / "src"
    for pkg in ("crane_cosim", "crane_components", "fmus"):
        shutil.copytree(
            ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("build", "__pycache__")
        )
    params = src / "crane_components" / "params.py"
    text = params.read_text()
    assert "K_x: float = 0.2242" in text
    params.write_text(text.replace("K_x: float = 0.2242", "K_x: float = 0.3"))
    code = (
        "import sys; from pathlib import Path;"
        "from crane_cosim.fmus.build import build_fmu; build_fmu('CranePlant', Path(sys.argv[1]))"
    )
    p = subprocess.run(  # the copy first on the module path (cwd and PYTHONPATH)
        [sys.executable, "-c", code, str(tmp_path / "new")],
        cwd=src,
        env={**os.environ, "PYTHONPATH": str(src)},
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    old, new = built / "CranePlant.fmu", tmp_path / "new" / "CranePlant.fmu"
    assert read_model_description(str(old)).guid != read_model_description(str(new)).guid
    code = (
        "import sys, json; from tests.fmu_helpers.runner import Fmu; out = [];\n"
        "for i, path in enumerate(sys.argv[1:]):\n"
        "    f = Fmu(path, f'p{i}'); f.init(); f.set(u_x=1.0)\n"
        "    [f.step(0.1 * k, 0.1) for k in range(10)]\n"
        "    out.append(f.get('vx_t')[0])\n"
        "print(json.dumps(out))"
    )
    p = _run("-c", code, str(old), str(new))
    assert p.returncode == 0, p.stderr
    vx_old, vx_new = json.loads(p.stdout)
    decay = 1.0 - math.exp(-1.0 / DEFAULT_PARAMETERS.T_x)
    assert vx_old == pytest.approx(0.2242 * decay, abs=1e-12)
    assert vx_new == pytest.approx(0.3 * decay, abs=1e-12)


def test_a_later_instance_in_the_same_process_finds_every_planner_module(
    built: Path, tmp_path: Path
) -> None:
    """pythonfmu runs an FMU's sources in the host's interpreter, where its bundled package
    stays in ``sys.modules`` with the path of the folder it was first unpacked to. A second
    instance unpacked elsewhere after that folder is gone must still find every module its
    mode needs (here: the route mode and the escape search after a plain first instance)."""
    from tests.helpers import run_script, script_report

    script = """
        import json, shutil, sys, tempfile
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        fmu = sys.argv[1]
        md = read_model_description(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        steps = []
        for params in ({}, {"algorithm": 1}, {"escape": True}):
            d = extract(fmu, unzipdir=tempfile.mkdtemp())
            s = FMU2Slave(guid=md.guid, unzipDirectory=d,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            for name, value in params.items():
                if isinstance(value, bool):
                    s.setBoolean([vr[name]], [value])
                else:
                    s.setInteger([vr[name]], [value])
            s.exitInitializationMode()
            try:
                s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.05)
                steps.append("ok")
            except Exception as exc:  # fmi2Discard: the core could not be built
                steps.append(str(exc))
            s.terminate()
            s.freeInstance()
            shutil.rmtree(d, ignore_errors=True)  # the first unpacked folder is gone
        print(json.dumps(steps))
    """
    steps = script_report(run_script(tmp_path, script, built / "PathPlanner.fmu"))
    assert steps == ["ok", "ok", "ok"]
