"""Throughput of crane sweeps on a local Dask cluster (run by hand, not a test).

Runs the layout set (``layout_seed`` 0..N-1, :func:`crane_cosim.app.layouts.random_layout`)
with 1 and with 2 local worker processes and prints, as a Markdown table:

- runs per second, over the whole :func:`crane_cosim.app.sweep.sweep` call (cluster
  start and shutdown included) and over the run phase only (the cluster's
  start-up, measured separately, subtracted);
- the speed-up of 2 workers over 1 (target on a 2-core machine: >= 1.8x);
- where a run's time goes: the Dask task round trip of a no-op, the fresh
  subprocess (interpreter, imports, FMU loading) and the simulation itself.

Usage::

    .venv/bin/python -m benchmarks.sweep_throughput                 # 200 layouts, 2 s each
    .venv/bin/python -m benchmarks.sweep_throughput --layouts 40 --stop-time 1
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from crane_cosim.app.sweep import SweepResult, parse_sweep, sweep  # noqa: E402

__all__ = ["main"]


def _noop() -> int:
    return 0


def _dask_overhead(workers: int = 1, n: int = 200) -> tuple[float, float, float]:
    """(cluster start and shutdown [s], round trip of one no-op task [s], no-op rate [1/s])."""
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=workers,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    start = time.perf_counter() - t0
    try:
        client.submit(_noop, pure=False).result()  # warm-up
        t0 = time.perf_counter()
        for _ in range(n):
            client.submit(_noop, pure=False).result()
        trip = (time.perf_counter() - t0) / n
        t0 = time.perf_counter()
        client.gather([client.submit(_noop, pure=False) for _ in range(n)])
        rate = n / (time.perf_counter() - t0)
    finally:
        t0 = time.perf_counter()
        client.close()
        cluster.close()
        start += time.perf_counter() - t0
    return start, trip, rate


def _run(n: int, stop_time: float, workers: int, out: Path) -> tuple[float, SweepResult]:
    spec = parse_sweep(
        {
            "name": f"throughput_{workers}w",
            "base": {"stop_time": stop_time},
            "grid": {"layout_seed": {"range": [0, n]}},
            "settle_after_s": False,
            "timeout_s": 600,
        }
    )
    t0 = time.perf_counter()
    res = sweep(spec, out, workers=workers, plots=False)
    return time.perf_counter() - t0, res


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--layouts", type=int, default=200, help="layout seeds 0..N-1 (200)")
    p.add_argument("--stop-time", type=float, default=2.0, help="simulated time per run [s]")
    p.add_argument("--workers", default="1,2", help="worker counts to compare (1,2)")
    a = p.parse_args(argv)
    counts = [int(w) for w in a.workers.split(",")]
    overhead = {w: _dask_overhead(w) for w in counts}
    _, trip, noop_rate = overhead[counts[0]]
    print(f"# {a.layouts} layouts, stop time {a.stop_time:g} s, {os.cpu_count()} CPUs")
    print(f"# load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results = {}
    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        for w in counts:
            wall, res = _run(a.layouts, a.stop_time, w, Path(tmp) / f"w{w}")
            bad = len(res.rows) - res.count("ok")
            results[w] = (wall, res)
            print(f"# {w} worker(s): {wall:.1f} s, {bad} runs not ok", file=sys.stderr)
    print(f"# load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    print("| workers | runs | wall [s] | runs/s (whole sweep) | runs/s (run phase) | speed-up |")
    print("|---|---|---|---|---|---|")
    base_rate = None
    for w in counts:
        wall, res = results[w]
        n = len(res.rows)
        phase = max(wall - overhead[w][0], 1e-9)
        rate = n / phase
        base_rate = base_rate or rate
        print(f"| {w} | {n} | {wall:.1f} | {n / wall:.3f} | {rate:.3f} | {rate / base_rate:.2f}x |")
    one = results[counts[0]][1]
    task = statistics.mean(r["wall_time_s"] for r in one.rows if r.get("wall_time_s"))
    sim = statistics.mean(r["run_wall_time_s"] for r in one.rows if r.get("run_wall_time_s"))
    print()
    print("| per run (1 worker) | time |")
    print("|---|---|")
    for w in counts:
        print(f"| LocalCluster start + shutdown ({w} workers) | {overhead[w][0]:.2f} s |")
    print(f"| Dask round trip of a no-op task | {1e3 * trip:.2f} ms |")
    print(f"| Dask no-op throughput (batch) | {noop_rate:.0f} tasks/s |")
    print(f"| whole run task (mean) | {task:.2f} s |")
    print(f"| of which run_scenario (FMU load + simulation) | {sim:.2f} s |")
    print(f"| of which fresh subprocess start-up and imports | {task - sim:.2f} s |")
    print(f"| Dask overhead / run task | {100 * trip / task:.3f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
