"""Tests of master.sweep (sweeps on Dask) and master.layouts (random obstacle layouts).

- Expansion and seeding are pure and fast.
- Failure, timeout, resume and determinism run through the real Dask and
  subprocess machinery with a tiny fake run command (a script written to the
  temporary folder that imitates ``--run-one``), so they cost no FMU time.
- One test starts a real ``dask scheduler`` and ``dask worker`` as separate
  processes on loopback and runs a small real sweep through the CLI.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.controller import CASE1, CASE2
from crane_cosim.crane_components.geometry import Workspace, point_box_distance
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.master.errors import ConfigError
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_cosim.app.crane_sweep import scenario_for
from crane_cosim.app.layouts import LOW_HEIGHT, TALL_HEIGHT, random_layout
from crane_cosim.app.scenario import FMU_FILES, PAPER_GOAL, PAPER_LAYOUT, PAPER_START
from crane_cosim.app.sweep import (
    WALL_COLUMNS,
    SweepResult,
    expand,
    load_sweep,
    parse_sweep,
    sweep,
)

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
WORKER_ARGS = ("--nworkers", "1", "--nthreads", "2", "--no-dashboard", "--host", "127.0.0.1")

# ---------------------------------------------------------------------------
# Expansion and seeding (pure)


def test_grid_is_the_cartesian_product_last_key_fastest() -> None:
    spec = parse_sweep({"grid": {"weights.Q[1]": [1.0, 2.0, 3.0], "planner.C_o": [0.2, 0.3]}})
    pts = expand(spec)
    got = [(p.varied["weights.Q[1]"], p.varied["planner.C_o"]) for p in pts]
    assert got == list(itertools.product([1.0, 2.0, 3.0], [0.2, 0.3]))
    assert [p.index for p in pts] == list(range(6))
    assert len({p.run_id for p in pts}) == 6


def test_cases_zip_grid_and_samples_multiply() -> None:
    spec = parse_sweep(
        {
            "base": {"stop_time": 5.0},
            "case": [{"mode": "feedforward"}, {"mode": "2dof"}],
            "zip": {"sensor_noise_std": [0.0, 0.01], "seed": [1, 2]},
            "grid": {"weights.R": [1.0, 2.0, 4.0]},
            "random": {"samples": 2, "plant.L0": {"uniform": [0.6, 0.7]}},
        }
    )
    pts = expand(spec)
    assert len(pts) == 2 * 2 * 3 * 2
    # zipped values move together, never crossed
    assert {(p.varied["sensor_noise_std"], p.varied["seed"]) for p in pts} == {(0.0, 1), (0.01, 2)}
    assert all(p.params["stop_time"] == 5.0 for p in pts)
    assert spec.varied == ["mode", "sensor_noise_std", "seed", "weights.R", "plant.L0"]


def test_value_ranges_match_numpy() -> None:
    spec = parse_sweep(
        {
            "grid": {
                "weights.Q[1]": {"geomspace": [10.0, 1000.0, 3]},
                "planner.C_o": {"linspace": [0.1, 0.5, 5]},
                "layout_seed": {"range": [3, 9, 2]},
            }
        }
    )
    np.testing.assert_allclose(spec.grid["weights.Q[1]"], np.geomspace(10, 1000, 3))
    np.testing.assert_allclose(spec.grid["planner.C_o"], np.linspace(0.1, 0.5, 5))
    assert spec.grid["layout_seed"] == [3, 5, 7]


def _random_spec(seed: int, extra: dict | None = None) -> dict:
    rnd = {
        "samples": 50,
        "plant.L0": {"uniform": [0.6, 0.7]},
        "sensor_noise_std": {"loguniform": [1e-4, 1e-2]},
        "seed": {"integers": [0, 10]},
        "mode": {"choice": ["feedforward", "2dof"]},
        "rope_length_error": {"normal": [0.0, 0.02]},
    }
    rnd.update(extra or {})
    return {"seed": seed, "grid": {"weights.R": [1.0, 2.0]}, "random": rnd}


def test_random_samples_are_seeded_in_range_and_common_across_grid() -> None:
    a = expand(parse_sweep(_random_spec(7)))
    b = expand(parse_sweep(_random_spec(7)))
    c = expand(parse_sweep(_random_spec(8)))
    assert [p.varied for p in a] == [p.varied for p in b]
    assert [p.run_id for p in a] == [p.run_id for p in b]
    assert [p.varied["plant.L0"] for p in a] != [p.varied["plant.L0"] for p in c]
    v = [p.varied for p in a]
    assert all(0.6 <= x["plant.L0"] <= 0.7 for x in v)
    assert all(1e-4 <= x["sensor_noise_std"] <= 1e-2 for x in v)
    assert {x["seed"] for x in v} <= set(range(10)) and len({x["seed"] for x in v}) > 3
    assert {x["mode"] for x in v} == {"feedforward", "2dof"}
    # common random numbers: sample k draws the same values at both grid points
    first, second = a[:50], a[50:]
    for p, q in zip(first, second, strict=True):
        assert p.sample == q.sample
        assert {k: w for k, w in p.varied.items() if k != "weights.R"} == {
            k: w for k, w in q.varied.items() if k != "weights.R"
        }
    # loose statistics of 100 draws: the mean of U(0.6, 0.7) is 0.65 (sd of mean ~0.004)
    assert abs(np.mean([x["plant.L0"] for x in v[:50]]) - 0.65) < 0.015


def test_adding_a_random_parameter_keeps_the_other_draws() -> None:
    a = expand(parse_sweep(_random_spec(3)))
    b = expand(parse_sweep(_random_spec(3, {"dropout_prob": {"uniform": [0.0, 0.1]}})))
    assert [p.varied["plant.L0"] for p in a] == [p.varied["plant.L0"] for p in b]


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"grid": {"plant_L0": [1.0]}}, "unknown parameter 'plant_L0'"),
        ({"grid": {"nosuch.L0": [1.0]}}, "unknown parameter"),
        ({"zip": {"seed": [1, 2], "mode": ["2dof"]}}, "different lengths"),
        ({"random": {"seed": {"gauss": [0, 1]}}}, "random.seed"),
        ({"random": {"plant.L0": {"uniform": [0.7, 0.6]}}}, "bad arguments"),
        ({"grid": {"seed": 3}}, "expected a list"),
        ({"grid": {"seed": [1]}, "zip": {"seed": [2]}}, "two sections"),
        ({"base": {"variant": "paper_3dof"}}, "variant"),
        ({"gird": {}}, "unknown keys"),
    ],
)
def test_bad_sweep_files_are_rejected_with_the_name(data: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_sweep(data)


def test_scenario_for_maps_every_kind_of_parameter() -> None:
    sc = scenario_for(
        {
            "variant": "paper_feedforward",
            "weights": "case1",
            "weights.Q[3]": 123.0,
            "planner.C_o": 0.25,
            "controller.L0": 0.60,
            "rope_length_error": 0.05,
            "stop_time": 7,
            "start": [0.1, 0.1, 0.0],
        },
        name="x",
    )
    assert sc.mode == "feedforward" and sc.name == "x" and sc.stop_time == 7.0
    assert sc.weights.Q == (CASE1.Q[0], CASE1.Q[1], 123.0, CASE1.Q[3])
    assert sc.extra is not None and sc.extra["planner.C_o"] == 0.25
    assert sc.extra["plant.L0"] == pytest.approx(0.65)  # 0.60 design + 0.05 error
    assert sc.start == (0.1, 0.1, 0.0)
    assert tuple(sc.obstacles) == PAPER_LAYOUT
    sc2 = scenario_for({"rope_length_error": -0.1, "layout_seed": 5}, layout={"max_boxes": 2})
    assert sc2.extra is not None
    assert sc2.extra["plant.L0"] == pytest.approx(DEFAULT_PARAMETERS.L0 - 0.1)
    assert tuple(sc2.obstacles) == random_layout(5, max_boxes=2)
    assert sc2.weights == CASE2


def test_example_sweeps_parse_and_the_quick_one_is_small() -> None:
    files = sorted((ROOT / "scenarios" / "sweeps").glob("*.*"))
    assert files
    for f in files:
        spec = load_sweep(f)
        for p in expand(spec)[:5]:
            scenario_for(p.params, layout=spec.layout)
    quick = expand(load_sweep(ROOT / "scenarios" / "sweeps" / "quick.toml"))
    assert 6 <= len(quick) <= 8
    assert all(p.params["stop_time"] <= 10 for p in quick)


# ---------------------------------------------------------------------------
# Random layouts


@settings(max_examples=150, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_random_layouts_respect_their_constraints(seed: int) -> None:
    ws = Workspace()
    boxes = random_layout(seed)
    assert 1 <= len(boxes) <= 4
    assert random_layout(seed) == boxes
    for b in boxes:
        assert 0 <= b.x_min < b.x_max <= ws.x_size and 0 <= b.y_min < b.y_max <= ws.y_size
        low = LOW_HEIGHT[0] <= b.height <= LOW_HEIGHT[1]
        tall = TALL_HEIGHT[0] <= b.height <= TALL_HEIGHT[1]
        assert low or tall
        assert b.height <= ws.z_size
        # start (on the floor) and goal footprint clear by load radius 0.05 + margin 0.05
        lo, hi = b.lower[None, :], b.upper[None, :]
        for p in (PAPER_START, PAPER_GOAL):
            d = point_box_distance(np.array([p[0], p[1], 0.0]), lo, hi)[0]
            assert d >= 0.1 - 1e-9
    if len(boxes) >= 2:
        heights = [b.height for b in boxes]
        assert min(heights) <= LOW_HEIGHT[1] and max(heights) >= TALL_HEIGHT[0]
    for a, b in itertools.combinations(boxes, 2):
        dx = max(a.x_min - b.x_max, b.x_min - a.x_max, 0.0)
        dy = max(a.y_min - b.y_max, b.y_min - a.y_max, 0.0)
        assert math.hypot(dx, dy) >= 0.15 - 1e-9


def test_random_layouts_vary_and_cover_one_to_four_boxes() -> None:
    layouts = [random_layout(s) for s in range(200)]
    assert len(set(layouts)) == 200
    assert {len(b) for b in layouts} == {1, 2, 3, 4}
    assert {len(random_layout(s, n_boxes=3)) for s in range(10)} == {3}


# ---------------------------------------------------------------------------
# Sweeps through Dask with a fake run command

FAKE_RUN = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    run = Path(sys.argv[1])
    cfg = json.loads((run / "run.json").read_text())
    p = cfg["params"]
    with open(Path(__file__).with_name("calls.log"), "a") as log:
        log.write(run.name + "\\n")
    if p.get("controller.R_fake", 0) < 0:
        sys.exit("fake run: deliberate crash")
    if p.get("stop_time", 1.0) > 100:
        time.sleep(60)
    t = 10.0 + float(p.get("weights.Q[1]", 0.0)) / 100 + float(p.get("sensor_noise_std", 0.0))
    summary = {"ended": "completed", "planner_status": "reached", "reached_goal": True,
               "transport_time_s": t, "collisions": 0, "sim_time_s": 12.5,
               "wall_time_s": time.perf_counter()}
    (run / "summary.json").write_text(json.dumps(summary))
    """
)


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster of two worker processes for the fake-run sweeps."""
    from distributed import LocalCluster

    c = LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    )
    try:
        yield c.scheduler_address
    finally:
        c.close()


@dataclass
class FakeSweeps:
    """Sweeps with the fake run command: on the module's cluster unless told otherwise."""

    command: list[str]
    log: Path  # one line per run the fake command started
    cluster: str

    def __call__(self, spec: dict, out: Path, **kw: object) -> SweepResult:
        kw.setdefault("scheduler", self.cluster)
        return sweep(spec, out, run_command=self.command, **kw)

    def calls(self) -> list[str]:
        """The runs started so far (their folder names)."""
        return self.log.read_text().split() if self.log.exists() else []


