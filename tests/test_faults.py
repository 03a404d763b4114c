"""FMU faults during a run: every one stops (or continues) cleanly and loses nothing.

A fault-injection FMU (``tests/fault_fmus/crane_errtest_fault.py``, built once
with pythonfmu in a subprocess) discards, raises, returns NaN or infinity,
hangs, aborts, segfaults or exits at a chosen time. Each run goes through the
command line in a fresh subprocess, with ``TMPDIR`` pointed at an empty
folder so that leftover extraction folders can be seen. The system: ``src``
(no fault) feeds its ``t_out`` (the time at the end of its step) to ``f``'s
input ``u``; ``f.y = u``. Base step 0.1 s, stop 0.5 s, faults at t = 0.3 s.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.master.engine import Execution, MockSlave
from crane_cosim.master.errors import FmuError, NonFiniteError
from crane_cosim.master.guards import NonFiniteGuard
from crane_cosim.master.observers import CsvObserver
from crane_cosim.master.system import Connection
from fault_fmus.scenario import cli, error_line, ssd_text, write_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

FAULT_T = 0.3


def scenario(tmp: Path, fmu: Path, fault: int, algorithm: str = "jacobi", **extra) -> Path:
    params = {"f": {"fault": fault, "fault_time": FAULT_T, **extra}}
    text = ssd_text(
        {"src": str(fmu), "f": str(fmu)},
        [("src", "t_out", "f", "u")],
        params=params,
        algorithm=algorithm,
    )
    return write_scenario(tmp / "scenario", text)


def rows(out: Path) -> tuple[list[str], np.ndarray]:
    with open(out / "results.csv", newline="") as fh:
        data = list(csv.reader(fh))
    return data[0], np.array([[float(v) for v in r] for r in data[1:]])


def run(tmp: Path, fmu: Path, fault: int, *opts: str, **extra):
    folder = scenario(tmp, fmu, fault, **extra)
    out = tmp / "out"
    tmpdir = tmp / "tmpdir"
    r = cli("run", str(folder), "--out", str(out), "--quiet", "--no-plots", *opts, tmpdir=tmpdir)
    return r, out, tmpdir


# (fault, options, status / kind in the message, failure time)
STOPPING = [
    pytest.param(1, (), "fmi2Discard", FAULT_T, id="discard"),
    pytest.param(2, (), "fmi2Fatal", FAULT_T, id="exception-fatal"),
    pytest.param(3, (), "non-finite output nan", FAULT_T + 0.1, id="nan"),
    pytest.param(4, (), "non-finite output inf", FAULT_T + 0.1, id="inf"),
    pytest.param(2, ("--isolate",), "fmi2Fatal", FAULT_T, id="fatal-isolated"),
    pytest.param(5, ("--step-timeout", "0.5"), "took longer than 0.5 s", FAULT_T, id="hang"),
    pytest.param(6, ("--isolate",), "SIGABRT", FAULT_T, id="abort"),
    pytest.param(7, ("--isolate=f",), "SIGSEGV", FAULT_T, id="segfault"),
    pytest.param(8, ("--isolate=f,src",), "exit code 3", FAULT_T, id="exit"),
]


@pytest.mark.parametrize(("fault", "opts", "what", "t_fail"), STOPPING)
def test_fault_stops_the_run_cleanly(tmp_path, fault_fmu, fault, opts, what, t_fail):
    r, out, tmpdir = run(tmp_path, fault_fmu, fault, *opts)
    assert r.returncode == 1, r.stdout + r.stderr
    line = error_line(r)
    assert "'f'" in line and what in line, line
    assert f"t={t_fail:.9g} s" in line, line
    if fault in (1, 2, 3, 4):  # the FMU's own log message is cited
        assert f"fault {fault} at t=0.3" in line, line
    if fault in (6, 7):  # the crashed process's last words
        assert "Fatal Python error" in line, line
    if fault == 3:
        assert "variable 'y'" in line
    # every row up to the last completed tick; nothing after
    header, data = rows(out)
    assert header == ["time", "src.y", "src.t_out", "f.y", "f.t_out"]
    last = t_fail if fault not in (3, 4) else t_fail - 0.1
    assert data[:, 0].tolist() == pytest.approx(np.arange(0, last + 1e-9, 0.1).tolist())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "error"
    assert summary["error"] == line.removeprefix("crane-cosim run: error: ")
    assert summary["failed_component"] == "f"
    assert summary["failed_time_s"] == pytest.approx(t_fail, abs=1e-12)
    assert summary["steps"] == round(last / 0.1)
    # FMUs freed, extraction and host folders removed
    assert list(tmpdir.iterdir()) == []


def test_discard_and_nonfinite_continue_when_asked(tmp_path, fault_fmu):
    r, out, tmpdir = run(tmp_path / "d", fault_fmu, 1, "--on-error", "continue")
    assert r.returncode == 0, r.stderr
    _, data = rows(out)
    assert data[:, 0].tolist() == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert json.loads((out / "summary.json").read_text())["ended"] == "completed"
    assert list(tmpdir.iterdir()) == []

    r, out, tmpdir = run(tmp_path / "n", fault_fmu, 3, "--on-error", "continue")
    assert r.returncode == 0, r.stderr
    assert "non-finite" in r.stderr and "'y'" in r.stderr  # warned once
    header, data = rows(out)
    fy = data[:, header.index("f.y")]
    # f.y = u = src.t_out of the previous tick (Jacobi), NaN from the faulty steps on
    assert fy[:4].tolist() == pytest.approx([0.0, 0.0, 0.1, 0.2])
    assert all(math.isnan(v) for v in fy[4:])
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "completed"
    assert s["nonfinite_outputs"] == {"f": {"reads": 2, "variables": ["y"]}}


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_isolated_run_gives_the_same_rows(tmp_path, fault_fmu, algorithm):
    """Out of process, the results are the same to the last bit, and as computed by hand."""
    folder = scenario(tmp_path, fault_fmu, 0, algorithm=algorithm)
    outs = {}
    for mode, opts in (("in", ()), ("iso", ("--isolate",))):
        out = tmp_path / mode
        r = cli("run", str(folder), "--out", str(out), "--quiet", "--no-plots", *opts)
        assert r.returncode == 0, r.stderr
        outs[mode] = (out / "results.csv").read_text()
    assert outs["in"] == outs["iso"]
    header, data = rows(tmp_path / "iso")
    t = data[:, 0]
    assert t.tolist() == pytest.approx([0, 0.1, 0.2, 0.3, 0.4, 0.5], abs=1e-15)
    assert data[:, header.index("src.t_out")].tolist() == pytest.approx(t.tolist())
    fy = data[:, header.index("f.y")]
    if algorithm == "jacobi":  # one step of delay on the link
        assert fy.tolist() == pytest.approx([0.0, *t[:-1].tolist()])
    else:  # Gauss-Seidel: src steps first, f sees its new output at once
        assert fy.tolist() == pytest.approx([0.0, *t[1:].tolist()])


# ---------------------------------------------------------------------------
# API level: fmi2Error (pythonfmu 0.7.0 cannot return it) and the guard itself
# ---------------------------------------------------------------------------
def test_fmi2_error_stops_and_keeps_rows(tmp_path):
    src = MockSlave("src", outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": t})
    bad = MockSlave(
        "bad",
        inputs={"u": 0.0},
        outputs={"y": 0.0},
        output=lambda t, s, u, p: {"y": u["u"]},
        fail_at=0.2,
        fail_status="fmi2Error",
    )
    path = tmp_path / "r.csv"
    ex = Execution(
        [src, NonFiniteGuard(src_b := bad)],
        [Connection("src", "y", "bad", "u")],
        stop_time=0.5,
        base_step=0.1,
        observers=[CsvObserver(path)],
    )
    with pytest.raises(FmuError) as info, ex:
        ex.run()
    err = info.value
    assert (err.component, err.time, err.status) == ("bad", 0.2, "fmi2Error")
    assert err.call == "fmi2DoStep"
    assert "mock bad fails at t=0.2" in str(err)
    assert src.terminated and not src_b.terminated and src.freed and src_b.freed
    times = [float(ln.split(",")[0]) for ln in path.read_text().splitlines()[1:]]
    assert times == pytest.approx([0.0, 0.1, 0.2])


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.sampled_from([0.0, 1.5, -2.0, 1.7e308, -1.7e308, math.nan, math.inf, -math.inf]),
        min_size=1,
        max_size=6,
    ),
)
def test_guard_names_the_first_nonfinite_output(values):
    # (+-1.7e308: finite values whose sum overflows, which the guard must not refuse)
    outputs = {f"y{i}": 0.0 for i in range(len(values))}

    def output(t, s, u, p):
        return {f"y{i}": (v if t > 0 else 0.0) for i, v in enumerate(values)}

    g = NonFiniteGuard(MockSlave("m", outputs=outputs, output=output))
    ex = Execution([g], [], stop_time=0.3, base_step=0.1)
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    if not bad:
        with ex:
            ex.run()
        return
    with pytest.raises(NonFiniteError) as info, ex:
        ex.run()
    err = info.value
    assert (err.component, err.variable) == ("m", f"y{bad[0]}")
    assert err.time == pytest.approx(0.1)
    assert (math.isnan(err.value) and math.isnan(values[bad[0]])) or err.value == values[bad[0]]
    assert ex.closed and g.inner.freed
