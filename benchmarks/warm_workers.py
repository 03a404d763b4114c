"""Warm workers against fresh processes on transport runs: same results, runs per minute.

The runs of ``benchmarks/transport.py`` (random layouts ``0 .. N/2-1``, each
without and with sensor noise, settling as ``benchmarks/transport.py`` does,
:data:`crane_cosim.app.crane_sweep.SETTLE_AFTER_S`) are run
twice through :func:`crane_cosim.app.sweep.execute_run`, ``--workers`` at a time: in
fresh ``--run-one`` processes (``RunTask.warm = False``) and in warm workers
(:mod:`crane_cosim.app.warm`). Every warm run's ``results.csv`` is compared byte for byte
with the fresh one, and ``summary.json`` apart from the wall times. Prints the
throughput of both (runs per minute, wall and the workers' CPU) and what it
makes of ``--estimate`` runs.

    .venv/bin/python -m benchmarks.warm_workers                    # 20 runs, 60 s each
    .venv/bin/python -m benchmarks.warm_workers --runs 20 --stop-time 2 --json
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

from crane_cosim.app.crane_sweep import SETTLE_AFTER_S  # noqa: E402
from crane_cosim.app.sweep import RunPoint, RunTask, execute_run  # noqa: E402
from crane_cosim.app.warm import shared_pool  # noqa: E402

__all__ = ["main"]

_WALL = ("wall_time_s", "real_time_factor", "components", "source")


def _tasks(n: int, root: Path, warm: bool, args: argparse.Namespace) -> list[RunTask]:
    out = []
    for i in range(n):
        params = {
            "variant": args.variant,
            "layout_seed": args.first_seed + i // 2,
            "sensor_noise_std": args.noise * (i % 2),
            "stop_time": args.stop_time,
        }
        out.append(
            RunTask(
                point=RunPoint(i, f"run{i}", {}, params),
                run_dir=str(root / ("warm" if warm else "fresh") / f"run{i}"),
                timeout_s=args.timeout,
                settle_after_s=SETTLE_AFTER_S,
                interval=0.01,
                keep=True,
                warm=warm,
                fmu_dir=args.fmu_dir,
            )
        )
    return out


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _batch(tasks: list[RunTask], workers: int) -> tuple[list[dict[str, Any]], float]:
    t0 = time.perf_counter()
    with ThreadPoolExecutor(workers) as ex:
        rows = list(ex.map(execute_run, tasks))
    return rows, time.perf_counter() - t0


def _summary(run_dir: str) -> dict[str, Any]:
    p = Path(run_dir) / "summary.json"
    if not p.exists():
        return {}
    s = json.loads(p.read_text())
    for status in s.get("component_status", {}).values():  # per-FMU wall time: not a result
        status.pop("wall_time_s", None)
    return {k: v for k, v in s.items() if k not in _WALL}


def main(argv: list[str] | None = None) -> int:
    """Command line; exit code 0 when every warm run equals its fresh twin, else 1."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stop-time", type=float, default=60.0, help="[s] simulated at most")
    ap.add_argument("--variant", default="paper_2dof_case2")
    ap.add_argument("--noise", type=float, default=0.003, help="[m] of the noisy runs")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=600.0, help="[s] per run")
    ap.add_argument("--fmu-dir", default=None)
    ap.add_argument("--no-fresh", action="store_true", help="warm runs only (no comparison)")
    ap.add_argument("--estimate", type=int, default=500, help="runs to extrapolate to")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="crane-warm-bench-"))
    report: dict[str, Any] = {"runs": a.runs, "workers": a.workers, "stop_time_s": a.stop_time}
    try:
        for warm in (False, True) if not a.no_fresh else (True,):
            cpu0 = _children_cpu()
            tasks = _tasks(a.runs, root, warm, a)
            rows, wall = _batch(tasks, a.workers)
            if warm:  # end the workers: their CPU time is counted once they are waited for
                shared_pool().close()
            key = "warm" if warm else "fresh"
            report[key] = {
                "wall_s": wall,
                "runs_per_min": 60.0 * a.runs / wall,
                "workers_cpu_s": _children_cpu() - cpu0,
                "statuses": [r["status"] for r in rows],
                "sim_s": sum(_summary(t.run_dir).get("sim_time_s", 0.0) for t in tasks),
                f"minutes_for_{a.estimate}": a.estimate * wall / a.runs / 60.0,
            }
            print(
                f"{key}: {a.runs} runs in {wall:.1f} s = {60 * a.runs / wall:.1f} runs/min "
                f"({a.estimate} runs: {a.estimate * wall / a.runs / 60:.1f} min)",
                file=sys.stderr,
            )
        same = True
        if not a.no_fresh:
            diffs = []
            pairs = zip(_tasks(a.runs, root, False, a), _tasks(a.runs, root, True, a), strict=True)
            for f, w in pairs:
                ra, rb = Path(f.run_dir) / "results.csv", Path(w.run_dir) / "results.csv"
                ok = ra.exists() and rb.exists() and ra.read_bytes() == rb.read_bytes()
                ok = ok and _summary(f.run_dir) == _summary(w.run_dir)
                if not ok:
                    diffs.append(f.point.index)
                    sa, sb = _summary(f.run_dir), _summary(w.run_dir)
                    keys = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
                    print(f"run {f.point.index} differs: {keys or 'results.csv'}", file=sys.stderr)
            report["identical_runs"] = a.runs - len(diffs)
            report["different_runs"] = diffs
            same = not diffs
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if a.json:
        print(json.dumps(report, indent=1))
    else:
        for k in ("fresh", "warm"):
            if k in report:
                r = report[k]
                print(
                    f"| {k} | {r['wall_s']:.1f} s | {r['workers_cpu_s']:.1f} s CPU "
                    f"| {r['sim_s']:.0f} s simulated | {r['runs_per_min']:.1f} runs/min "
                    f"| {a.estimate} runs: {r[f'minutes_for_{a.estimate}']:.1f} min |"
                )
        if "identical_runs" in report:
            print(f"identical results: {report['identical_runs']} of {a.runs}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
