"""Rows per second of the master's CSV writer, replaying a results file through it.

Run by hand. The rows of an existing ``results.csv`` (default: the paper run
``/tmp/baseline/paper_2dof_case2/results.csv``) are put, one tick at a time,
into published buffers (the columns whose values are all whole numbers
written without a point as integers, the rest as reals), and a
:class:`~crane_cosim.master.engine.observers.CsvObserver` records them all; the
file it writes must be the input, byte for byte. What is timed (process CPU,
best of ``--repeat``) is the observer's ``observe`` calls and its ``finish``,
i.e. reading the values from the buffers, formatting and writing; copying a
row into the buffers is timed separately and subtracted.

The observer comes from whatever source tree is first on ``PYTHONPATH``, so
that two trees compare with the same script::

    PYTHONPATH=/work/wt/base python benchmarks/csv_rows.py --json
    PYTHONPATH=. python benchmarks/csv_rows.py --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

_DEFAULT = "/tmp/baseline/paper_2dof_case2/results.csv"


class _Replay:
    """The part of an execution an observer uses: the outputs and a probe of them."""

    def __init__(self, names: list[str], integer: list[bool]) -> None:
        from crane_cosim.master.engine.results import Probe

        self._names = names
        self.published = {
            "real": np.zeros(integer.count(False)),
            "integer": np.zeros(integer.count(True), np.int32),
        }
        counts = {"real": 0, "integer": 0}
        self._located = []
        for is_int in integer:
            kind = "integer" if is_int else "real"
            self._located.append((kind, counts[kind]))
            counts[kind] += 1
        self._probe_type = Probe

    def output_names(self) -> list[str]:
        return list(self._names)

    def probe(self, names: list[str]) -> Any:
        return self._probe_type.over(self.published, names, self._located)


def _once(path: Path, out: Path) -> tuple[float, float, int]:
    """One replay: (observer CPU [s], copying CPU [s], rows); ``out`` is the file written."""
    from crane_cosim.master.engine.observers import CsvObserver

    lines = path.read_text().splitlines()
    names = lines[0].split(",")[1:]
    cells = [line.split(",") for line in lines[1:]]
    integer = [all(r[j].lstrip("-").isdigit() for r in cells) for j in range(1, len(names) + 1)]
    table = np.array(cells, float)
    times = table[:, 0].tolist()
    ex = _Replay(names, integer)
    real, ints = ex.published["real"], ex.published["integer"]
    is_int = np.array(integer)
    real_rows = table[:, 1:][:, ~is_int].copy()
    int_rows = table[:, 1:][:, is_int].astype(np.int32)
    obs = CsvObserver(out)
    obs.start(ex)
    observe = obs.observe
    c0 = time.process_time()
    for i, t in enumerate(times):
        real[:] = real_rows[i]
        ints[:] = int_rows[i]
        observe(ex, i, t)
    obs.finish(ex, None)
    c1 = time.process_time()
    for i in range(len(times)):
        real[:] = real_rows[i]
        ints[:] = int_rows[i]
    c2 = time.process_time()
    return (c1 - c0) - (c2 - c1), c2 - c1, len(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=_DEFAULT, help="a results.csv to replay")
    ap.add_argument("--repeat", type=int, default=5, help="replays; the best is reported")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    import crane_cosim.master as master

    path = Path(args.results)
    runs = []
    with tempfile.TemporaryDirectory(prefix="csv-rows-") as tmp:
        out = Path(tmp) / "results.csv"
        for _ in range(args.repeat):
            cpu, _copy, rows = _once(path, out)
            if out.read_bytes() != path.read_bytes():
                print("csv_rows: the file written differs from the input", file=sys.stderr)
                return 1
            runs.append(cpu)
    best = min(runs)
    report = {
        "tree": str(Path(master.__file__).parents[1]),
        "rows": rows,
        "observer_cpu_s": runs,
        "best_cpu_s": best,
        "rows_per_s": rows / best,
        "us_per_row": 1e6 * best / rows,
        "identical": True,
    }
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"{report['tree']}: {rows} rows, {best:.3f} s CPU, {rows / best:,.0f} rows/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
