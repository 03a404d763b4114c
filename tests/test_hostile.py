"""Hostile and careless inputs beyond the bad-input catalogue (issue 16, rows D1-D12).

Each row of ``docs/errors.md`` "Hostile input and faults" has a test here that
reproduces it through the command line (a subprocess, as a user runs it) and
checks the one line on stderr, the exit code and what is left on disk.
Oracles are independent of the code under test where one exists: libxml2's
own XML Schema validator for the number grammar, the zip file's own
directory for the sizes, the operating system for locks and signals.
"""

from __future__ import annotations

import errno
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
from crane_cosim.master.errors import EXIT_FAULT, EXIT_INPUT, ConfigError, MasterError
from crane_cosim.master.numbers import json_loads, xs_double, xs_int
from crane_cosim.master.ssp import MAX_TICK_COUNT, load_system
from fault_fmus.scenario import cli, error_line, fake_fmu, ssd_text, write_scenario
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree

ROOT = Path(__file__).resolve().parents[1]
PLANT = [
    ("u", "input", "Real", {"unit": "V"}),
    ("x", "output", "Real", {"unit": "m"}),
    ("L", "parameter", "Real", {"variability": "fixed", "min": "0.1", "max": "2.0"}),
    ("mode", "parameter", "Integer", {"variability": "fixed"}),
]
CTRL = [("x", "input", "Real", {"unit": "m"}), ("u", "output", "Real", {"unit": "V"})]


def two(tmp: Path, **kw) -> Path:
    """A valid two-FMU system of fake FMUs (validation only)."""
    fake_fmu(tmp / "sys" / "Plant.fmu", PLANT)
    fake_fmu(tmp / "sys" / "Ctrl.fmu", CTRL)
    conns = [("plant", "x", "ctrl", "x"), ("ctrl", "u", "plant", "u")]
    text = ssd_text({"plant": "Plant.fmu", "ctrl": "Ctrl.fmu"}, conns, **kw)
    return write_scenario(tmp / "sys", text)


def real(tmp: Path, fmu: Path, **kw) -> Path:
    """Two fault-injection FMUs (no fault) that really run: src.t_out -> f.u."""
    text = ssd_text({"src": str(fmu), "f": str(fmu)}, [("src", "t_out", "f", "u")], **kw)
    return write_scenario(tmp / "real", text)


def refused(tmp: Path, scenario: Path, *opts: str, command: str = "run") -> str:
    """Run the CLI, assert exit 2, one line, nothing run; return the line."""
    out = tmp / "out"
    r = cli(command, str(scenario), "--out", str(out), "--quiet", "--no-plots", *opts)
    assert r.returncode == EXIT_INPUT, r.stdout + r.stderr
    assert not (out / "results.csv").exists()
    return error_line(r, command)


# --------------------------------------------------------------------------- D1, D5: bounds


def test_d1_huge_stop_time_names_value_and_limit(tmp_path):
    line = refused(tmp_path, two(tmp_path), "--stop-time", "1e308")
    assert "--stop-time 1e+308" in line and str(MAX_TICK_COUNT) in line, line


def test_d1_huge_component_step_in_the_ssd(tmp_path):
    line = refused(tmp_path, two(tmp_path, steps={"ctrl": 1e308}))
    assert "'ctrl'" in line and "1e+308" in line and str(MAX_TICK_COUNT) in line, line


@pytest.mark.parametrize(
    ("kw", "opts", "words"),
    [
        ({"base": 1e308}, (), ("not a whole number of base steps 1e+308 s",)),
        ({}, ("--step", "1e308"), ("--step 1e+308", "not a whole number")),
        ({"start": -1e308, "stop": 1e308}, (), ("1e+308 s is 2.00e+309 base steps of 0.1 s",)),
    ],
    ids=["ssd-base-step", "option-step", "start-to-stop-overflows"],
)
def test_d1_other_huge_times(tmp_path, kw, opts, words):
    line = refused(tmp_path, two(tmp_path, **kw), *opts)
    for w in words:
        assert w in line, (w, line)


