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
