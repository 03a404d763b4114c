"""CPU of the direct floor of the paper run and its split by block, for one or two source trees.

Run by hand. Each run starts a fresh interpreter with the given source tree on
``PYTHONPATH`` and drives that tree's own direct floor
(``benchmarks/cosim_contenders.py``'s ``drive_direct``: the cores in one
Python loop, no FMI) over the paper SSP twice: once plain, for the CPU time of the
loop, and once with its block timers switched to process CPU time, for the
split (the timers add their own cost, about 0.1 us per call, to that run).
With ``--tree NAME=PATH`` given twice the trees run in alternation, so that
both see the same load; the report holds medians over ``--runs``. The modules'
byte code is cached in the work folder by one untimed run per tree first (as an
installed package has it, whatever ``PYTHONDONTWRITEBYTECODE`` says); ``--cold``
compiles every import from source in every run instead. ``setup`` is the CPU
spent in the first drive building the adapters and cores (``_adapters``,
``native_cores``: the SSP read, the modules they import, the cores' design).

Usage::

    .venv/bin/python -m benchmarks.direct_split --runs 3 --json
    .venv/bin/python -m benchmarks.direct_split --tree before=/tmp/main --tree after=. --runs 3
    .venv/bin/python -m benchmarks.direct_split --native --runs 3  # every compiled core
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

_BLOCKS = ("plant", "controller", "sensor", "planner", "recording")


def _child(tree: str, ssp: str, sig: str, csv: str, core: str = "0") -> dict[str, Any]:
    """In the fresh interpreter: both drives of the direct floor, timed in CPU.

    ``core`` "1": the plant and controller on their compiled cores (``drive_direct``'s
    ``core``)."""
    import hashlib

    try:  # the contenders' own module (benchmarks/cosim_contenders.py), or the older layout
        from benchmarks import cosim_contenders as cs

        drive = cs.drive_direct
    except ImportError:
        import cosim_speed as cs  # type: ignore[no-redef]

        drive = cs._drive_direct
    cs._preload()
    setup = [0.0]  # CPU in building the adapters and cores (with the imports they make)

    def timed(fn: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            c = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                setup[0] += time.process_time() - c

        return call

    for name in ("_adapters", "native_cores"):
        if hasattr(cs, name):
            setattr(cs, name, timed(getattr(cs, name)))
    job = {"ssp": ssp, "csv": csv, **json.loads(Path(sig).read_text())}
    kw = {"core": 1} if core == "1" else {}
    c0 = time.process_time()
    drive(job, **kw)
    cpu = time.process_time() - c0
    setup_cpu = setup[0]
    with open(csv, "rb") as f:
        data = f.read()
    time.perf_counter = time.process_time  # the block timers count CPU now
    res = drive(job, shares=True, **kw)

    return {
        "cpu_s": cpu,
        "setup_cpu_s": setup_cpu,
        "blocks_cpu_s": res["blocks_s"],
        "sha256": hashlib.sha256(data).hexdigest(),
    }


def _run(
    tree: Path, ssp: Path, sig: Path, work: Path, core: int = 0, pycache: Path | None = None
) -> dict[str, Any]:
    """One child run; ``pycache``: the byte-code cache folder of its imports (None: as the
    environment says, e.g. ``PYTHONDONTWRITEBYTECODE``)."""
    out = work / "child.json"
    code = (
        "import json,sys; "
        "import importlib.util as u; s=u.spec_from_file_location('ds', sys.argv[2]); "
        "m=u.module_from_spec(s); s.loader.exec_module(m); "
        "r=m._child(sys.argv[1], *sys.argv[3:6], *sys.argv[7:]); "
        "open(sys.argv[6],'w').write(json.dumps(r))"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join((str(tree), str(tree / "benchmarks"))),  # old layouts too
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
    }
    if pycache is not None:  # compiled once (the warm-up run), as an installed package is
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache)  # mirrors each source's absolute path
    subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            str(tree),
            __file__,
            str(ssp),
            str(sig),
            str(work / "d.csv"),
            str(out),
            *(["1"] if core else []),
        ],
        cwd=tree,  # the tree first on the module path (cwd, then PYTHONPATH)
        env=env,
        check=True,
    )
    return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_tree_arguments(ap)
    ap.add_argument(
        "--fmu-dir", type=Path, default=None, help="crane FMUs for the SSP (default: build)"
    )
    ap.add_argument("--native", action="store_true", help="the compiled plant and controller cores")
    ap.add_argument(
        "--cold",
        action="store_true",
        help="no byte-code cache: every run compiles the modules it imports from source",
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    trees = source_trees(args.tree)
    from benchmarks import cosim_speed as cs

    report: dict[str, Any] = {
        "runs": args.runs,
        "core": "native" if args.native else "python",
        "bytecode_cache": not args.cold,
        "load_average_1min": [os.getloadavg()[0]],
    }
    with tempfile.TemporaryDirectory(prefix="direct-split-") as tmp:
        work = Path(tmp)
        ssp, sig = cs._build_crane(work, args.fmu_dir, 60.0)
        sig_path = work / "sig.json"
        sig_path.write_text(json.dumps(sig))
        runs: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
        pycache = None if args.cold else work / "pycache"
        if pycache is not None:  # one untimed run per tree writes its byte code
            for tree in trees.values():
                _run(tree, ssp, sig_path, work, int(args.native), pycache)
        for i in range(args.runs):
            for name, tree in trees.items():
                runs[name].append(_run(tree, ssp, sig_path, work, int(args.native), pycache))
                print(
                    f"  run {i + 1}/{args.runs} {name}: {runs[name][-1]['cpu_s']:.3f} s CPU",
                    file=sys.stderr,
                )
    report["load_average_1min"].append(os.getloadavg()[0])
    for name, rs in runs.items():
        med = {b: statistics.median(r["blocks_cpu_s"][b] for r in rs) for b in _BLOCKS}
        total = statistics.median(r["cpu_s"] for r in rs)
        report[name] = {
            "cpu_median_s": total,
            "cpu_all_s": [r["cpu_s"] for r in rs],
            "blocks_cpu_median_s": med,
            "setup_cpu_median_s": statistics.median(r["setup_cpu_s"] for r in rs),
            "sha256": sorted({r["sha256"] for r in rs}),
        }
    def line(name: str, r: dict[str, Any]) -> str:
        split = ", ".join(f"{b} {v:.3f}" for b, v in r["blocks_cpu_median_s"].items())
        split += f", setup {r['setup_cpu_median_s']:.3f}"
        return f"{name}: {r['cpu_median_s']:.3f} s CPU (median of {args.runs}); {split}"

    return print_report(report, args.json, list(runs), line)


if __name__ == "__main__":
    raise SystemExit(main())
