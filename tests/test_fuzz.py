"""Fuzz tests of the two readers of foreign files: the SSD reader and the FMU opener.

A fixed budget of generated inputs per reader (:data:`BUDGET`, derandomized so
that every run of the suite tries the same inputs): mutations of a valid
file (byte flips, insertions, deletions, truncations, hostile zip entries,
hostile numbers and entity declarations). The property: the reader returns
or raises one of the project's own errors (:class:`~crane_cosim.master.errors.MasterError`),
whose message is one line; nothing else escapes.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest
from crane_cosim.master.errors import MasterError
from crane_cosim.master.fmucheck import fmu_problems
from crane_cosim.master.ssp import load_system
from crane_cosim.master.ssp.validate import _read_md
from fault_fmus.scenario import fake_fmu, ssd_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# the generator writes archives with duplicate names on purpose
pytestmark = pytest.mark.filterwarnings("ignore:Duplicate name:UserWarning")

#: Generated inputs per reader (the issue asks for at least 2,000).
BUDGET = 2000
FUZZ = settings(
    max_examples=BUDGET,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)

VARS = [  # valid for FMPy's own checks, so that the opener gets as far as the binary
    ("u", "input", "Real", {"start": "0"}),
    ("x", "output", "Real", {}),
    ("L", "parameter", "Real", {"variability": "fixed", "start": "0.5", "min": "0.1"}),
    ("n", "parameter", "Integer", {"variability": "fixed", "start": "1"}),
]
TOKENS = [
    "1_0",
    "nan",
    "NaN",
    "INF",
    "-INF",
    "1e308",
    "1e-300",
    "0x10",
    "",
    " ",
    "\u0663",
    "-0",
    "&e;",
    "&#0;",
    "<",
    ">",
    '"',
    "'",
    "]]>",
    "<!--",
    "<?x?>",
    "\x00",
    "\ufffd",
    "1e",
    '<!DOCTYPE a [<!ENTITY e "x">]>',
    '<!ENTITY e SYSTEM "file:///etc/passwd">',
    "xmlns:ssd='urn:x'",
    "ssd:",
    "../",
    "/etc/passwd",
    "C:\\x",
]


@st.composite
def mutated(draw: st.DrawFn, base: bytes) -> bytes:
    """``base`` after a few random edits (bytes or tokens)."""
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "insert", "delete", "token", "cut", "swap"]))
        i = draw(st.integers(0, max(0, len(data) - 1)))
        if kind == "flip" and data:
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif kind == "delete":
            del data[i : i + draw(st.integers(1, 16))]
        elif kind == "token":
            data[i:i] = draw(st.sampled_from(TOKENS)).encode()
        elif kind == "cut":
            del data[i:]
        elif kind == "swap":  # replace a quoted attribute value by a token
            j = data.find(b'"', i)
            k = data.find(b'"', j + 1) if j >= 0 else -1
            if k > j >= 0:
                data[j + 1 : k] = draw(st.sampled_from(TOKENS)).encode()
    return bytes(data)


@pytest.fixture(scope="module")
def ssd_case(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    folder = tmp_path_factory.mktemp("fuzz_ssd")
    fake_fmu(folder / "P.fmu", VARS)
    text = ssd_text(
        {"p": "P.fmu", "q": "P.fmu"},
        [("p", "x", "q", "u"), ("q", "x", "p", "u")],
        params={"p": {"L": 0.5, "n": 2}},
        steps={"q": 0.2},
    )
    return folder, text.encode()


def check_one_line(exc: MasterError) -> None:
    assert "\n" not in str(exc) and all("\n" not in p for p in exc.problems)


@FUZZ
@given(data=st.data())
def test_ssd_reader_raises_only_our_errors(ssd_case, data):
    folder, base = ssd_case
    (folder / "SystemStructure.ssd").write_bytes(data.draw(mutated(base)))
    try:
        with load_system(folder) as loaded:
            problems = loaded.validate()
    except MasterError as exc:
        check_one_line(exc)
        return
    assert all(isinstance(p, str) and "\n" not in p for p in problems)


def _zip(entries: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries:
            zf.writestr(name, data)
    return buf.getvalue()


@pytest.fixture(scope="module")
def fmu_case(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes, bytes]:
    folder = tmp_path_factory.mktemp("fuzz_fmu")
    good = fake_fmu(folder / "good.fmu", VARS)
    with zipfile.ZipFile(good) as zf:
        md = zf.read("modelDescription.xml")
    return folder, good.read_bytes(), md


NAMES = st.sampled_from(
    ["modelDescription.xml", "binaries/linux64/m.so", "../x", "/abs", "a\\..\\b", "C:/x", "r/"]
)


@st.composite
def hostile_fmu(draw: st.DrawFn, good: bytes, md: bytes) -> bytes:
    """A mutated archive, or a fresh archive with a mutated model description."""
    how = draw(st.sampled_from(["archive", "description", "entries"]))
    if how == "archive":
        return draw(mutated(good))
    if how == "description":
        return _zip([("modelDescription.xml", draw(mutated(md)))])
    extra = draw(st.lists(st.tuples(NAMES, st.binary(max_size=64)), max_size=3))
    return _zip([("modelDescription.xml", md), *extra])


@FUZZ
@given(data=st.data())
def test_fmu_opener_raises_only_our_errors(fmu_case, data):
    from crane_cosim.master.engine.fmpy_slave import FmpySlave

    folder, good, md = fmu_case
    path = folder / "fuzz.fmu"
    path.write_bytes(data.draw(hostile_fmu(good, md)))
    for p in fmu_problems(path):  # crane-cosim validate X.fmu: never raises
        assert "\n" not in p
    res = _read_md(path, "f", {})  # the check before a run: never raises
    assert (isinstance(res, str) and "\n" not in res) or not isinstance(res, str)
    try:
        slave = FmpySlave(path, "f")  # what a run opens: only our errors
    except MasterError as exc:
        check_one_line(exc)
    else:  # pragma: no cover - a fake FMU has no binary to instantiate
        slave.free()