def test_d5_tiny_base_step_is_refused_by_a_bound(tmp_path, fault_fmu):
    folder = real(tmp_path, fault_fmu, stop=0.5, base=0.1)
    line = refused(tmp_path, folder, "--step", "1e-300")  # beyond any tick count
    assert "1e-300" in line and str(MAX_TICK_COUNT) in line, line
    # 0.5 s / 1e-9 s = 5e8 ticks: countable, but over the default bound of 1e8 ticks
    line = refused(tmp_path, folder, "--step", "1e-9")
    assert "base step 1e-09 s" in line and "500000000 ticks" in line, line
    assert "100000000" in line and "--limit ticks=" in line and "--no-limits" in line
    # lifting the tick bound leaves the step bound: 2 components x 5e8 steps > 4e8
    line = refused(tmp_path, folder, "--step", "1e-9", "--limit", "ticks=1e9")
    assert "1000000000 steps" in line and "--limit steps=" in line, line


def test_limits_are_lifted_on_purpose(tmp_path, fault_fmu):
    folder = real(tmp_path, fault_fmu, stop=0.5, base=0.1)  # 5 ticks, 6 rows
    line = refused(tmp_path, folder, "--limit", "ticks=4")
    assert "5 ticks" in line and "limit of 4" in line, line
    line = refused(tmp_path, folder, "--limit", "result_bytes=100")
    assert "result bytes" in line and "6 rows" in line and "limit of 100" in line, line
    for opts in (("--limit", "ticks=5"), ("--no-limits",)):
        r = cli("run", str(folder), "--out", str(tmp_path / "ok"), "--quiet", "--no-plots", *opts)
        assert r.returncode == 0, r.stderr
    line = refused(tmp_path, folder, "--limit", "ticks=1_0")
    assert "--limit ticks=1_0" in line, line


# --------------------------------------------------------------------------- D2, D3: parsers


def entity_ssd(tmp: Path, where: str) -> Path:
    folder = two(tmp)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text().replace(
        "?>\n", '?>\n<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY e "<x/>">]>\n', 1
    )
    ssd.write_text(text.replace(where, where + "&e;", 1))
    return folder


@pytest.mark.parametrize(
    "where", ["<ssd:Elements>", "<ssd:Connections>", "<ssd:Annotations>", "</ssd:System>"]
)
def test_d2_entity_in_element_only_content(tmp_path, where):
    folder = entity_ssd(tmp_path, where)
    line = refused(tmp_path, folder)
    assert "SystemStructure.ssd" in line and "&e;" in line, line
    r = cli("validate", str(folder))
    assert "Traceback" not in r.stderr and r.returncode >= 1
    assert any("&e;" in ln for ln in r.stdout.splitlines()), r.stdout


