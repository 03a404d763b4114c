"""Bad input: every case is refused through the CLI with one line, a non-zero code, no traceback.

Each case writes a scenario (hand-written SSD text; FMUs are zips holding only a
``modelDescription.xml`` where validation is all that runs, the pythonfmu
fault-injection FMU where the engine has to be built) and runs ``crane-cosim
run`` in a subprocess. The expected words of each message (file, component,
variable) come from the case, not from the code under test. ``docs/errors.md``
catalogues the same messages. The property tests at the end generate broken
SSD files and parameter sets: the API either runs or raises a MasterError.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
from crane_cosim.master.errors import EXIT_INPUT, MasterError
from crane_cosim.master.run import RunOptions
from crane_cosim.master.ssp import load_system, open_system
from fault_fmus.scenario import cli, error_line, fake_fmu, ssd_text, write_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crane_cosim.app.run import run_scenario

# a plant-like and a controller-like fake FMU
PLANT = [
    ("u", "input", "Real", {"unit": "V"}),
    ("x", "output", "Real", {"unit": "m"}),
    ("x2", "output", "Real", {"unit": "m"}),
    ("n", "output", "Integer", {}),
    ("L", "parameter", "Real", {"variability": "fixed", "min": "0.1", "max": "2.0"}),
    ("mode", "parameter", "Integer", {"variability": "fixed", "min": "0", "max": "3"}),
]
CTRL = [
    ("x", "input", "Real", {"unit": "m"}),
    ("k", "input", "Integer", {}),
    ("xmm", "input", "Real", {"unit": "mm"}),
    ("u", "output", "Real", {"unit": "V"}),
]


def two(tmp: Path, conns=(("plant", "x", "ctrl", "x"), ("ctrl", "u", "plant", "u")), **kw) -> Path:
    """A valid two-FMU system (unless ``kw`` / ``conns`` break it); returns the folder."""
    fake_fmu(tmp / "sys" / "Plant.fmu", PLANT)
    fake_fmu(tmp / "sys" / "Ctrl.fmu", CTRL)
    text = ssd_text({"plant": "Plant.fmu", "ctrl": "Ctrl.fmu"}, list(conns), **kw)
    return write_scenario(tmp / "sys", text)


def with_plant(tmp: Path, make: Callable[[Path], None]) -> Path:
    """The two-FMU system with Plant.fmu replaced by what ``make(path)`` writes."""
    folder = two(tmp)
    (folder / "Plant.fmu").unlink()
    make(folder / "Plant.fmu")
    return folder


def zip_with(entries: list[tuple[str, bytes]], symlink: str | None = None):
    """A maker of a valid fake FMU with extra (unsafe) entries added."""

    def make(path: Path) -> None:
        fake_fmu(path, PLANT, extra=entries)
        if symlink:
            with zipfile.ZipFile(path, "a") as zf:
                info = zipfile.ZipInfo(symlink)
                info.external_attr = 0o120777 << 16
                zf.writestr(info, "/etc/passwd")

    return make


def truncated(path: Path) -> None:
    fake_fmu(path, PLANT, extra=[("binaries/linux64/m.so", os.urandom(4000))])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def bad_md(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'><Model")


def unparsable_ssd(tmp: Path) -> Path:
    return write_scenario(tmp / "sys", "<ssd:SystemStructureDescription><unclosed>")


def ssp_with_escape(tmp: Path) -> Path:
    archive = tmp / "evil.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd_text({"a": "resources/A.fmu"}))
        zf.writestr("../escaped.txt", "x")
    return archive


def schema_invalid(tmp: Path) -> Path:
    # no version attribute on the root: the reader copes, the SSP 1.0 schema does not
    return two(tmp, version=None)


# (id, scenario builder, extra CLI options, words the one-line message must hold)
CASES: list[tuple[str, Callable[[Path], Path], tuple[str, ...], tuple[str, ...]]] = [
    ("missing-scenario", lambda t: t / "nowhere.ssd", (), ("nowhere.ssd", "no such file")),
    ("unreadable-scenario", lambda t: Path("/proc/self/mem"), (), ("/proc/self/mem", "cannot")),
    ("malformed-xml", unparsable_ssd, (), ("SystemStructure.ssd", "not well-formed XML")),
    ("schema", schema_invalid, (), ("SystemStructure.ssd:", "SSP 1.0 schema", "'version'")),
    ("ssp-escape", ssp_with_escape, (), ("evil.ssp", "'../escaped.txt'", "escapes")),
    (
        "missing-fmu",
        lambda t: with_plant(t, lambda p: None),
        (),
        ("Plant.fmu", "'plant'", "FMU not found"),
    ),
    (
        "fmu-not-zip",
        lambda t: with_plant(t, lambda p: p.write_bytes(b"MZ not a zip")),
        (),
        ("Plant.fmu", "'plant'", "not a zip archive"),
    ),
    ("fmu-truncated", lambda t: with_plant(t, truncated), (), ("Plant.fmu", "'plant'", "trunc")),
    (
        "fmu-dotdot",
        lambda t: with_plant(t, zip_with([("../../evil.so", b"x")])),
        (),
        ("Plant.fmu", "'plant'", "'../../evil.so'", "escapes"),
    ),
    (
        "fmu-absolute",
        lambda t: with_plant(t, zip_with([("/tmp/evil.so", b"x")])),
        (),
        ("Plant.fmu", "'/tmp/evil.so'", "escapes"),
    ),
    (
        "fmu-symlink",
        lambda t: with_plant(t, zip_with([], symlink="binaries/link")),
        (),
        ("Plant.fmu", "'binaries/link'", "symbolic link"),
    ),
    (
        "md-unparsable",
        lambda t: with_plant(t, bad_md),
        (),
        ("Plant.fmu", "'plant'", "modelDescription.xml"),
    ),
    (
        "fmi-1.0",
        lambda t: with_plant(t, lambda p: fake_fmu(p, PLANT, version="1.0")),
        (),
        ("Plant.fmu", "'plant'", "FMI version '1.0'"),
    ),
    (
        "fmi-4.0",
        lambda t: with_plant(t, lambda p: fake_fmu(p, PLANT, version="4.0")),
        (),
        ("Plant.fmu", "'plant'", "FMI version '4.0'"),
    ),
    (
        "model-exchange",
        lambda t: with_plant(t, lambda p: fake_fmu(p, PLANT, cosim=False)),
        (),
        ("Plant.fmu", "'plant'", "co-simulation"),
    ),
    (
        "unknown-component",
        lambda t: two(t, conns=[("plant", "x", "ghost", "x")]),
        (),
        ("SystemStructure.ssd", "'ghost'"),
    ),
    (
        "unknown-variable",
        lambda t: two(t, conns=[("plant", "x", "ctrl", "nope")]),
        (),
        ("'ctrl'", "'nope'", "Ctrl.fmu"),
    ),
    (
        "type-mismatch",
        lambda t: two(t, conns=[("plant", "x", "ctrl", "k")]),
        (),
        ("type mismatch Real -> Integer", "'ctrl'", "'k'"),
    ),
    (
        "causality-mismatch",
        lambda t: two(t, conns=[("ctrl", "x", "plant", "u")]),
        (),
        ("'ctrl'", "'x'", "causality 'input'", "'output'"),
    ),
    (
        "unit-mismatch",
        lambda t: two(t, conns=[("plant", "x", "ctrl", "xmm")]),
        (),
        ("unit mismatch 'm' -> 'mm'", "'ctrl'", "'xmm'"),
    ),
    (
        "two-sources",
        lambda t: two(t, conns=[("plant", "x", "ctrl", "x"), ("plant", "x2", "ctrl", "x")]),
        (),
        ("'ctrl'", "'x'", "2 sources"),
    ),
    (
        "param-wrong-type",
        lambda t: two(t, params={"plant": {"L": "long"}}),
        (),
        ("'plant'", "'L'", "String value 'long' for a Real variable"),
    ),
    (
        "param-above-max",
        lambda t: two(t, params={"plant": {"L": 5.0}}),
        (),
        ("'plant'", "'L'", "above the variable's max 2.0"),
    ),
    (
        "param-below-min",
        lambda t: two(t, params={"plant": {"mode": -1}}),
        (),
        ("'plant'", "'mode'", "below the variable's min 0.0"),
    ),
    (
        "step-not-multiple",
        lambda t: two(t, steps={"ctrl": 0.15}),
        (),
        ("'ctrl'", "0.15", "not an integer multiple of the base step 0.1"),
    ),
    (
        "stop-before-start",
        lambda t: two(t, start=1.0, stop=0.5),
        (),
        ("SystemStructure.ssd", "stop time 0.5 s is not after start time 1.0 s"),
    ),
    ("stop-option-before-start", two, ("--stop-time", "-1"), ("--stop-time -1.0", "not after")),
    ("zero-step", two, ("--step", "0"), ("--step 0.0", "must be > 0")),
    ("negative-step", two, ("--step", "-0.1"), ("--step -0.1", "must be > 0")),
    (
        "zero-component-step",
        lambda t: two(t, steps={"ctrl": 0.0}),
        (),
        ("'ctrl'", "step size 0.0 s must be finite and > 0"),
    ),
    ("isolate-unknown", two, ("--isolate=ghost",), ("--isolate ghost", "'ghost'")),
    ("step-timeout-zero", two, ("--step-timeout", "0"), ("--step-timeout", "> 0")),
]


@pytest.mark.parametrize(
    ("build", "opts", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, build, opts, words):
    scenario = build(tmp_path)
    out = tmp_path / "out"
    r = cli("run", str(scenario), "--out", str(out), "--quiet", "--no-plots", *opts)
    assert r.returncode == EXIT_INPUT, r.stdout + r.stderr
    line = error_line(r)
    for w in words:
        assert w in line, (w, line)
    assert not (out / "results.csv").exists()  # nothing ran


@pytest.mark.parametrize(
    "where",
    [
        pytest.param(lambda t: t / "file" / "out", id="under-a-file"),
        pytest.param(lambda t: Path("/proc/crane-cosim-out"), id="proc"),
    ],
)
def test_unwritable_output_directory(tmp_path, where):
    (tmp_path / "file").write_text("")
    out = where(tmp_path)
    r = cli("run", str(two(tmp_path)), "--out", str(out), "--quiet")
    assert r.returncode == EXIT_INPUT
    line = error_line(r)
    assert f"output directory {out}" in line and "cannot be written" in line


def loop(tmp: Path, fmu: Path) -> Path:
    text = ssd_text(
        {"a": str(fmu), "b": str(fmu)},
        [("a", "y", "b", "u"), ("b", "y", "a", "u")],
        algorithm="gauss-seidel",
    )
    return write_scenario(tmp / "loop", text)


def test_algebraic_loop_strict_order(tmp_path, fault_fmu):
    """y = u on both sides, feedthrough undeclared: Gauss-Seidel cannot order the loop."""
    folder = loop(tmp_path, fault_fmu)
    out = tmp_path / "out"
    tmpdir = tmp_path / "tmpdir"
    r = cli("run", str(folder), "--out", str(out), "--quiet", "--strict-order", tmpdir=tmpdir)
    assert r.returncode == EXIT_INPUT, r.stderr
    line = error_line(r)
    assert "'a'" in line and "'b'" in line and "strict" in line
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "error" and "strict" in s["error"] and s["failed_component"] is None
    assert list(tmpdir.iterdir()) == []  # the instantiated FMUs were freed
    # without --strict-order the loop is cut (one step of delay) and the run completes
    r = cli("run", str(folder), "--out", str(out), "--quiet", "--no-plots")
    assert r.returncode == 0, r.stderr


def test_validate_lists_each_problem_once(tmp_path):
    folder = two(tmp_path, conns=[("plant", "x", "ctrl", "nope"), ("plant", "x", "ctrl", "k")])
    r = cli("validate", str(folder))
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert r.returncode == len(lines) == 2, r.stdout
    assert any("'nope'" in ln for ln in lines) and any("type mismatch" in ln for ln in lines)


# ---------------------------------------------------------------------------
# property-based: broken SSD text and parameter sets -> run or MasterError, nothing else
# ---------------------------------------------------------------------------
MUTATIONS = [
    ("stopTime=", "stopTime=x"),
    ('baseStepSize="0.1"', 'baseStepSize="-1"'),
    ('baseStepSize="0.1"', 'baseStepSize="nan"'),
    ('startConnector="t_out"', 'startConnector="u"'),
    ('endConnector="u"', 'endConnector=""'),
    ('name="f"', 'name="src"'),
    ("<ssd:Connections>", ""),
    ("</ssd:Elements>", ""),
    ('version="1.0" name="t"', 'name="t"'),
    ("application/x-fmu-sharedlibrary", "application/x-ssp-package"),
    ('algorithm="jacobi"', 'algorithm="newton"'),
    ("<ssv:Integer", "<ssv:Real"),
    ('<ssv:Real value="0.3"/>', '<ssv:String value="0.3"/>'),
]


@pytest.fixture(scope="module")
def base_ssd(fault_fmu) -> str:
    return ssd_text(
        {"src": str(fault_fmu), "f": str(fault_fmu)},
        [("src", "t_out", "f", "u")],
        params={"f": {"fault": 0, "fault_time": 0.3}},
        stop=0.2,
    )


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    cuts=st.lists(st.sampled_from(range(len(MUTATIONS))), max_size=3, unique=True),
    chop=st.one_of(st.none(), st.integers(min_value=0, max_value=2000)),
)
def test_broken_ssd_runs_or_refuses(tmp_path_factory, base_ssd, cuts, chop):
    text = base_ssd
    for i in cuts:
        old, new = MUTATIONS[i]
        text = text.replace(old, new, 1)
    if chop is not None:
        text = text[:chop]
    folder = write_scenario(tmp_path_factory.mktemp("h"), text)
    try:
        report = run_scenario(
            folder, RunOptions(out_dir=folder / "out", progress=False, plots=False)
        )
    except MasterError as exc:
        assert "\n" not in str(exc)
        return
    assert report.summary["ended"] in ("completed", "error")
    if report.error is not None:
        assert isinstance(report.error, MasterError)


VALUES = st.one_of(
    st.integers(min_value=-(2**40), max_value=2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(alphabet="ab1.e-", max_size=4),
)


@settings(max_examples=60, deadline=None)
@given(
    params=st.dictionaries(
        st.sampled_from(["L", "mode", "u", "x", "nope"]), VALUES, min_size=1, max_size=3
    )
)
def test_random_parameter_sets_validate_or_refuse(tmp_path_factory, params):
    """Only values of the variable's type, within min/max, on settable variables pass."""
    tmp = tmp_path_factory.mktemp("p")
    folder = two(tmp, params={"plant": params})
    try:
        with open_system(folder):
            pass
    except MasterError as exc:
        assert "\n" not in str(exc)
        return
    for name, v in params.items():
        assert name in ("L", "mode", "u")
        assert not isinstance(v, bool | str)
        if name == "mode":  # Integer in [0, 3]
            assert isinstance(v, int) and 0 <= v <= 3
        else:  # Real (an integer value is taken as a Real), finite, L within [0.1, 2]
            assert math.isfinite(v)
            assert name != "L" or 0.1 <= v <= 2.0


def test_no_extraction_folder_is_left_by_a_refused_archive(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path / "t"))
    (tmp_path / "t").mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    with pytest.raises(MasterError):
        load_system(ssp_with_escape(tmp_path))
    assert list((tmp_path / "t").iterdir()) == []
    shutil.rmtree(tmp_path / "t")


def test_validate_refuses_an_fmu_with_unsafe_entries(tmp_path):
    fmu = tmp_path / "Evil.fmu"
    zip_with([("../../evil.so", b"x")])(fmu)
    r = cli("validate", str(fmu))
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert r.returncode == len(lines) == 1, r.stdout + r.stderr
    assert "Evil.fmu" in lines[0] and "'../../evil.so'" in lines[0] and "escapes" in lines[0]
