"""Smoke tests of the hand-run benchmarks' command lines (issue 8's JSON contract).

The benchmarks themselves are run by hand (docs/results.md); here one small
invocation each checks that they run and print what their users parse.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import ROOT, TRANSPORT_FIGURES


def _json(*args: str, timeout: float = 600.0) -> list[dict]:
    r = subprocess.run(
        [sys.executable, *args, "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def test_transport_json_rows_have_the_issue_keys(built_fmus: Path, tmp_path: Path) -> None:
    journal = tmp_path / "runs.jsonl"
    rows = _json(
        "-m",
        "benchmarks.transport",
        "--layouts",
        "1",
        "--only",
        "2dof case2 + paper planner",
        "--fmu-dir",
        str(built_fmus),
        "--stop-time",
        "45",
        "--journal",
        str(journal),
    )
    assert len(rows) == 1
    row = rows[0]
    for key in ("mode", "layouts", "success_rate", *TRANSPORT_FIGURES):
        assert key in row, key
    assert row["mode"] == "2dof case2 + paper planner" and row["layouts"] == 1
    assert 0.0 <= row["success_rate"] <= 1.0 and row["collisions"] == 0
    assert 25.0 < row["transport_time_s"] < 45.0  # the paper's 31.5 s, give or take the path
    lines = [json.loads(x) for x in journal.read_text().splitlines()]
    assert len(lines) == 3  # the paper run and one layout with and without noise
    assert {ln["params"].get("layout_seed") for ln in lines} == {None, 0}
    # the warm workers' CPU time per run is journaled (the throughput figures use it)
    assert all(ln["run_cpu_s"] > 0 and ln["sim_time_s"] > 0 for ln in lines)


def _refused(main: Callable[[list[str]], int], argv: list[str], capsys) -> str:
    """A benchmark's ``main(argv)`` in this process (as ``python -m benchmarks.X`` runs
    it, without a fresh interpreter's imports): argparse's exit code 2; its stderr."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_transport_rejects_an_unknown_combination(capsys) -> None:
    from benchmarks.transport import main

    assert "unknown combination 'nope'" in _refused(main, ["--only", "nope"], capsys)


def test_kinematic_layouts_json(tmp_path: Path) -> None:
    rows = _json("-m", "benchmarks.kinematic_layouts", "--layouts", "1", "--workers", "1")
    assert [(r["fan"], r["noise"]) for r in rows] == [
        ("fixed", 0.0),
        ("fixed", 0.003),
        ("steer", 0.0),
        ("steer", 0.003),
    ]
    for r in rows:
        assert r["code"] in (1, 2, 4, 11, 12, 13) and not r["timed_out"]
        assert r["min_clearance_mm"] is None or (
            math.isfinite(r["min_clearance_mm"]) and r["min_clearance_mm"] > 0.0
        )


def test_kinematic_layouts_family_json() -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.kinematic_layouts",
            "--family",
            "low",
            "--seeds",
            "1000",
            "--workers",
            "1",
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(r.stdout)
    assert [(s["family"], s["noise"]) for s in doc["summary"]] == [("low", 0.0), ("low", 0.003)]
    for s in doc["summary"]:
        assert s["layouts"] == 1 and s["feasible"] == 1
        assert 0 <= s["success"] <= 1 and s["collisions"] == 0
    assert [(d["seed"], d["noise"]) for d in doc["drives"]] == [(1000, 0.0), (1000, 0.003)]
    assert doc["planner"]["escape"] is True  # the beyond_paper planner


def test_family_benchmarks_filter_infeasible_layouts_and_check_arguments(capsys) -> None:
    from benchmarks import kinematic_layouts, transport
    from benchmarks.transport import BEYOND, run_family
    from crane_cosim.app.families import feasible_seeds, parse_seeds

    assert parse_seeds("1000-1003,7") == [1000, 1001, 1002, 1003, 7]
    # block 1018 has no route with the planner's margin: nothing is run for it
    ok, bad = feasible_seeds("block", [1018])
    assert ok == [] and bad[0]["seed"] == 1018 and bad[0]["spare_mm"] < 0
    rows = run_family(BEYOND, "block", [1018], 1, None, 60.0)
    assert [(r["noise"], r["feasible"], r["runs"]) for r in rows] == [(0.0, 0, 0), (0.003, 0, 0)]
    assert all(r["cpu_s"] == 0 and r["sim_s"] == 0 for r in rows)  # nothing was run
    for module, bad_args, words in (
        (transport, ["--family", "walls"], "unknown layout family"),
        (transport, ["--family", "wall", "--seeds", "9-3"], "--seeds"),
        (kinematic_layouts, ["--family", "all", "--seeds", "x"], "--seeds"),
    ):
        err = _refused(module.main, bad_args, capsys)
        assert words in err, err


def _csv_columns(path: Path) -> dict[str, Any]:
    """The numeric columns of a ``results.csv`` by name."""
    import numpy as np

    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, i] for i, n in enumerate(header)}


