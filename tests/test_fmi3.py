"""FMI 3.0: the four blocks built through pythonfmu3, run by our master alone and
mixed with FMI 2.0 blocks, and cross-checked (Ecos runs them, libcosim is skipped).

The FMI 3.0 build is compared with the FMI 2.0 build (an independent writer of
the same declarations); the runs compare FMI 3.0 results with FMI 2.0 results of
the same scenario. Builds and runs happen in subprocesses (pythonfmu module
names: a rebuilt FMU must not meet its old code in one process).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from crane_cosim.master.engine.fmpy_slave3 import Fmpy3Slave, fmi_version, open_fmu_slave
from crane_cosim.master.errors import EXIT_NO_SUCCESS, EXIT_OK, FmuError
from crane_cosim.master.othertools import tool_missing
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from crane_cosim.app.crosscheck import crosscheck, fmi2_only_skips, format_table
from tests.helpers import ROOT, SCENARIO

BUILD3 = ROOT / "fmus" / "build" / "fmi3"
NAMES = ("CranePlant", "UltrasonicSensor", "PathPlanner", "AntiSwayController")
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _python(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="session")
def built_fmus3(built_fmus: Path, build_once_per_run) -> Path:
    """The FMI 3.0 build in ``fmus/build/fmi3`` (next to the FMI 2.0 build), in a
    subprocess, once per run under a lock (pytest-xdist workers share the folder)."""
    cmd = [sys.executable, "-m", "crane_cosim.app.cli", "build", "--fmi", "3"]
    build_once_per_run(BUILD3, cmd)  # (it checks the exit code)
    for n in NAMES:
        assert (BUILD3 / f"{n}.fmu").is_file()
    return BUILD3


def _ssd3(tmp_path: Path) -> Path:
    """The paper scenario pointing at the FMI 3.0 FMUs (absolute paths)."""
    text = (SCENARIO / "SystemStructure.ssd").read_text(encoding="utf-8")
    text = text.replace('source="../../fmus/build/', f'source="{BUILD3.as_posix()}/')
    assert text.count(BUILD3.as_posix()) == 4
    path = tmp_path / "paper_fmi3.ssd"
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------------ the build


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_fmus_pass_fmpy_validation_and_the_fmi3_schema(built_fmus3, name):
    fmu = built_fmus3 / f"{name}.fmu"
    assert validate_fmu(str(fmu)) == []  # FMPy's checks + the FMI 3.0 XSD it ships
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    assert md.coSimulation.modelIdentifier == name
    with zipfile.ZipFile(fmu) as zf:
        assert f"binaries/x86_64-linux/{name}.so" in zf.namelist()
        module = zf.read("resources/slavemodule.txt").decode()
    assert module.startswith(f"{name.lower()}3_")  # unique to the FMI 3.0 build


_FMUTOOL = shutil.which("fmutool", path=str(Path(sys.executable).parent))


@pytest.mark.skipif(_FMUTOOL is None, reason="fmu-manipulation-toolbox not installed")
def test_fmutool_finds_the_fmi3_fmus_compliant(built_fmus3):
    for name in NAMES:
        p = subprocess.run(
            [_FMUTOOL, "-input", str(built_fmus3 / f"{name}.fmu"), "-check"],
            capture_output=True,
            text=True,
            timeout=300,
        )
        text = p.stdout + p.stderr
        assert p.returncode == 0, text
        assert "compliant with FMI-3.0" in text and "No semantic error" in text, text
        assert not re.search(r"WARNING|ERROR", text), text


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_variables_are_those_of_the_fmi2_build(built_fmus, built_fmus3, name):
    v2 = {v.name: v for v in read_model_description(str(built_fmus / f"{name}.fmu")).modelVariables}
    md3 = read_model_description(str(built_fmus3 / f"{name}.fmu"))
    v3 = {v.name: v for v in md3.modelVariables}
    (independent,) = [v for v in v3.values() if v.causality == "independent"]
    assert independent.name == "time" and independent.type == "Float64"
    assert set(v3) - {"time"} == set(v2)
    for n, a in v2.items():
        b = v3[n]
        assert b.type == _FMI3_TYPE[a.type], n
        assert (b.valueReference, b.causality, b.variability) == (
            a.valueReference,
            a.causality,
            a.variability,
        ), n
        assert (b.initial or None) == (a.initial or None), n
        assert (getattr(b, "unit", None) or None) == (getattr(a, "unit", None) or None), n
        assert (b.start is None) == (a.start is None), n
        if a.start is not None:
            cast = {"Real": float, "Integer": int}.get(a.type, lambda s: s in ("true", "1", True))
            assert cast(b.start) == cast(a.start), n
    outs2 = sorted(u.variable.name for u in read_model_description(
        str(built_fmus / f"{name}.fmu")).outputs)  # fmt: skip
    assert sorted(u.variable.name for u in md3.outputs) == outs2
    assert all(u.dependencies == [] for u in md3.outputs)  # no direct feed-through


def test_fmi3_build_is_reproducible(built_fmus3, tmp_path):
    code = (
        "from crane_cosim.fmus.build3 import build_fmu3;"
        f"build_fmu3('CranePlant', {str(tmp_path)!r})"
    )
    r = _python("-c", code)
    assert r.returncode == 0, r.stderr
    fmu = "CranePlant.fmu"
    assert (tmp_path / fmu).read_bytes() == (built_fmus3 / fmu).read_bytes()


def test_fmi_version_is_read_without_loading(built_fmus, built_fmus3, tmp_path):
    assert fmi_version(built_fmus3 / "CranePlant.fmu") == "3.0"
    assert fmi_version(built_fmus / "CranePlant.fmu") == "2.0"
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    assert fmi_version(junk) is None


# ------------------------------------------------------------------- the master


def _run(scenario: Path, out: Path, *extra: str) -> bytes:
    r = _python(
        "-m", "crane_cosim.app.cli", "run", str(scenario), "--stop-time", "0.2",
        "--out", str(out), "--quiet", "--no-plots", *extra,
    )  # fmt: skip
    # a 0.2 s run completes without reaching the goal: exit code 3 (EXIT_NO_SUCCESS)
    assert r.returncode in (EXIT_OK, EXIT_NO_SUCCESS), r.stdout + r.stderr
    assert "ended: completed" in r.stdout
    return (out / "results.csv").read_bytes()


def test_paper_run_with_fmi3_blocks_equals_fmi2_run_alone_and_mixed(built_fmus3, tmp_path):
    fmi2 = _run(SCENARIO, tmp_path / "fmi2")
    fmi3 = _run(_ssd3(tmp_path), tmp_path / "fmi3")
    mixed = _run(
        SCENARIO,
        tmp_path / "mixed",
        "--swap",
        f"plant={BUILD3 / 'CranePlant.fmu'}",
        "--swap",
        f"planner={BUILD3 / 'PathPlanner.fmu'}",
        "--isolate=plant",  # the FMI 3.0 plant in a child process
    )
    rows = fmi2.splitlines()
    assert len(rows) == 202 and rows[1] != rows[-1]  # ticks 0..200, and the system moved
    assert fmi3 == fmi2  # bit-identical
    assert mixed == fmi2


def test_fmi3_slave_discards_a_nan_input_and_keeps_going(built_fmus3):
    fmu = built_fmus3 / "CranePlant.fmu"
    slave = open_fmu_slave(fmu, "plant")
    try:
        assert isinstance(slave, Fmpy3Slave)
        v = slave.variables
        assert v["u_x"].kind == "real" and v["linear"].kind == "boolean"
        slave.setup(0.0, 1.0)
        slave.set_values("boolean", [v["linear"].reference], [True])
        slave.enter_initialization()
        slave.exit_initialization()
        ux, x = v["u_x"].reference, v["vx_t"].reference
        slave.set_values("real", [ux], [float("nan")])
        with pytest.raises(FmuError) as err:
            slave.do_step(0.0, 1e-3)
        assert err.value.status == "fmi3Discard" and err.value.call == "fmi3DoStep"
        assert "u_x" in err.value.log
        slave.set_values("real", [ux], [1.0])
        assert slave.do_step(0.0, 1e-3) == 0  # the state was left as it was: go on
        assert slave.get_values("real", [x])[0] > 0.0
        assert slave.get_values("real", [1_000_000])[0] == pytest.approx(1e-3)  # time
    finally:
        slave.free()


def test_fmi3_state_get_set_and_serialize_restore_exactly(built_fmus3, tmp_path):
    """canGetAndSetFMUState / canSerializeFMUState, through FMPy's FMU3Slave."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    fmu = str(built_fmus3 / "CranePlant.fmu")
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(fmu, str(tmp_path / "x")),
        modelIdentifier="CranePlant",
        instanceName="p",
    )
    s.instantiate(loggingOn=True)
    try:
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.setFloat64([vr["u_x"]], [2.0])
        for n in range(10):
            s.doStep(n * 1e-3, 1e-3)
        state = s.getFMUState()
        data = s.serializeFMUState(state)

        def twenty_more() -> list[float]:
            for n in range(10, 30):
                s.doStep(n * 1e-3, 1e-3)
            return s.getFloat64([vr["x_t"], vr["vx_t"], vr["alpha"]])

        first = twenty_more()
        s.setFMUState(state)
        again = twenty_more()
        s.setFMUState(s.deserializeFMUState(data))
        thawed = twenty_more()
        assert first[1] > 0.0 and first == again == thawed
        s.terminate()
    finally:
        s.freeInstance()


