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

With ``--tree NAME=PATH`` (repeatable) the ``master/engine/observers.py`` of
each tree is loaded by file and the trees' observers replay in alternation in
this one process (the same load, the same buffers and this tree's
:class:`~crane_cosim.master.engine.results.Probe`); without, this tree's::

    python -m benchmarks.csv_rows --tree before=/work/wt/base --tree after=. --repeat 5 --json
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import print_report, source_trees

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


def _observer_class(tree: Path) -> type:
    """``CsvObserver`` of ``tree``'s ``master/engine/observers.py``, loaded by file."""
    path = tree / "master" / "engine" / "observers.py"
    spec = importlib.util.spec_from_file_location(f"_observers_{abs(hash(tree))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.CsvObserver


def _once(path: Path, out: Path, observer: type) -> tuple[float, float, int]:
    """One replay: (observer CPU [s], copying CPU [s], rows); ``out`` is the file written."""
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
    obs = observer(out)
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
    ap.add_argument("--repeat", type=int, default=5, help="replays per tree")
    ap.add_argument("--tree", action="append", default=[], help="NAME=PATH of a source tree")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    path = Path(args.results)
    trees = source_trees(args.tree)
    observers = {name: _observer_class(tree) for name, tree in trees.items()}
    runs: dict[str, list[float]] = {name: [] for name in trees}
    rows = 0
    with tempfile.TemporaryDirectory(prefix="csv-rows-") as tmp:
        out = Path(tmp) / "results.csv"
        for _ in range(args.repeat):
            for name, observer in observers.items():
                cpu, _copy, rows = _once(path, out, observer)
                if out.read_bytes() != path.read_bytes():
                    print(
                        f"csv_rows: {name} wrote a file that differs from the input",
                        file=sys.stderr,
                    )
                    return 1
                runs[name].append(cpu)
    report: dict[str, Any] = {"results": str(path), "rows": rows, "identical": True}
    for name, cpus in runs.items():
        med = statistics.median(cpus)
        report[name] = {
            "tree": str(trees[name]),
            "cpu_s": cpus,
            "median_cpu_s": med,
            "best_cpu_s": min(cpus),
            "rows_per_s_median": rows / med,
            "us_per_row_median": 1e6 * med / rows,
        }
    return print_report(
        report,
        args.json,
        list(runs),
        lambda name, r: (
            f"{name}: {rows} rows, median {r['median_cpu_s']:.3f} s CPU, "
            f"{r['rows_per_s_median']:,.0f} rows/s (best {r['best_cpu_s']:.3f} s)"
        ),
    )


if __name__ == "__main__":
    sys.exit(main())