@pytest.fixture
def fake(tmp_path: Path, cluster: str) -> FakeSweeps:
    script = tmp_path / "fake_run.py"
    script.write_text(FAKE_RUN)
    return FakeSweeps([PY, str(script)], tmp_path / "calls.log", cluster)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_failure_and_timeout_are_rows_and_do_not_stop_the_sweep(
    fake: FakeSweeps, tmp_path: Path
) -> None:
    spec = {
        "name": "f",
        "timeout_s": 3.0,
        "case": [
            {"weights.Q[1]": 100.0},
            {"controller.R_fake": -1.0},
            {"stop_time": 1000.0},
            {"obstacles": [[1.1, 1.3, 0.0, 0.1, 0.1]]},  # outside the workspace
            {"weights.Q[1]": 300.0},
        ],
    }
    res = fake(spec, tmp_path / "out")
    status = [r["status"] for r in res.rows]
    assert status == ["ok", "failed", "timeout", "failed", "ok"]
    assert "deliberate crash" in res.rows[1]["error"]
    assert "3 s" in res.rows[2]["error"]
    assert "outside the workspace" in res.rows[3]["error"]
    assert res.rows[0]["transport_time_s"] == pytest.approx(11.0)
    assert res.rows[4]["transport_time_s"] == pytest.approx(13.0)
    assert len(fake.calls()) == 4  # the bad layout never reached a subprocess
    table = _rows(res.table)
    assert [r["status"] for r in table] == status
    assert not (tmp_path / "out" / "runs").exists()  # run folders deleted by default
    assert res.parquet is not None and res.parquet.exists()