def schema_breaking_copy(fmu: Path, dest: Path) -> Path:
    """``fmu`` with an attribute the FMI 2.0 schema does not know on its root."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w") as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<fmiModelDescription", b'<fmiModelDescription bogus="1"', 1)
            out.writestr(info, data)
    return dest


def test_d3_swap_runs_the_validation_of_validate(tmp_path, fault_fmu):
    bad = schema_breaking_copy(fault_fmu, tmp_path / "Bad.fmu")
    r = cli("validate", str(bad))
    problems = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert r.returncode == len(problems) >= 1 and "bogus" in r.stdout, r.stdout
    line = refused(tmp_path, real(tmp_path, fault_fmu), "--swap", f"f={bad}")
    assert f"--swap f={bad} refused" in line and "bogus" in line, line


def test_d3_fmpy_errors_are_caught_where_raised(tmp_path, fault_fmu):
    from crane_cosim.master.engine.fmpy_slave import FmpySlave

    bad = schema_breaking_copy(fault_fmu, tmp_path / "Bad.fmu")
    with pytest.raises(ConfigError, match=r"cannot load modelDescription\.xml.*bogus"):
        FmpySlave(bad, "f")


# --------------------------------------------------------------------------- D10: numbers

_XSD = etree.XMLSchema(
    etree.XML(
        b'<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema"><xs:element name="v">'
        b'<xs:complexType><xs:attribute name="d" type="xs:double"/>'
        b'<xs:attribute name="i" type="xs:integer"/></xs:complexType></xs:element></xs:schema>'
    )
)


def libxml2_accepts(attr: str, text: str) -> bool:
    el = etree.Element("v")
    el.set(attr, text)
    return _XSD.validate(etree.ElementTree(el))


LEXICAL = st.text(alphabet="0123456789.eE+-_ \t\r\nINFNa", max_size=8) | st.sampled_from(
    ["1_0", "nan", "inf", "Infinity", "INF", "-INF", "+INF", "NaN", " 1.5 ", "1.", ".5", "٣"]
)


@settings(max_examples=400, deadline=None, derandomize=True, database=None)
@given(text=LEXICAL)
def test_d10_numbers_follow_the_xml_schema_grammar(text):
    """xs_double / xs_int accept exactly what libxml2's XML Schema validator accepts."""
    for attr, parse in (("d", xs_double), ("i", xs_int)):
        try:
            parse(text)
            ours = True
        except ValueError:
            ours = False
        # libxml2 also lets an empty exponent ("1e", "1e-") pass, which the grammar does not
        dangling = attr == "d" and re.search(r"[eE][+-]?$", text.strip(" \t\r\n")) is not None
        assert ours == (libxml2_accepts(attr, text) and not dangling), (attr, text)


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [  # our annotations are outside the SSP schema (xs:any): only the reader checks them
        ('baseStepSize="0.1"', 'baseStepSize="1_0"', ("baseStepSize='1_0'", "not a number")),
        ('baseStepSize="0.1"', 'baseStepSize="0x1"', ("baseStepSize='0x1'", "not a number")),
        ('stepSize="0.2"', 'stepSize=" 2e-1_0"', ("stepSize=' 2e-1_0'", "not a number")),
        ('<ssv:Real value="0.5"/>', '<ssv:Real value="1_0"/>', ("'1_0'",)),
        ('<ssv:Integer value="1"/>', '<ssv:Integer value="1_0"/>', ("'1_0'",)),
        ('<ssv:Real value="0.5"/>', '<ssv:Real value="nan"/>', ("'nan'",)),
    ],
)
def test_d10_python_literals_in_the_ssd_are_refused(tmp_path, old, new, words):
    folder = two(tmp_path, params={"plant": {"L": 0.5, "mode": 1}}, steps={"ctrl": 0.2})
    ssd = folder / "SystemStructure.ssd"
    assert old in ssd.read_text()
    ssd.write_text(ssd.read_text().replace(old, new, 1))
    line = refused(tmp_path, folder)
    for w in words:
        assert w in line, (w, line)


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        ("s.json", '{"timeout_s": NaN}', ("NaN is not a JSON number",)),
        ("s.json", '{"grid": {"plant.L0": {"linspace": ["1_0", 2, 3]}}}', ("'1_0'", "a number")),
        ("s.toml", 'timeout_s = "1_0"\n', ("timeout_s", "'1_0'", "a number")),
        ("s.toml", "[grid]\n'plant.L0' = {range = [1, 2.5]}\n", ("range", "an integer")),
    ],
)
def test_d10_sweep_numbers_follow_json_and_toml(tmp_path, name, text, words):
    from crane_cosim.app.sweep import load_sweep

    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError) as info:
        load_sweep(tmp_path / name)
    for w in words:
        assert w in str(info.value), (w, str(info.value))
    assert json_loads("[1e5, -0.5, 10]") == [1e5, -0.5, 10]


def test_toml_underscores_are_toml_numbers(tmp_path):
    """TOML itself allows 1_000 (an integer); it is the TOML grammar, not Python's."""
    from crane_cosim.app.sweep import load_sweep

    (tmp_path / "s.toml").write_text("timeout_s = 1_000\n")
    assert load_sweep(tmp_path / "s.toml").timeout_s == 1000.0


# --------------------------------------------------------------------------- D12: zip policy