def test_fmi3_slave_refuses_bad_archives_in_one_line(built_fmus, built_fmus3, tmp_path):
    from crane_cosim.master.errors import ConfigError

    with pytest.raises(ConfigError, match=r"'p' is not an FMI 3\.0 co-simulation FMU"):
        Fmpy3Slave(built_fmus / "CranePlant.fmu", "p")  # an FMI 2.0 archive
    stripped = tmp_path / "NoBinary.fmu"
    with (
        zipfile.ZipFile(built_fmus3 / "CranePlant.fmu") as src,
        zipfile.ZipFile(stripped, "w") as dst,
    ):
        for info in src.infolist():
            if not info.filename.startswith("binaries/"):
                dst.writestr(info, src.read(info))
    with pytest.raises(ConfigError, match=r"'p': cannot load the FMU's binary: .*CranePlant\.so"):
        open_fmu_slave(stripped, "p")


def test_engine_tolerates_fmi3_discard_with_continue_and_stops_without(built_fmus3):
    """A NaN voltage from a mock controller: each plant step is discarded (fmi3Discard)."""
    from crane_cosim.master.engine import Execution
    from crane_cosim.master.engine.slave import MockSlave
    from crane_cosim.master.system import Connection

    def system(on_discard: str) -> Execution:
        nan = MockSlave("ctrl", outputs={"u": float("nan")})
        plant = open_fmu_slave(built_fmus3 / "CranePlant.fmu", "plant")
        link = Connection("ctrl", "u", "plant", "u_x")
        return Execution(
            [nan, plant], [link], stop_time=0.005, base_step=1e-3, on_discard=on_discard
        )

    with system("continue") as ex:
        result = ex.run()
    assert result.components["plant"].discards == 5 and result.ticks == 5
    with system("stop") as ex, pytest.raises(FmuError) as err:
        ex.run()
    assert err.value.status == "fmi3Discard" and err.value.component == "plant"
    assert ex.tick == 0