def test_resume_skips_finished_runs(fake: FakeSweeps, tmp_path: Path) -> None:
    spec = {"name": "r", "grid": {"weights.Q[1]": [0.0, 100.0, 200.0, 300.0, 400.0]}}
    out = tmp_path / "out"
    first = fake(spec, out, keep_runs=True)
    assert len(fake.calls()) == 5 and first.resumed == 0
    assert all((out / "runs" / r["run"] / "summary.json").exists() for r in first.rows)
    # an interruption after two runs: the journal keeps two rows and a torn line
    journal = out / "runs.jsonl"
    lines = journal.read_text().splitlines()
    journal.write_text("\n".join(lines[:2]) + "\n" + lines[2][:15])
    fake.log.unlink()
    second = fake(spec, out)
    kept = {json.loads(x)["run"] for x in lines[:2]}
    assert second.resumed == 2
    assert sorted(fake.calls()) == sorted(r["run"] for r in first.rows if r["run"] not in kept)
    assert [r["transport_time_s"] for r in second.rows] == pytest.approx(
        [10.0, 11.0, 12.0, 13.0, 14.0]
    )
    fake.log.unlink()
    third = fake(spec, out)
    assert third.resumed == 5 and fake.calls() == []


def test_same_seed_same_table_and_local_cluster_by_default(
    fake: FakeSweeps, tmp_path: Path
) -> None:
    spec = {
        "name": "d",
        "seed": 11,
        "grid": {"weights.Q[1]": [100.0, 200.0]},
        "random": {"samples": 3, "sensor_noise_std": {"uniform": [0.0, 0.01]}},
    }
    a = fake(spec, tmp_path / "a", workers=1, scheduler=None)  # its own LocalCluster
    b = fake(spec, tmp_path / "b")
    ta, tb = _rows(a.table), _rows(b.table)
    for r in ta + tb:
        for c in WALL_COLUMNS:
            r.pop(c)
    assert ta == tb and len(ta) == 6
    for r in ta:  # the fake figure is an independent function of the drawn parameters
        expected = 10.0 + float(r["weights.Q[1]"]) / 100 + float(r["sensor_noise_std"])
        assert float(r["transport_time_s"]) == pytest.approx(expected)
    assert a.plots and all(p.stat().st_size > 0 for p in a.plots)


