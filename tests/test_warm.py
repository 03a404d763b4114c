"""Warm workers (master.warm): the same results as fresh processes, and their failure paths.

The reference for every warm run is the same run in a fresh ``--run-one``
subprocess (``RunTask.warm = False``): results.csv must be the same bytes and
summary.json the same apart from wall times.
"""

from __future__ import annotations

import json
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from crane_cosim.app.sweep import RunPoint, RunTask, execute_run
from crane_cosim.app.warm import WarmPool, WarmResult

_WALL = ("wall_time_s", "real_time_factor", "components")


def _task(i: int, root: Path, warm: bool, stop: float = 0.6, timeout: float = 300.0) -> RunTask:
    params = {
        "variant": "paper_2dof_case2",
        "layout_seed": i // 2,
        "sensor_noise_std": 0.003 * (i % 2),
        "stop_time": stop,
    }
    return RunTask(
        point=RunPoint(i, f"run{i}", {}, params),
        run_dir=str(root / ("warm" if warm else "fresh") / f"run{i}"),
        timeout_s=timeout,
        settle_after_s=2.5,
        interval=0.01,
        keep=True,
        warm=warm,
    )


def _summary(run_dir: str) -> dict:
    s = json.loads((Path(run_dir) / "summary.json").read_text())
    for status in s.get("component_status", {}).values():  # per-FMU wall time: not a result
        status.pop("wall_time_s", None)
    return {k: v for k, v in s.items() if k not in _WALL and k != "source"}


@pytest.fixture()
def pool(monkeypatch: pytest.MonkeyPatch):
    """A private pool behind ``execute_run`` (``master.warm.shared_pool``), closed after."""
    import crane_cosim.app.warm

    seen: list[WarmResult] = []
    p = WarmPool(on_run=seen.append)
    monkeypatch.setattr(crane_cosim.app.warm, "shared_pool", lambda: p)
    p.seen = seen  # type: ignore[attr-defined]
    yield p
    p.close()


def test_warm_runs_equal_fresh_runs(built_fmus: Path, tmp_path: Path, pool) -> None:
    """4 runs (2 layouts, with and without noise) in 2 warm workers = 4 fresh processes.

    ``benchmarks/warm_workers.py`` does the same on 20 runs (and times both).
    """
    n = 4
    with ThreadPoolExecutor(2) as ex:
        fresh = list(ex.map(lambda i: execute_run(_task(i, tmp_path, False)), range(n)))
        warm = list(ex.map(lambda i: execute_run(_task(i, tmp_path, True)), range(n)))
    assert [r["status"] for r in fresh] == ["ok"] * n, [r["error"] for r in fresh]
    assert [r["status"] for r in warm] == ["ok"] * n, [r["error"] for r in warm]
    for i in range(n):
        a, b = _task(i, tmp_path, False).run_dir, _task(i, tmp_path, True).run_dir
        assert (Path(a) / "results.csv").read_bytes() == (Path(b) / "results.csv").read_bytes()
        assert _summary(a) == _summary(b)
    # the warm runs really were warm: at most one load per worker, then resets
    assert len(pool.seen) == n
    assert sum(r.reused for r in pool.seen) >= n - 2


def test_timeout_kills_the_worker_and_the_next_run_gets_a_new_one(
    built_fmus: Path, tmp_path: Path, pool
) -> None:
    slow = execute_run(_task(0, tmp_path, True, stop=60.0, timeout=1.0))
    assert slow["status"] == "timeout"
    assert pool.seen[-1].returncode is None
    ok = execute_run(_task(1, tmp_path, True))
    assert ok["status"] == "ok", ok["error"]
    assert not pool.seen[-1].reused  # a new worker: the killed one's instances are gone


def test_a_changed_fmu_under_a_loaded_identifier_gets_a_fresh_worker(
    built_fmus: Path, tmp_path: Path, pool
) -> None:
    """pythonfmu imports an FMU's module once per process: new bytes need a new worker."""
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for f in built_fmus.glob("*.fmu"):
        (fmus / f.name).write_bytes(f.read_bytes())
    first = execute_run(_replace_fmu_dir(_task(0, tmp_path, True), fmus))
    assert first["status"] == "ok", first["error"]
    with zipfile.ZipFile(fmus / "CranePlant.fmu", "a") as z:
        z.comment = b"other bytes, same model identifier"
    second = execute_run(_replace_fmu_dir(_task(1, tmp_path, True), fmus))
    assert second["status"] == "ok", second["error"]
    assert not pool.seen[-1].reused  # refused by the old worker, run in a new one
    ref = execute_run(_replace_fmu_dir(_task(1, tmp_path, False), fmus))
    a, b = _task(1, tmp_path, True).run_dir, _task(1, tmp_path, False).run_dir
    assert ref["status"] == "ok"
    assert (Path(a) / "results.csv").read_bytes() == (Path(b) / "results.csv").read_bytes()


def _replace_fmu_dir(task: RunTask, fmu_dir: Path) -> RunTask:
    from dataclasses import replace

    return replace(task, fmu_dir=str(fmu_dir))


def test_a_bad_scenario_is_a_failed_row_and_the_worker_lives_on(
    built_fmus: Path, tmp_path: Path, pool
) -> None:
    from dataclasses import replace

    bad = _task(0, tmp_path, True)
    bad = replace(bad, point=replace(bad.point, params={**bad.point.params, "planner.mode": 7}))
    row = execute_run(bad)
    assert row["status"] == "failed"
    assert "mode" in row["error"]
    ok = execute_run(_task(1, tmp_path, True))
    assert ok["status"] == "ok", ok["error"]


def test_adapter_reset_returns_to_the_instantiated_state() -> None:
    """CraneSlave.reset (for hosts that call it; pythonfmu 0.7.0 re-creates the instance):
    after a run with other parameters, reset + the first run's calls = a fresh instance."""
    import tempfile

    from crane_cosim.fmus.crane_plant import CranePlant

    def run(s: CranePlant, L0: float, n: int) -> list[float]:
        decl = {v.name: v for v in s.VARIABLES}
        s._set(decl["L0"], L0)
        s._set(decl["linear"], False)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        for k in range(n):
            s.set_real([0, 1, 2], [0.5, -0.3, 0.2])
            assert s.do_step(k * 1e-3, 1e-3)
        return s.get_real(list(range(100, 112)))

    kw = {"instance_name": "plant", "resources": tempfile.gettempdir()}
    used, fresh = CranePlant(**kw), CranePlant(**kw)
    queue = used.log_queue
    run(used, 0.3, 50)
    used.reset()
    assert used.phase == "instantiated" and used.log_queue is queue
    assert run(used, 0.45, 200) == run(fresh, 0.45, 200)
