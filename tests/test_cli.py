"""The crane-cosim command line, each subcommand run as a user would (subprocesses)."""

from __future__ import annotations

import csv
import filecmp
import json
import os
import shutil
from pathlib import Path

import pytest
from crane_cosim.master.errors import EXIT_NO_SUCCESS

from tests.helpers import ROOT, SCENARIO, TRANSPORT_FIGURES, cli


def test_help_of_every_command() -> None:
    for cmd in ((), ("build",), ("validate",), ("run",), ("compare",), ("crosscheck",), ("sweep",)):
        r = cli(*cmd, "--help")
        assert r.returncode == 0, r.stderr
        assert "usage: crane-cosim" in r.stdout


def test_scenarios_are_up_to_date(tmp_path: Path) -> None:
    """The committed scenario folders are what crane_cosim.app.scenario generates."""
    from crane_cosim.app.scenario import VARIANTS, crane_system, write_scenario

    for name, scenario in VARIANTS.items():
        folder = tmp_path / "scenarios" / name
        write_scenario(crane_system(scenario), folder, fmu_dir=tmp_path / "fmus" / "build")
        committed = ROOT / "scenarios" / name / "SystemStructure.ssd"
        assert filecmp.cmp(folder / "SystemStructure.ssd", committed, shallow=False), (
            f"{committed} is stale: run scenarios/generate.py"
        )


def test_validate_fmus_and_scenario(built_fmus: Path) -> None:
    for fmu in sorted(built_fmus.glob("*.fmu")):
        r = cli("validate", str(fmu))
        assert r.returncode == 0, r.stdout + r.stderr
    r = cli("validate", str(SCENARIO))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "no problems" in r.stdout


def test_validate_counts_problems(tmp_path: Path, built_fmus: Path) -> None:
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"not a zip")
    r = cli("validate", str(bad))
    assert r.returncode == 1
    assert str(bad) in r.stdout and "Traceback" not in r.stderr
    # an SSD with two broken connections: exit code = number of problems listed
    ssd = (SCENARIO / "SystemStructure.ssd").read_text()
    ssd = ssd.replace('endConnector="u_x"', 'endConnector="u_nope"', 1)
    ssd = ssd.replace('startConnector="beta"', 'startConnector="gamma"', 1)
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(ssd.replace("../../fmus/build", str(built_fmus)))
    r = cli("validate", str(folder))
    lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
    assert r.returncode == len(lines) >= 2, r.stdout
    assert any("u_nope" in ln and "plant" in ln for ln in lines)
    assert any("gamma" in ln for ln in lines)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory, built_fmus: Path) -> Path:
    out = tmp_path_factory.mktemp("run") / "out"
    r = cli("run", str(SCENARIO), "--out", str(out), "--stop-time", "2", "--quiet")
    # completed without success (2 s is far too short to arrive): its own exit code
    assert r.returncode == EXIT_NO_SUCCESS == 3, r.stdout + r.stderr
    (out / "stdout.txt").write_text(r.stdout)
    return out


def test_short_run_names_its_outcome_on_the_last_line(short_run: Path) -> None:
    last = (short_run / "stdout.txt").read_text().strip().splitlines()[-1]
    why = "the goal was not reached by the end of the run (t = 2.00 s)"
    assert last == f"outcome: time limit: {why}"
    s = json.loads((short_run / "summary.json").read_text())
    assert s["success"] is False and s["outcome"] == "time limit"


def test_run_writes_results_summary_and_figures(short_run: Path) -> None:
    with open(short_run / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[0] == "time"
    assert {"plant.x_load", "plant.alpha", "controller.u_x", "planner.status"} <= set(header)
    times = [float(r[0]) for r in body]
    # one row at t = 0 (after initialisation), then one per 1 ms tick, the last at stop
    assert times[0] == 0.0 and times[-1] == pytest.approx(2.0, abs=1e-12)
    assert len(times) == 2001
    s = json.loads((short_run / "summary.json").read_text())
    for key in ("reached_goal", *TRANSPORT_FIGURES, "sim_time_s", "wall_time_s", "steps"):
        assert key in s, key
    assert s["ended"] == "completed" and s["steps"] == 2000 and s["sim_time_s"] == 2.0
    assert s["reached_goal"] is False  # 2 s is far too short to arrive
    for png in ("path_xy.png", "path_xz.png", "swing.png"):
        assert (short_run / png).stat().st_size > 1000


def test_compare_prints_paper_table(short_run: Path, tmp_path: Path) -> None:
    other = tmp_path / "copy"
    shutil.copytree(short_run, other)
    r = cli("compare", str(short_run), str(other))
    assert r.returncode == 0, r.stderr
    assert "transport time [s]" in r.stdout and "39.38" in r.stdout and "31.51" in r.stdout
    r = cli("compare", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "summary.json" in r.stderr and "Traceback" not in r.stderr


def test_swap_accepted_and_refused(built_fmus: Path, tmp_path: Path) -> None:
    copy = tmp_path / "MyController.fmu"
    shutil.copy(built_fmus / "AntiSwayController.fmu", copy)
    r = cli(
        "run",
        str(SCENARIO),
        "--out",
        str(tmp_path / "ok"),
        "--stop-time",
        "0.2",
        "--quiet",
        "--no-plots",
        "--swap",
        f"controller={copy}",
    )
    assert r.returncode == EXIT_NO_SUCCESS, r.stderr  # ran; 0.2 s does not arrive
    # the sensor FMU cannot stand in for the plant: refused before the run, one line
    r = cli(
        "run",
        str(SCENARIO),
        "--out",
        str(tmp_path / "bad"),
        "--stop-time",
        "0.2",
        "--quiet",
        "--swap",
        f"plant={built_fmus / 'UltrasonicSensor.fmu'}",
    )
    assert r.returncode == 2
    assert "plant" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad" / "results.csv").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_dir(tmp_path: Path, built_fmus: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    r = cli("run", str(SCENARIO), "--out", str(ro / "x"), "--stop-time", "0.1", "--quiet")
    assert r.returncode == 2 and "output directory" in r.stderr


def test_output_dir_that_is_a_file(tmp_path: Path, built_fmus: Path) -> None:
    f = tmp_path / "file"
    f.write_text("")
    r = cli("run", str(SCENARIO), "--out", str(f), "--stop-time", "0.1", "--quiet")
    assert r.returncode == 2 and "output directory" in r.stderr and "Traceback" not in r.stderr


def test_settle_after_stops_once_the_planner_is_done(tmp_path: Path, built_fmus: Path) -> None:
    out = tmp_path / "settle"
    r = cli(
        "run",
        str(SCENARIO),
        "--out",
        str(out),
        "--quiet",
        "--no-plots",
        "--settle-after",
        "3",
        "--interval",
        "0.01",
    )
    # the paper run arrives, but its load leaves the workspace (docs/results.md)
    assert r.returncode == EXIT_NO_SUCCESS, r.stderr
    assert r.stdout.strip().splitlines()[-1].startswith("outcome: out of bounds: ")
    s = json.loads((out / "summary.json").read_text())
    assert s["ended"] == "planner_done" and s["planner_status"] == "reached"
    assert s["reached_goal"] and s["collisions"] == 0
    # stopped within one planner step after done + 3 s, well before the 60 s stop time
    assert s["sim_time_s"] < 59.0
    assert s["sim_time_s"] >= s["transport_time_s"] + 2.0
    with open(out / "results.csv", newline="") as fh:
        rows = sum(1 for _ in fh) - 1
    assert rows == round(s["sim_time_s"] / 0.01) + 1  # every 10 ms, plus t = 0