def test_fmi3_status_names_and_fatal(built_fmus3):
    slave = Fmpy3Slave(built_fmus3 / "CranePlant.fmu", "plant")
    try:
        names = [slave._failed(code, "fmi3DoStep").status for code in (2, 3)]
        assert names == ["fmi3Discard", "fmi3Error"] and not slave._fatal
        assert slave._failed(4, "fmi3DoStep").status == "fmi3Fatal" and slave._fatal
    finally:
        slave._fatal = False  # (a real fatal leaks the instance; this one is healthy)
        slave.free()
    assert slave.unzip_directory is None


def test_conformance_kit_passes_the_fmi3_plant(built_fmus3):
    r = _python(
        "-m", "crane_cosim.app.cli", "conformance", "CranePlant",
        str(built_fmus3 / "CranePlant.fmu"),
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().splitlines()[-1].startswith("PASS CranePlant")


# ------------------------------------------------------------------ the cross-check


def test_fmi2_only_tools_are_skipped_for_fmi3_components(built_fmus, built_fmus3):
    from crane_cosim.master.ssp import open_system

    swap = [f"controller={BUILD3 / 'AntiSwayController.fmu'}"]
    with open_system(SCENARIO, swaps=swap) as loaded:
        skips = fmi2_only_skips(loaded.spec, ["ours", "libcosim", "ecos"])
    assert list(skips) == ["libcosim"] and "controller" in skips["libcosim"]
    with open_system(SCENARIO) as loaded:
        assert fmi2_only_skips(loaded.spec, ["ours", "libcosim"]) == {}


def test_crosscheck_runs_fmi3_in_ecos_and_skips_libcosim_in_one_line(built_fmus3, tmp_path):
    tools = ["ours", "libcosim"]
    if not tool_missing("ecos"):
        tools.append("ecos")
    rep = crosscheck(_ssd3(tmp_path), tools=tools, stop_time=0.1, out_dir=tmp_path / "xc")
    table = format_table(rep)
    assert rep.passed, rep.failures
    assert "libcosim" in rep.skipped and "libcosim" not in rep.runs
    lines = [line for line in table.splitlines() if line.startswith("libcosim: skipped:")]
    assert len(lines) == 1 and "FMI 3.0" in lines[0]
    if "ecos" in tools:
        eco = [c for c in rep.comparisons if c.tool == "ecos"]
        assert eco and all(c.passed for c in eco)
