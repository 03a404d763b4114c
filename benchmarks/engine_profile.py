"""Run the paper SSD in our engine for a profiler (by hand; not a timed test).

All outputs are recorded every 50 ticks, as in ``cosim_speed.py``'s ``ours``;
the script prints the set-up and loop CPU times and each component's
``do_step`` wall time. Profile it with, for example::

    py-spy record -r 500 -f raw -o prof.txt -- \\
        .venv/bin/python -m benchmarks.engine_profile --stop-time 20
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from crane_cosim.master.observers import CsvObserver
from crane_cosim.master.ssp import open_system

from benchmarks.common import run_in_process

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Run once; print the CPU times [s]."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ssd", default=str(ROOT / "scenarios/paper_2dof_case2/SystemStructure.ssd"))
    ap.add_argument("--stop-time", type=float, default=10.0, help="[s]")
    ap.add_argument("--csv", default="engine_profile.csv", help="results file")
    args = ap.parse_args(argv)
    with open_system(args.ssd) as loaded:
        spec = replace(loaded.spec, stop_time=args.stop_time)
        obs = CsvObserver(args.csv, None, decimation=50, flush_every=1000)
        c0 = time.process_time()
        result, c1 = run_in_process(spec, [obs], time.process_time)
        c2 = time.process_time()
    walls = ", ".join(f"{n} {s.wall_time:.3f}" for n, s in result.components.items())
    print(f"set-up CPU {c1 - c0:.3f} s, loop CPU {c2 - c1:.3f} s; do_step wall [s]: {walls}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
