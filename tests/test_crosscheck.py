"""The cross-check: the comparison rule on synthetic signals, Ecos's publication rule
on mock slaves, and the paper's experiment in ours, libcosim and Ecos.

The integration tests run the FMUs in subprocesses (one per tool); the paper's
experiment is cut to 10 s of simulated time to keep CI short (about 20 s of
wall time for the four runs).
"""

from __future__ import annotations

import argparse
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.master.engine import Execution
from crane_cosim.master.engine.slave import MockSlave
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.othertools import tool_environment, tool_missing
from crane_cosim.master.system import Connection

from crane_cosim.app.crosscheck import (
    CrosscheckReport,
    SignalComparison,
    Tolerance,
    compare_runs,
    compare_signal,
    crosscheck,
    read_trajectories,
)
from tests.helpers import SCENARIO

FMUS = ("CranePlant.fmu", "UltrasonicSensor.fmu", "PathPlanner.fmu", "AntiSwayController.fmu")


# --------------------------------------------------------------------------- the rule


def _sine(n: int = 1001, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * h
    return t, 0.3 * np.sin(2 * np.pi * 2.0 * t) + 0.5


def test_identical_and_roundoff_level_signals_pass():
    t, y = _sine()
    same = compare_signal(t, y, t, y.copy())
    assert same.passed and same.max_abs == 0.0 and same.out_of_band == 0
    # round-off far below the band (1e-6 relative + 1e-6 of max|y| = 0.8e-6 here)
    rng = np.random.default_rng(1)
    noisy = y + rng.uniform(-1e-9, 1e-9, y.size)
    c = compare_signal(t, y, t, noisy)
    assert c.passed and 0 < c.max_abs <= 1e-9
    assert c.max_rel == pytest.approx(c.max_abs / 0.8)


def test_one_step_delay_fails():
    # A trajectory delayed by one 1 ms step (e.g. a missing initial exchange):
    # max |dy/dt| = 0.3 * 4 pi = 3.8 m/s, so the deviation is ~3.8 mm >> band.
    t, y = _sine()
    delayed = np.concatenate([[y[0]], y[:-1]])
    c = compare_signal(t, y, t, delayed)
    assert not c.passed
    assert c.max_abs == pytest.approx(0.3 * 4 * np.pi * 1e-3, rel=1e-3)
    assert c.out_of_band > 0.9 * t.size


def test_share_rule_allows_isolated_spikes_only():
    t, y = _sine()
    n = t.size  # 1001 samples: 1 % is 10.01 samples
    for spikes, ok in ((10, True), (11, False)):
        z = y.copy()
        z[np.arange(spikes) * 50 + 7] += 1e-3
        c = compare_signal(t, y, t, z, Tolerance(max_share=0.01))
        assert c.out_of_band == spikes
        assert c.passed is ok, (spikes, n)
        assert c.max_abs == pytest.approx(1e-3)


def test_band_is_rtol_of_sample_plus_share_of_scale():
    t = np.arange(5.0)
    ref = np.array([0.0, 10.0, -20.0, 5.0, 0.0])  # scale R = 20
    tol = Tolerance(rtol=1e-3, atol_scale=1e-4, max_share=0.0)
    # bands: 0.002, 0.012, 0.022, 0.007, 0.002
    inside = ref + np.array([0.0019, -0.0119, 0.0219, 0.0069, -0.0019])
    outside = ref + np.array([0.0021, 0.0, 0.0, 0.0, 0.0])
    assert compare_signal(t, ref, t, inside, tol).passed
    c = compare_signal(t, ref, t, outside, tol)
    assert not c.passed and c.out_of_band == 1 and c.t_max == 0.0
    assert c.max_rel == pytest.approx(0.0021 / 20)


def test_nan_missing_and_optional_samples():
    t, y = _sine(101)
    z = y.copy()
    z[40] = np.nan
    c = compare_signal(t, y, t, z, Tolerance(max_share=0.0))
    assert not c.passed and c.out_of_band == 1 and math.isinf(c.max_abs)
    # a tool that stopped half way: the missing samples count against it
    half = compare_signal(t, y, t[:50], y[:50])
    assert half.missing == 51 and not half.passed
    # libcosim has no start sample: allowed when declared optional
    c0 = compare_signal(t, y, t[1:], y[1:], Tolerance(max_share=0.0), optional_times=[0.0])
    assert c0.passed and c0.missing == 0 and c0.samples == 100
    c1 = compare_signal(t, y, t[1:], y[1:], Tolerance(max_share=0.0))
    assert not c1.passed and c1.missing == 1
    # a flat all-zero reference uses scale 1
    zero = np.zeros_like(t)
    assert compare_signal(t, zero, t, zero + 5e-7).passed
    assert not compare_signal(t, zero, t, zero + 2e-6).passed


def test_bad_tolerances_are_config_errors():
    with pytest.raises(ConfigError, match="max_share"):
        Tolerance(max_share=1.0)
    with pytest.raises(ConfigError, match="rtol"):
        Tolerance(rtol=-1e-6)
    with pytest.raises(ConfigError, match="atol_scale"):
        Tolerance(atol_scale=math.nan)


def test_compare_runs_flags_a_perturbed_and_a_missing_signal(tmp_path):
    t, y = _sine(201)
    ref_file = tmp_path / "ref.csv"
    run_file = tmp_path / "run.csv"
    rows = np.column_stack([t, y, 2 * y])
    np.savetxt(ref_file, rows, delimiter=",", header="time,a.x,a.y", comments="")
    rows[:, 2] *= 1 + 1e-4  # a parameter 0.01 % off
    np.savetxt(run_file, rows[:, :3], delimiter=",", header="time,a.x,a.y", comments="")
    ref, run = read_trajectories(ref_file), read_trajectories(run_file)
    res = {c.signal: c for c in compare_runs(ref, run, ["a.x", "a.y", "b.z"], tool="t")}
    assert res["a.x"].passed
    assert not res["a.y"].passed and res["a.y"].max_rel == pytest.approx(1e-4, rel=1e-6)
    assert not res["b.z"].passed and res["b.z"].missing == t.size
    with pytest.raises(ConfigError, match="time"):
        bad = tmp_path / "bad.csv"
        bad.write_text("t,a\n0,1\n")
        read_trajectories(bad)


def test_command_exit_code_follows_the_verdict(monkeypatch, capsys, tmp_path):
    import crane_cosim.app.crosscheck as cc
    from crane_cosim.app.cli import _cmd_crosscheck

    bad = SignalComparison("libcosim", "ours", "a.x", 10, 0, 5, 1.0, 0.1, 0.5, False)
    reports = {
        True: CrosscheckReport("s", tmp_path, ["ours", "libcosim"], interval=0.05),
        False: CrosscheckReport(
            "s", tmp_path, ["ours", "libcosim"], [bad], failures=["x"], interval=0.05
        ),
    }
    args = argparse.Namespace(
        scenario=None, tools="ours,libcosim", swap=None, stop_time=None, out=str(tmp_path)
    )
    for ok in (True, False):
        monkeypatch.setattr(cc, "crosscheck", lambda *a, _ok=ok, **k: reports[_ok])
        assert _cmd_crosscheck(args) == (0 if ok else 1)
    out = capsys.readouterr().out
    assert "| libcosim | ours | a.x | 10 | 5 |" in out and "FAIL" in out


# --------------------------------------------------------------------------- Ecos's rule


def _clock_slave(name: str) -> MockSlave:
    # output y = the time at the end of its last step
    return MockSlave(name, outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": t})


@pytest.mark.parametrize("early", [False, True])
def test_early_publication_shows_a_slow_step_one_base_tick_after_its_start(early):
    # base 0.1 s, slow step 0.5 s (k = 5). Our rule: the result of the step that
    # starts at tick m (a multiple of 5) is visible from tick m + 5. Ecos's rule
    # (algorithm "jacobi-early"): from tick m + 1.
    k, base = 5, 0.1
    slow = _clock_slave("slow")
    ex = Execution(
        [slow],
        [],
        start_time=0.0,
        stop_time=2.0,
        base_step=base,
        step_sizes={"slow": k * base},
        algorithm="jacobi-early" if early else "jacobi",
    )
    seen = []
    with ex:
        ex.initialize()
        for _ in range(12):
            ex.step(1)
            seen.append(ex.get("slow", "y"))
        steps = ex.result().components["slow"].steps
    n = np.arange(1, 13)
    expect = k * base * (np.ceil(n / k) if early else np.floor(n / k))
    np.testing.assert_allclose(seen, expect, atol=1e-12)
    assert slow.steps == 3 and steps == 3  # at ticks 0, 5 and 10 either way


def _chain(name_a: str, name_b: str) -> tuple[list[MockSlave], list[Connection]]:
    a = MockSlave(name_a, outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": t * t})
    b = MockSlave(
        name_b, inputs={"u": 0.0}, outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": 2 * u["u"]}
    )
    return [a, b], [Connection(name_a, "y", name_b, "u")]


def test_early_publication_is_jacobi_when_every_component_steps_every_tick():
    seen = {}
    for alg in ("jacobi", "jacobi-early"):
        slaves, conns = _chain("a", "b")
        with Execution(slaves, conns, stop_time=1.0, base_step=0.1, algorithm=alg) as ex:
            rows = []
            for _ in range(10):
                ex.step(1)
                rows.append((ex.get("a", "y"), ex.get("b", "y")))
        seen[alg] = rows
    assert seen["jacobi"] == seen["jacobi-early"]
    assert seen["jacobi"][-1][1] != 0.0  # the chain carried something


def _need(tool: str) -> None:
    # ecospy cannot be imported here (libtbb.so.12 is only on the child's
    # LD_LIBRARY_PATH), so look the packages up instead of importing them.
    why = tool_missing(tool)
    if why:
        pytest.skip(why)


def test_ecos_environment_puts_tbb_first():
    _need("ecos")
    env = tool_environment("ecos", {"LD_LIBRARY_PATH": "/x"})
    first, rest = env["LD_LIBRARY_PATH"].split(":", 1)
    assert (Path(first) / "libtbb.so.12").exists() and rest == "/x"
    assert "LD_LIBRARY_PATH" not in tool_environment("ours", {})


# --------------------------------------------------------------------------- the paper


@pytest.fixture(scope="session")
def paper_fmus(built_fmus: Path) -> Path:
    """The four FMUs in fmus/build, built once per run (safe beside other xdist workers)."""
    assert all((built_fmus / f).is_file() for f in FMUS)
    return built_fmus


def test_paper_experiment_agrees_in_ours_libcosim_and_ecos(paper_fmus, tmp_path, capsys):
    _need("libcosim")
    _need("ecos")
    from crane_cosim.app.cli import main

    out = tmp_path / "xc"
    rc = main(["crosscheck", str(SCENARIO), "--stop-time", "10", "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "verdict: PASS" in printed
    for tool in ("ours", "ours-early", "libcosim", "ecos"):
        data = read_trajectories(out / f"{tool}.csv")
        # every 50 ms (the sensor/planner step), stamped after the step, to 10 s
        first = 0.05 if tool == "libcosim" else 0.0
        np.testing.assert_allclose(data["time"], np.arange(round(first / 0.05), 201) * 0.05)
        assert {"plant.x_load", "planner.x_n", "sensor.r[4]", "controller.u_x"} <= set(data)
    ours = read_trajectories(out / "ours.csv")
    assert np.ptp(ours["plant.x_load"]) > 0.05  # the crane moved: a real comparison

    # the report, read again: libcosim ~1e-9 of ours, Ecos equals ours-early
    import json

    doc = json.loads((out / "crosscheck.json").read_text())
    assert doc["passed"] and doc["interval_s"] == pytest.approx(0.05)
    lib = [c for c in doc["comparisons"] if c["tool"] == "libcosim"]
    eco = [c for c in doc["comparisons"] if c["tool"] == "ecos"]
    assert len(lib) == len(eco) == len(ours) - 1
    assert all(c["passed"] and c["max_rel"] < 1e-6 for c in lib)
    assert all(c["reference"] == "ours-early" and c["passed"] for c in eco)
    # ... and Ecos against plain ours is visibly different (its multi-rate rule)
    info = {c["signal"]: c for c in doc["informational"]}
    assert not info["controller.u_x"]["passed"]
    assert doc["step_factors"]["planner"] == {"ours": 50, "libcosim": 50, "ecos": 50}


def test_swap_reaches_every_tool(paper_fmus, tmp_path):
    _need("libcosim")
    copy = tmp_path / "PlantCopy.fmu"
    copy.write_bytes((paper_fmus / "CranePlant.fmu").read_bytes())
    rep = crosscheck(
        SCENARIO,
        tools=["ours", "libcosim"],
        swaps=[f"plant={copy}"],
        stop_time=0.5,
        out_dir=tmp_path / "o",
    )
    assert rep.passed, rep.failures
    with zipfile.ZipFile(tmp_path / "o" / "system.ssp") as z:
        names = z.namelist()
        ssd = z.read("SystemStructure.ssd").decode()
    assert "resources/PlantCopy.fmu" in names and "resources/CranePlant.fmu" not in names
    assert 'source="resources/PlantCopy.fmu"' in ssd
    with pytest.raises(ConfigError, match="unknown tool"):
        crosscheck(SCENARIO, tools=["ours", "fmpy"], out_dir=tmp_path / "p")