# ---------------------------------------------------------------------------
# A real sweep through separate scheduler and worker processes


@pytest.fixture(scope="session")
def fmus_built(built_fmus: Path) -> Path:
    """The FMUs in fmus/build, built once per run (safe beside other xdist workers)."""
    assert all((built_fmus / f).exists() for f in FMU_FILES.values())
    return built_fmus


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def test_real_sweep_on_a_separate_scheduler_and_worker(fmus_built: Path, tmp_path: Path) -> None:
    dask = str(Path(PY).with_name("dask"))
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = [open(tmp_path / n, "w") for n in ("scheduler.log", "worker.log")]
    procs: list[subprocess.Popen] = []
    try:
        procs.append(
            subprocess.Popen(
                [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                stdout=logs[0],
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        procs.append(
            subprocess.Popen(
                [dask, "worker", address, *WORKER_ARGS],
                stdout=logs[1],
                stderr=subprocess.STDOUT,
                start_new_session=True,
                cwd=tmp_path,
            )
        )
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        sweep_file = tmp_path / "tiny.toml"
        sweep_file.write_text(
            textwrap.dedent(
                """
                name = "tiny"
                timeout_s = 120
                [base]
                stop_time = 0.3
                [grid]
                layout_seed = [3, 4]
                """
            )
        )
        out = tmp_path / "out"
        t0 = time.monotonic()
        argv = ["sweep", str(sweep_file), "--scheduler", address, "--out", str(out)]
        done = subprocess.run(
            [PY, "-m", "crane_cosim.app.cli", *argv],
            capture_output=True,
            text=True,
            timeout=180,
            cwd=ROOT,
        )
        assert done.returncode == 0, done.stdout + done.stderr
        assert time.monotonic() - t0 < 180
        rows = _rows(out / "sweep.csv")
        assert [r["status"] for r in rows] == ["ok", "ok"]
        assert [int(r["layout_seed"]) for r in rows] == [3, 4]
        assert [int(r["n_obstacles"]) for r in rows] == [
            len(random_layout(3)),
            len(random_layout(4)),
        ]
        for r in rows:
            assert float(r["sim_time_s"]) == pytest.approx(0.3, abs=1e-9)
            assert r["ended"] == "completed"
            assert math.isfinite(float(r["max_swing_deg"]))
        assert "2 runs: 2 ok" in done.stdout
    finally:
        for p in reversed(procs):
            _stop(p)
        for f in logs:
            f.close()