@pytest.mark.slow
def test_transport_native_swaps_give_the_same_run(built_fmus: Path, tmp_path: Path) -> None:
    """``--native``: the swaps reach the run; the C plant gives the Python plant's bytes.

    The native plant is bit-identical to the Python nonlinear plant (docs/native.md),
    so a short ``beyond_paper`` transport must write the same ``results.csv``; a swap
    to a missing file must fail the run (so the swap is really applied). ``--native
    pair`` (the C controller with the options beyond the paper, controller_ext.c) gives
    the same planner decisions and every column within 1e-9: its voltages agree with
    the Python controller's to 1e-12 per tick (``tests/test_native_controller_ext.py``),
    and the closed loop carries such differences on without amplifying them by 1000
    (measured on the families' transports: 1e-14 relative in the journaled figures).
    """
    import numpy as np

    from benchmarks.transport import BEYOND, native_swaps, unsupported_parameters
    from crane_cosim.app.sweep import RunPoint, RunTask, execute_run

    swaps = native_swaps("pair", tmp_path / "c_fmus")
    plant = swaps[:1]
    assert plant[0].startswith("plant=") and plant[0].endswith("CranePlantNative.fmu")
    assert unsupported_parameters(BEYOND, plant) == []
    assert unsupported_parameters(BEYOND, swaps) == []
    # a swapped FMU without the instance's parameters is named (the C plant as controller)
    wrong = (f"controller={plant[0].partition('=')[2]}",)
    assert "controller.shaper" in unsupported_parameters(BEYOND, wrong)

    def run(name: str, sw: tuple[str, ...]) -> dict:
        params = {"variant": "beyond_paper", "stop_time": 1.0}
        task = RunTask(
            point=RunPoint(0, name, {}, params),
            run_dir=str(tmp_path / name),
            settle_after_s=3.0,
            keep=True,
            fmu_dir=str(built_fmus),
            swaps=sw,
        )
        return execute_run(task)

    py, nat, both = run("python", ()), run("native", plant), run("pair", swaps)
    assert py["status"] == nat["status"] == both["status"] == "ok", (py["error"], both["error"])
    for r in (nat, both):
        assert (py["outcome"], py["planner_status"]) == (r["outcome"], r["planner_status"])
    csv_py = (tmp_path / "python" / "results.csv").read_bytes()
    assert len(csv_py.splitlines()) > 50
    assert (tmp_path / "native" / "results.csv").read_bytes() == csv_py
    a, b = (_csv_columns(tmp_path / n / "results.csv") for n in ("python", "pair"))
    assert list(a) == list(b)
    for name, col in a.items():
        assert col.shape == b[name].shape, name
        assert np.abs(col - b[name]).max() <= 1e-9, name
    assert np.ptp(a["controller.u_x"]) > 0.1  # the controller drove the run
    bad = run("bad", (f"plant={tmp_path / 'missing.fmu'}",))
    assert bad["status"] == "failed" and "missing.fmu" in bad["error"], bad


@pytest.mark.slow  # builds the native plant (gcc)
def test_transport_refuses_a_native_fmu_missing_parameters(monkeypatch, capsys) -> None:
    """``--native``: a swapped FMU without a parameter the combination sets is refused
    before any run, naming it. The built-in C FMUs now have every parameter
    ``beyond_paper`` sets, so the C plant stands in for the controller here."""
    import benchmarks.transport as transport

    def wrong(which: str, out_dir: Path) -> tuple[str, ...]:
        from native.build import build_native_plant

        return (f"controller={build_native_plant(out_dir).resolve()}",)

    monkeypatch.setattr(transport, "native_swaps", wrong)
    err = _refused(
        transport.main, ["--family", "wall", "--seeds", "1100", "--native", "pair"], capsys
    )
    assert "controller.shaper" in err and "native FMUs do not have" in err, err


def test_direct_floor_reads_the_spec_the_validating_read_gives(tmp_path: Path) -> None:
    """``cosim_contenders.plain_spec`` (the direct floor's read, no FMU validated) gives the
    system ``open_system`` gives after validating it, for the paper SSP."""
    from dataclasses import replace

    from crane_cosim.master.ssp import open_system, write_ssp

    from benchmarks.cosim_contenders import plain_spec
    from crane_cosim.app.scenario import CraneScenario, crane_system

    ssp = write_ssp(crane_system(CraneScenario(), ROOT / "fmus" / "build"), tmp_path / "p.ssp")
    with open_system(ssp) as loaded:
        checked = loaded.spec
    plain = plain_spec(ssp)

    def comps(spec):  # each archive is extracted into its own temporary folder
        return [replace(c, fmu=c.fmu.name) for c in spec.components]

    assert comps(plain) == comps(checked) and plain.connections == checked.connections
    assert (plain.base_step, plain.stop_time, plain.algorithm) == (
        checked.base_step,
        checked.stop_time,
        checked.algorithm,
    )


def test_csv_rows_replays_a_results_file_byte_for_byte(tmp_path: Path, capsys) -> None:
    """The replay benchmark writes back exactly the file it read, and a changed file is refused."""
    from benchmarks.csv_rows import main

    rows = [
        f"{i * 1e-3!r},{math.sin(i) * 1e-7!r},{-0.0 if i % 3 else 0.5!r},{i // 7}"
        for i in range(300)
    ]
    src = tmp_path / "results.csv"
    src.write_bytes(("time,a.x,a.y,b.n\r\n" + "\n".join(rows) + "\n").encode())  # csv.writer header
    assert main(["--results", str(src), "--repeat", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rows"] == 300 and report["identical"]
    src.write_bytes(b"time,a.x\r\n0.0,1.50\n")  # not repr's text: the replay cannot match it
    assert main(["--results", str(src), "--repeat", "1"]) == 1
