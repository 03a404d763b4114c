"""A whole FMU paper run as ``crane-cosim run`` makes it, timed from FMUs loaded to last row.

Run by hand. Each run starts a fresh interpreter with a source tree on
``PYTHONPATH`` and runs a shipped scenario of that tree (default
``paper_2dof_case2``, its own stop time: 60 s for the paper) through
``crane_cosim.app.run.run_scenario``, the code behind ``crane-cosim run
SCENARIO --no-plots`` (the four pythonfmu FMUs of the tree's ``fmus/build``,
``results.csv`` of every tick, the non-finite guards, the crane summary).
Two instants are taken inside the child, in wall and in process CPU time:

- *loaded*: after the last of the four FMUs is instantiated (extraction,
  ``fmi2Instantiate`` and the adapters' imports done);
- *last row*: after the results file is written and closed
  (``CsvObserver.finish``).

Their difference is the figure of issue 17 ("from FMUs loaded to the last row
written"), reported with the whole ``run_scenario`` call besides. The imports
of numpy, scipy and python-control come before either instant. With ``--tree
NAME=PATH`` given more than once the trees run in alternation, so that they
see the same load; every tree must have its FMUs built
(``python -m crane_cosim.fmus.build fmus/build`` in it). The report holds
medians over ``--runs`` and the ``results.csv`` sha256 of each tree.

Usage::

    .venv/bin/python -m benchmarks.whole_run --runs 5 --json
    .venv/bin/python -m benchmarks.whole_run --tree before=/tmp/main --tree after=. --runs 5
    .venv/bin/python -m benchmarks.whole_run --native --runs 3 --json

``--native`` swaps the C plant and controller of ``native/`` (built once into
the temporary folder by this tree's ``native.build``, the same files for every
tree) in for the pythonfmu ones, as ``crane-cosim run --swap`` does; ``--swap
INSTANCE=FILE.fmu`` swaps any other FMU.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.common import add_tree_arguments, print_report, source_trees


def _child(scenario: str, out: str, swaps: tuple[str, ...] = ()) -> dict[str, Any]:
    """In the fresh interpreter: one ``run_scenario`` with the two instants taken."""
    import dataclasses
    import hashlib

    import control  # noqa: F401  (what the FMUs import: before either instant)
    import scipy.signal  # noqa: F401
    from crane_cosim.master import run as master_run
    from crane_cosim.master.engine.fmpy_slave3 import open_fmu_slave
    from crane_cosim.master.run import RunOptions

    from crane_cosim.app.run import run_scenario

    marks: dict[str, tuple[float, float]] = {}

    def now() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    def loaded(c: Any) -> Any:
        slave = open_fmu_slave(c.fmu, c.name)
        marks["loaded"] = now()  # the last one made wins
        return slave

    class TimedCsv(master_run.CsvObserver):
        def finish(self, execution: Any, error: BaseException | None) -> None:
            super().finish(execution, error)
            marks["last_row"] = now()

    master_run.CsvObserver = TimedCsv  # the name run_ssp makes its observer with
    opts = RunOptions(out_dir=Path(out), plots=False, progress=False, swaps=tuple(swaps))
    start = now()
    if hasattr(opts, "fmu_slave"):  # the in-process FMU factory is a run option
        report = run_scenario(scenario, dataclasses.replace(opts, fmu_slave=loaded))
    else:  # (trees before that: a keyword of run_scenario)
        report = run_scenario(scenario, opts, fmu_slave=loaded)
    end = now()
    with open(Path(out) / "results.csv", "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    (w0, c0), (w1, c1) = marks["loaded"], marks["last_row"]
    return {
        "ended": report.summary.get("ended"),
        "sim_time_s": report.summary.get("sim_time_s"),
        "loaded_to_last_row_wall_s": w1 - w0,
        "loaded_to_last_row_cpu_s": c1 - c0,
        "run_scenario_wall_s": end[0] - start[0],
        "run_scenario_cpu_s": end[1] - start[1],
        "until_loaded_wall_s": w0 - start[0],
        "until_loaded_cpu_s": c0 - start[1],
        "sha256": digest,
    }


def _run(tree: Path, scenario: str, work: Path, swaps: tuple[str, ...] = ()) -> dict[str, Any]:
    res = work / "child.json"
    code = (
        "import json,sys,os; "
        "import importlib.util as u; s=u.spec_from_file_location('wr', sys.argv[1]); "
        "m=u.module_from_spec(s); s.loader.exec_module(m); "
        "r=m._child(sys.argv[2], sys.argv[3], tuple(json.loads(sys.argv[5]))); "
        "open(sys.argv[4],'w').write(json.dumps(r)); "
        "os._exit(0)"  # no teardown with pythonfmu FMUs loaded (see master/othertools.py)
    )
    env = {**os.environ, "PYTHONPATH": str(tree), "OPENBLAS_NUM_THREADS": "1"}
    env["OMP_NUM_THREADS"] = "1"
    path = tree / "scenarios" / scenario
    args = [sys.executable, "-c", code, __file__, str(path), str(work / "out"), str(res)]
    args.append(json.dumps(list(swaps)))
    subprocess.run(args, cwd=tree, env=env, check=True)
    return json.loads(res.read_text())


_KEYS = (
    "loaded_to_last_row_cpu_s",
    "loaded_to_last_row_wall_s",
    "run_scenario_cpu_s",
    "run_scenario_wall_s",
    "until_loaded_cpu_s",
    "until_loaded_wall_s",
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_tree_arguments(ap)
    ap.add_argument("--scenario", default="paper_2dof_case2", help="a folder of scenarios/")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument(
        "--swap", action="append", default=[], help="INSTANCE=FILE.fmu, as crane-cosim run --swap"
    )
    ap.add_argument(
        "--native",
        action="store_true",
        help="swap in the native (C) plant and controller, built once by this tree's native.build",
    )
    args = ap.parse_args(argv)
    trees = source_trees(args.tree)
    report: dict[str, Any] = {
        "scenario": args.scenario,
        "runs": args.runs,
        "load_average_1min": [os.getloadavg()[0]],
    }
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory(prefix="whole-run-") as tmp:
        swaps = tuple(args.swap)
        if args.native:
            from native.build import build_native_controller, build_native_plant

            out = Path(tmp) / "native"
            plant, controller = build_native_plant(out), build_native_controller(out)
            swaps += (f"plant={plant}", f"controller={controller}")
        report["swaps"] = list(swaps)
        for i in range(args.runs):
            for name, tree in trees.items():
                r = _run(tree, args.scenario, Path(tmp), swaps)
                runs[name].append(r)
                print(
                    f"  run {i + 1}/{args.runs} {name}: loaded to last row "
                    f"{r['loaded_to_last_row_cpu_s']:.3f} s CPU, "
                    f"{r['loaded_to_last_row_wall_s']:.3f} s wall ({r['ended']})",
                    file=sys.stderr,
                )
    report["load_average_1min"].append(os.getloadavg()[0])
    for name, rs in runs.items():
        report[name] = {
            **{f"{k}_median": statistics.median(r[k] for r in rs) for k in _KEYS},
            "loaded_to_last_row_cpu_all_s": [r["loaded_to_last_row_cpu_s"] for r in rs],
            "loaded_to_last_row_wall_all_s": [r["loaded_to_last_row_wall_s"] for r in rs],
            "sim_time_s": rs[0]["sim_time_s"],
            "ended": sorted({r["ended"] for r in rs}),
            "sha256": sorted({r["sha256"] for r in rs}),
        }
    def line(name: str, r: dict[str, Any]) -> str:
        return (
            f"{name}: loaded to last row {r['loaded_to_last_row_cpu_s_median']:.3f} s CPU, "
            f"{r['loaded_to_last_row_wall_s_median']:.3f} s wall; whole call "
            f"{r['run_scenario_cpu_s_median']:.3f} s CPU (medians of {args.runs}); "
            f"results.csv {', '.join(h[:8] for h in r['sha256'])}"
        )

    return print_report(report, args.json, list(runs), line)


if __name__ == "__main__":
    raise SystemExit(main())