def bomb(path: Path, size: int = 64 * 1024**2) -> Path:
    """A valid fake FMU plus one entry of ``size`` zero bytes (Deflate: ~1000:1)."""
    fake_fmu(path, PLANT)
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("resources/zeros.bin", "w", force_zip64=True) as fh:
            chunk = bytes(1024**2)
            for _ in range(size // len(chunk)):
                fh.write(chunk)
    return path


def test_d12_one_zip_policy_for_validate_run_and_ssp(tmp_path):
    folder = two(tmp_path)
    bomb(folder / "Plant.fmu")
    with zipfile.ZipFile(folder / "Plant.fmu") as zf:  # the oracle: the zip's own directory
        info = zf.getinfo("resources/zeros.bin")
        assert info.file_size / info.compress_size > 250
    r = cli("validate", str(folder / "Plant.fmu"))
    v_line = r.stdout.strip()
    assert r.returncode == 1 and "'resources/zeros.bin' expands" in v_line, r.stdout
    line = refused(tmp_path, folder)
    assert "Plant.fmu" in line and "'resources/zeros.bin' expands" in line, line
    # the same archive as an .ssp: the same words
    ssp = tmp_path / "bomb.ssp"
    shutil.copy(folder / "Plant.fmu", ssp)
    with zipfile.ZipFile(ssp, "a") as zf:
        zf.writestr("SystemStructure.ssd", (folder / "SystemStructure.ssd").read_text())
    with pytest.raises(MasterError, match=r"'resources/zeros\.bin' expands"):
        load_system(ssp)


def test_d12_too_many_entries(tmp_path, monkeypatch):
    import crane_cosim.master.safezip as safezip

    monkeypatch.setattr(safezip, "MAX_MEMBERS", 3)
    fmu = fake_fmu(tmp_path / "Many.fmu", PLANT, extra=[(f"r/{i}", b"x") for i in range(3)])
    from crane_cosim.master.fmucheck import fmu_problems

    (problem,) = fmu_problems(fmu)
    assert "4 entries" in problem and "limit of 3" in problem


def test_d12_hostile_zip_directories_give_one_problem(tmp_path):
    from crane_cosim.master.fmucheck import fmu_problems

    good = fake_fmu(tmp_path / "G.fmu", PLANT).read_bytes()
    for i, cut in enumerate((10, len(good) - 10, len(good) // 2)):
        p = tmp_path / f"b{i}.fmu"
        p.write_bytes(good[:cut] + io.BytesIO(os.urandom(16)).read())
        problems = fmu_problems(p)
        assert len(problems) >= 1 and all("\n" not in x for x in problems)


def test_summary_of_d_rows_is_documented():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "errors.md").read_text()
    for row in [f"D{i}" for i in range(1, 13)]:
        assert f"| {row} |" in doc, row


# --------------------------------------------------------------------------- D6, D8: signals, lock


def start_run(tmp: Path, scenario: Path, out: Path, *opts: str) -> subprocess.Popen:
    """A long run in its own process group (as ``timeout`` or a scheduler starts it)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp / "tmpdir")}
    (tmp / "tmpdir").mkdir(exist_ok=True)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "crane_cosim.app.cli",
            "run",
            str(scenario),
            "--out",
            str(out),
            "--quiet",
            "--no-plots",
            *opts,
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for_rows(path: Path, proc: subprocess.Popen, rows: int = 50, timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        if path.exists() and path.read_bytes().count(b"\n") > rows:
            return
        time.sleep(0.1)
    raise AssertionError(f"{path}: no rows after {timeout} s")


@pytest.mark.parametrize(
    ("sig", "isolate"),
    [(signal.SIGTERM, ()), (signal.SIGHUP, ("--isolate",)), (signal.SIGINT, ("--isolate=f",))],
    ids=["SIGTERM", "SIGHUP-isolated", "SIGINT-isolated"],
)
def test_d6_d8_signals_end_a_run_like_ctrl_c_and_the_folder_is_locked(
    tmp_path, fault_fmu, sig, isolate
):
    folder = real(tmp_path, fault_fmu, stop=2000.0, base=0.001)  # minutes of stepping
    out = tmp_path / "out"
    proc = start_run(tmp_path, folder, out, *isolate)
    try:
        wait_for_rows(out / "results.csv.part", proc)
        # D8: a second run into the same folder is refused, naming the holder
        r = cli("run", str(folder), "--out", str(out), "--quiet", "--no-plots")
        assert r.returncode == EXIT_INPUT
        line = error_line(r)
        assert f"output directory {out}" in line and f"PID {proc.pid}" in line, line
        os.killpg(proc.pid, sig)  # the whole group, as timeout(1) and terminals do
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if ln.strip()] == [
        f"crane-cosim run: interrupted by {sig.name}"
    ]
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "interrupted" and s["signal"] == sig.name
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) > 50 and rows[0].startswith("time,")
    assert not (out / "results.csv.part").exists()
    assert s["steps"] == len(rows) - 2  # every completed tick is on disk (rows: header + tick 0)
    assert list((tmp_path / "tmpdir").iterdir()) == []  # no crane-fmu-* / crane-iso-* left


# --------------------------------------------------------------------------- D7: I/O faults


class FullDisk(io.StringIO):
    """A text file that takes ``room`` characters, then fails as a full disk does."""

    def __init__(self, room: int) -> None:
        super().__init__()
        self.room = room

    def write(self, text: str) -> int:
        if self.tell() + len(text) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super().write(text)


def run_in_process(capsys, *args: str) -> tuple[int, str]:
    from crane_cosim.app.cli import main

    code = main(["run", *args, "--quiet"])
    return code, capsys.readouterr().err


def test_d7_disk_full_while_streaming_results(tmp_path, fault_fmu, monkeypatch, capsys):
    import crane_cosim.master.engine.observers as observers

    real_open = open
    monkeypatch.setattr(
        observers,
        "open",
        lambda p, *a, **k: FullDisk(500) if str(p).endswith(".part") else real_open(p, *a, **k),
        raising=False,
    )
    out = tmp_path / "out"
    code, err = run_in_process(
        capsys, str(real(tmp_path, fault_fmu, stop=5.0)), "--out", str(out), "--no-plots"
    )
    assert code == EXIT_FAULT, err
    (line,) = [ln for ln in err.splitlines() if "error:" in ln]
    assert str(out / "results.csv.part") in line and "No space left on device" in line, line
    assert "(ENOSPC)" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "error" and s["error_kind"] == "OutputError"
    assert not (out / "results.csv").exists()  # never a truncated results.csv


def test_d7_summary_and_figures_are_written_atomically(tmp_path, fault_fmu, monkeypatch, capsys):
    import crane_cosim.master.outdir as outdir

    real_open = open

    def failing(path, mode="r", *a, **k):
        if "summary.json" in str(path) and "w" in mode:
            fh = real_open(path, mode, *a, **k)
            fh.write(b'{"half": ')  # a partial write, then the disk is full
            fh.close()
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, mode, *a, **k)

    out = tmp_path / "out"
    scenario = real(tmp_path, fault_fmu, stop=0.5)
    code, _ = run_in_process(capsys, str(scenario), "--out", str(out), "--no-plots")
    assert code == 0
    before = (out / "summary.json").read_bytes()
    monkeypatch.setattr(outdir, "open", failing, raising=False)
    code, err = run_in_process(capsys, str(scenario), "--out", str(out), "--no-plots")
    assert code == EXIT_FAULT, err
    assert "summary.json" in err and "Read-only file system" in err and "Traceback" not in err
    # the earlier run's summary was removed before the rerun (D9), and no partial one exists
    assert not (out / "summary.json").exists() or (out / "summary.json").read_bytes() == before
    assert [p.name for p in out.iterdir() if p.name.endswith(".tmp")] == []


def test_d7_a_figure_cut_short_leaves_no_png(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from crane_cosim.master.errors import OutputError

    from crane_cosim.app.plots import save_figure

    fig = plt.figure()

    def half(self, fname, **kw):
        Path(fname).write_bytes(b"\x89PNG\r\n\x1a\n trunc")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(type(fig), "savefig", half)
    with pytest.raises(OutputError, match=r"swing\.png.*No space left"):
        save_figure(fig, tmp_path / "swing.png")
    plt.close(fig)
    assert list(tmp_path.iterdir()) == []


def test_d7_a_real_full_disk(tmp_path, fault_fmu):
    """A 256 kB tmpfs as --out (needs the right to mount; skipped otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True
        ).returncode
    ):
        pytest.skip("cannot mount a tmpfs here")
    try:
        r = cli(
            "run",
            str(real(tmp_path, fault_fmu, stop=20.0, base=0.001)),
            "--out",
            str(mnt / "out"),
            "--quiet",
            "--no-plots",
        )
        assert r.returncode == EXIT_FAULT, r.stderr
        line = error_line(r)
        assert str(mnt / "out") in line and "(ENOSPC)" in line, line
        assert not (mnt / "out" / "results.csv").exists()
        summary = mnt / "out" / "summary.json"
        assert not summary.exists() or json.loads(summary.read_text())["ended"] == "error"
        with pytest.raises(OSError, match="No space left"):  # fill the rest of the disk
            fd = os.open(mnt / "filler", os.O_WRONLY | os.O_CREAT)  # (may be full already)
            try:
                while True:
                    os.write(fd, bytes(4096))
            finally:
                os.close(fd)
        r = cli("run", str(tmp_path / "real"), "--out", str(mnt / "out2"), "--quiet")
        assert r.returncode == EXIT_FAULT, r.stderr  # a full disk is a fault, not bad input
        line = error_line(r)
        assert str(mnt / "out2") in line and "(ENOSPC)" in line, line
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


# --------------------------------------------------------------------------- D9: reruns


def test_d9_a_rerun_removes_what_the_earlier_run_wrote(tmp_path, fault_fmu):
    scenario = real(tmp_path, fault_fmu, stop=0.5)
    out = tmp_path / "out"
    r = cli("run", str(scenario), "--out", str(out), "--quiet", "--no-plots")
    assert r.returncode == 0, r.stderr
    manifest = json.loads((out / ".crane-cosim-files.json").read_text())
    assert {"results.csv", "summary.json"} <= set(manifest["files"])
    # an earlier run's figures (one listed in its manifest, one by the name a run uses)
    manifest["files"].append("extra_figure.png")
    (out / ".crane-cosim-files.json").write_text(json.dumps(manifest))
    for name in ("extra_figure.png", "swing.png"):
        (out / name).write_bytes(b"old")
    (out / "notes.txt").write_text("mine")  # not a run's file: kept
    r = cli("run", str(scenario), "--out", str(out), "--quiet", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert not (out / "extra_figure.png").exists() and not (out / "swing.png").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == {
        "results.csv",
        "summary.json",
        "notes.txt",
    }


# --------------------------------------------------------------------------- D4: planner grid


def paper_with(tmp: Path, build: Path, planner_params: dict[str, str]) -> Path:
    """The paper's 2-DOF scenario with extra planner parameters (``{name: ssv element}``)."""
    text = (ROOT / "scenarios" / "paper_2dof_case2" / "SystemStructure.ssd").read_text()
    text = text.replace('source="../../fmus/build/', f'source="{build}/')
    extra = "".join(
        f'<ssv:Parameter name="{k}">{v}</ssv:Parameter>' for k, v in planner_params.items()
    )
    anchor = '<ssv:Parameter name="x_g">'
    assert text.count(anchor) == 1
    return write_scenario(tmp / "paper", text.replace(anchor, extra + anchor))


def test_d4_tiny_planner_cell_is_refused_before_the_grid_is_built(tmp_path, built_fmus):
    from crane_cosim.crane_components.geometry import Workspace
    from crane_cosim.crane_components.grid import MAX_GRID_CELLS, check_grid_size

    ws = Workspace()
    cells = (ws.x_size / 1e-4) * (ws.y_size / 1e-4)  # the oracle: the workspace over the cell
    assert cells > MAX_GRID_CELLS
    folder = paper_with(tmp_path, built_fmus, {"cell": '<ssv:Real value="0.0001"/>'})
    out = tmp_path / "out"
    r = cli("run", str(folder), "--out", str(out), "--quiet", "--no-plots", timeout=300)
    assert r.returncode == EXIT_FAULT, r.stderr
    line = error_line(r)
    assert "'planner' at t=0 s" in line and "parameter 'cell' = 0.0001" in line, line
    assert f"{cells:.3g} cells" in line and f"max_grid_cells = {MAX_GRID_CELLS}" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "error" and s["failed_time_s"] == 0.0 and s["steps"] == 0
    # the paper's cell (24 x 15 cells) passes, and a documented parameter lifts the bound
    assert check_grid_size(ws, 0.05) == 24 * 15
    assert check_grid_size(ws, 1e-4, max_cells=1e8) == round(cells)
    with pytest.raises(ValueError, match="max_grid_cells = 10"):
        check_grid_size(ws, 0.05, max_cells=10)


# --------------------------------------------------------------------------- D11: messages


@pytest.mark.parametrize("fails", [True, False], ids=["error", "success"])
def test_d11_no_library_warning_before_the_error_line(monkeypatch, capsys, fails):
    import numpy as np

    import crane_cosim.app.run

    def noisy(path, opts, **kwargs):
        with np.errstate(divide="warn", invalid="warn"):
            x = np.float64(1.0) / np.zeros(1)  # numpy's RuntimeWarning, for real
            _ = np.zeros(1) / np.zeros(1)
        if fails:
            raise ConfigError(f"step {np.float64(0.5)!r} and {np.int64(3)!r}: {x[0]!r}")
        raise KeyboardInterrupt

    monkeypatch.setattr(crane_cosim.app.run, "run_scenario", noisy)
    from crane_cosim.app.cli import main

    code = main(["run", "x", "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if fails:
        assert code == EXIT_INPUT
        assert lines == ["crane-cosim run: error: step 0.5 and 3: inf"], err
    else:  # the command's own outcome line, then nothing numpy said is lost either
        assert lines == ["crane-cosim run: interrupted"], err
    assert "np.float64" not in err and "RuntimeWarning" not in err


def test_d11_warnings_are_shown_after_a_successful_command(monkeypatch, capsys):
    import numpy as np

    import crane_cosim.app.cli

    def ok(args):
        with np.errstate(divide="warn"):
            np.float64(1.0) / np.zeros(1)
        print("done")
        return 0

    monkeypatch.setattr(crane_cosim.app.cli, "_cmd_compare", ok)
    assert crane_cosim.app.cli.main(["compare", "x"]) == 0
    out = capsys.readouterr()
    assert out.out == "done\n"
    (line,) = out.err.splitlines()
    assert line.startswith("crane-cosim compare: warning: RuntimeWarning: divide by zero")


def test_d11_core_messages_print_plain_numbers():
    import numpy as np
    from crane_cosim.crane_components.errors import ParameterError

    assert str(ParameterError("L0", np.float64(-0.25), "must be > 0")) == (
        "parameter 'L0' = -0.25: must be > 0"
    )
    assert str(MasterError(f"x = {np.float32(2.5)!r}, n = {np.int64(7)!r}")) == "x = 2.5, n = 7"


def test_an_fmu_without_a_binary_for_this_platform_is_one_line(tmp_path):
    """Found by tests/test_fuzz.py: FMPy's plain Exception from loading the library."""
    from crane_cosim.master.engine.fmpy_slave import FmpySlave

    fmu = fake_fmu(
        tmp_path / "NoBinary.fmu",
        [("u", "input", "Real", {"start": "0"}), ("x", "output", "Real", {})],
    )
    with pytest.raises(ConfigError, match=r"'f': cannot load the FMU's binary: .*m\.so"):
        FmpySlave(fmu, "f")


def test_d12_the_run_opener_applies_the_policy_before_fmpy_reads(tmp_path):
    from crane_cosim.master.engine.fmpy_slave import FmpySlave

    with pytest.raises(ConfigError, match=r"'f': FMU entry 'resources/zeros\.bin' expands"):
        FmpySlave(bomb(tmp_path / "Bomb.fmu"), "f")


def test_d8_a_sweep_folder_in_use_names_the_holder(tmp_path):
    from crane_cosim.master.outdir import lock_folder

    from crane_cosim.app.sweep import _locked

    fd = lock_folder(tmp_path, ".sweep.lock", "sweep")
    try:
        with pytest.raises(ConfigError) as info, _locked(tmp_path):
            pass
        assert str(info.value) == (
            f"output directory {tmp_path}: in use by another sweep (PID {os.getpid()}); "
            "wait for it to end or choose another --out"
        )
    finally:
        os.close(fd)
    with _locked(tmp_path):  # free again
        pass


def test_d6_a_signal_is_acted_on_between_steps_a_second_one_at_once():
    from crane_cosim.master.errors import RunInterrupted
    from crane_cosim.master.outdir import check_stop, signals_interrupt

    before = signal.getsignal(signal.SIGTERM)
    reached = False
    with pytest.raises(RunInterrupted) as info, signals_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)  # recorded only: an FMU's code may be running
        time.sleep(0.05)
        reached = True
        check_stop()  # where the run loop acts on it
    assert reached and info.value.signum == signal.SIGTERM and info.value.signal == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) == before  # the old handler is back
    with pytest.raises(RunInterrupted) as info, signals_interrupt():
        os.kill(os.getpid(), signal.SIGHUP)
        os.kill(os.getpid(), signal.SIGHUP)  # a second signal: at once (a stuck FMU call)
        time.sleep(5)
        pytest.fail("the second signal did not interrupt")
    assert info.value.signum == signal.SIGHUP
    cleaned = False
    with pytest.raises(RunInterrupted), signals_interrupt():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        try:
            check_stop()
        finally:  # signals during the clean-up after the stop are ignored
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            cleaned = True
    assert cleaned
