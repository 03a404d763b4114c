"""Speed of our master against libcosim, Ecos and the direct-call floor (run by hand).

Cases
-----
``paper`` (default)
    The paper's 2-DOF experiment (``crane_cosim.master.scenario.CraneScenario()``: Case 2,
    60 s, plant and controller at 1 ms, sensor and planner at 50 ms), packed
    once as an SSP, run in one fresh process per contender and run, the
    contenders in alternation (round robin), ``--runs`` times each:

    - ``ours``: our engine through FMPy (what ``crane_cosim.master.othertools`` does for
      ``ours``, plus the per-component wall times);
    - ``libcosim``: ``crane_cosim.master.othertools._drive_libcosim`` (libcosimpy);
    - ``ecos_pinned``: ``crane_cosim.master.othertools._drive_ecos`` (pinned to one core);
    - ``ecos``: the same driver with the pinning disabled (Ecos as installed:
      its TBB pool steps the instances on parallel threads);
    - ``direct``: the same ``crane_components`` cores, built by the adapters'
      own code, called in one Python loop with the same Jacobi semantics and
      the same recording, no FMI at all (the floor);
    - ``native``: ours with the C plant and controller (``CranePlantNative.fmu``,
      ``AntiSwayControllerNative.fmu``, built by ``crane_cosim.fmus.native``) swapped in;
    - ``adapters`` (diagnostic, not by default): the adapters of ``fmus/*.py``
      driven from Python without FMI.

    Every contender records every output every 50 ms to a CSV file, and is
    timed inside its process from before its FMUs are loaded to after the
    last row is written (interpreter start and the import of numpy, scipy and
    python-control, shared by all, excluded). The table gives the median and
    the ratios to ours.
``--chain``
    N trivial FMUs (``benchmarks/chain_fmus``, ``y = u + 1``) in a chain,
    N = 2, 4, 8, 16, 10 s at 1 ms, in ours, libcosim and Ecos (pinned), and a
    plain Python loop; the slope of the wall time over N gives each master's
    cost per FMU and per step.
``--calls``
    Per-call costs of ``fmi2DoStep``, ``fmi2GetReal`` and ``fmi2SetReal`` on one
    trivial pythonfmu FMU, through our bound calls and through FMPy's wrappers,
    next to the Python work of the same methods called without FMI.
``--memory``
    One hour of simulated time at 1 ms in our master, all outputs streamed to
    disk every 10 ms: peak resident memory (``ru_maxrss``) and its growth.
``--shares``
    Where the time of the direct floor goes: each block's share.

Usage::

    .venv/bin/python benchmarks/cosim_speed.py                   # paper case, 3 runs
    .venv/bin/python benchmarks/cosim_speed.py --runs 5 --json
    .venv/bin/python benchmarks/cosim_speed.py --chain --calls --memory --shares
    .venv/bin/python benchmarks/cosim_speed.py --contenders ours,direct --stop-time 10
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

__all__ = ["CONTENDERS", "main"]

#: Contenders of the paper case, in the order of the table.
CONTENDERS = ("ours", "libcosim", "ecos", "ecos_pinned", "direct", "native", "adapters")
_CHAIN_CONTENDERS = ("ours", "libcosim", "ecos_pinned", "direct")
_JSON_KEYS = {c: f"{c}_s" for c in CONTENDERS}
_CHAIN_SCRIPT = ROOT / "benchmarks" / "chain_fmus" / "crane_cosim_chain_link.py"
_SLOW = 50  # recording interval of the paper case [ticks]: the slow components' step


# =========================================================================== parent side
def _machine() -> str:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical CPUs, Linux {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {}
    for pkg in ("fmpy", "pythonfmu", "libcosimpy", "ecospy", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def _env(contender: str) -> dict[str, str]:
    from crane_cosim.master.othertools import tool_environment

    return tool_environment("ecos" if contender.startswith("ecos") else "ours")


def _child(job: dict[str, Any], work: Path, timeout: float) -> dict[str, Any]:
    """Run ``job`` in a fresh interpreter; return what it reported."""
    job_path = work / f"job_{os.getpid()}_{time.monotonic_ns()}.json"
    out_path = job_path.with_suffix(".out.json")
    job = {**job, "out": str(out_path)}
    job_path.write_text(json.dumps(job))
    try:
        proc = subprocess.run(
            [sys.executable, str(Path(__file__).resolve()), "--child", str(job_path)],
            env=_env(job["contender"]),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return {"ok": False, "error": f"no result within {timeout:g} s"}
    finally:
        job_path.unlink(missing_ok=True)
    if not out_path.exists():
        tail = (proc.stderr or "").strip().splitlines()[-1:] or [f"exit {proc.returncode}"]
        return {"ok": False, "error": tail[0]}
    res = json.loads(out_path.read_text())
    out_path.unlink()
    return res


def _build_crane(work: Path, fmu_dir: Path | None, stop: float) -> tuple[Path, dict]:
    from crane_cosim.master.crosscheck import _outputs
    from crane_cosim.master.scenario import CraneScenario, crane_system
    from crane_cosim.master.ssp import write_ssp

    if fmu_dir is None:  # build from the current sources: the FMUs measured are the code read
        from crane_cosim.fmus.build import build_all

        fmu_dir = work / "fmus"
        build_all(fmu_dir)
    spec = crane_system(CraneScenario(stop_time=stop), fmu_dir)
    ssp = write_ssp(spec, work / "paper.ssp")
    signals, kinds = _outputs(spec)
    return ssp, {"signals": signals, "kinds": kinds, "interval_ticks": _SLOW}


def _build_native(work: Path, ssp: Path) -> Path:
    """The paper SSP with the native (C) plant and controller swapped in (``fmus.native``)."""
    from dataclasses import replace

    from crane_cosim.fmus.native import build_native_controller, build_native_plant
    from crane_cosim.master.ssp import open_system, write_ssp

    out = work / "native"
    swap = {"plant": build_native_plant(out), "controller": build_native_controller(out)}
    with open_system(ssp) as loaded:
        spec = loaded.spec
        comps = tuple(replace(c, fmu=swap.get(c.name, c.fmu)) for c in spec.components)
        return write_ssp(replace(spec, components=comps), work / "paper_native.ssp")


def _build_chain(work: Path, n: int, stop: float, tag: str = "") -> Path:
    from crane_cosim.master.ssp import write_ssp
    from crane_cosim.master.system import Component, Connection, SystemSpec

    fmu = work / "chain" / "ChainLink.fmu"
    if not fmu.exists():
        from pythonfmu.builder import FmuBuilder

        FmuBuilder.build_FMU(_CHAIN_SCRIPT, dest=fmu.parent)
    comps = tuple(Component(f"link{i}", fmu, {}, None) for i in range(1, n + 1))
    conns = tuple(Connection(f"link{i}", "y", f"link{i + 1}", "u") for i in range(1, n))
    spec = SystemSpec(
        name=f"chain{n}",
        components=comps,
        connections=conns,
        start_time=0.0,
        stop_time=stop,
        base_step=1e-3,
        algorithm="jacobi",
    )
    return write_ssp(spec, work / f"chain{n}{tag}.ssp")


def _median(xs: Sequence[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def _fmt_s(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.3f}"


def _run_rounds(
    jobs: dict[str, dict[str, Any]], runs: int, work: Path, timeout: float, label: str
) -> tuple[dict[str, list[float]], dict[str, Any], list[str]]:
    """Each job ``runs`` times, in alternation; seconds per contender, last reports."""
    times: dict[str, list[float]] = {c: [] for c in jobs}
    cpu: dict[str, list[float]] = {c: [] for c in jobs}
    last: dict[str, Any] = {}
    errors: list[str] = []
    for r in range(runs):
        for c, job in jobs.items():
            res = _child(job, work, timeout)
            if res.get("ok"):
                times[c].append(res["seconds"])
                cpu[c].append(res.get("cpu_s", math.nan))
                last[c] = res
            else:
                errors.append(f"{label} {c} run {r + 1}: {res.get('error')}")
            print(
                f"  [{label}] run {r + 1}/{runs} {c:12s} "
                + (f"{res['seconds']:8.3f} s" if res.get("ok") else f"failed: {res.get('error')}"),
                file=sys.stderr,
            )
    last["_cpu"] = cpu
    return times, last, errors


def _paper(args: argparse.Namespace, work: Path) -> dict[str, Any]:
    ssp, sig = _build_crane(work, args.fmu_dir, args.stop_time)
    load0 = os.getloadavg()
    native = _build_native(work, ssp) if "native" in args.contenders else None
    jobs = {
        c: {
            "case": "paper",
            "contender": c,
            "ssp": str(native if c == "native" else ssp),
            "csv": str(work / f"paper_{c}.csv"),
            **sig,
        }
        for c in args.contenders
    }
    times, last, errors = _run_rounds(jobs, args.runs, work, args.timeout, "paper")
    med = {c: _median(times[c]) for c in args.contenders}
    ours = med.get("ours", math.nan)
    out: dict[str, Any] = {
        "machine": _machine(),
        "versions": _versions(),
        "stop_time_s": args.stop_time,
        "runs": args.runs,
        "median_s": med,
        "all_s": times,
        "ratio_to_ours": {c: med[c] / ours if ours else math.nan for c in med},
        "cpu_median_s": {c: _median(last["_cpu"][c]) for c in args.contenders},
        "cpu_all_s": last["_cpu"],
        "load_average_1min": [load0[0], os.getloadavg()[0]],  # before, after
        "errors": errors,
    }
    if "ours" in last:
        out["ours_components_s"] = last["ours"].get("components")
        out["ours_loop_s"] = last["ours"].get("loop_s")
        out["ours_setup_s"] = last["ours"].get("setup_s")
    for other in ("direct", "native"):
        if "ours" in last and other in last:
            out[f"{other}_vs_ours_max_abs_dev"] = _compare_csv(
                Path(jobs["ours"]["csv"]), Path(jobs[other]["csv"])
            )
    return out


def _compare_csv(a: Path, b: Path) -> dict[str, float]:
    """Largest |difference| of a few plant columns between two result files."""
    import numpy as np

    def load(p: Path) -> tuple[list[str], np.ndarray]:
        with open(p, encoding="utf-8") as f:
            head = f.readline().strip().split(",")
        return head, np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)

    ha, da = load(a)
    hb, db = load(b)
    n = min(len(da), len(db))
    out = {"rows": float(n)}
    for col in ("plant.x_load", "plant.y_load", "plant.z_load", "plant.alpha", "controller.u_x"):
        if col in ha and col in hb:
            out[col] = float(np.max(np.abs(da[:n, ha.index(col)] - db[:n, hb.index(col)])))
    return out


def _chain(args: argparse.Namespace, work: Path) -> dict[str, Any]:
    """Each N at two stop times: the difference removes loading and initialisation, whose
    cost also grows with N; the slope of the per-step cost over N is the cost per FMU."""
    import numpy as np

    long_stop, short_stop = args.chain_stop, args.chain_stop / 10
    steps = round(long_stop / 1e-3) - round(short_stop / 1e-3)
    rows: dict[int, dict[str, float]] = {}
    per_step: dict[int, dict[str, float]] = {}
    per_step_cpu: dict[int, dict[str, float]] = {}
    errors: list[str] = []
    for n in args.chain_sizes:
        jobs = {}
        for tag, stop in (("long", long_stop), ("short", short_stop)):
            ssp = _build_chain(work, n, stop, tag)
            for c in args.chain_contenders:
                jobs[f"{c}/{tag}"] = {
                    "case": "chain",
                    "contender": c,
                    "ssp": str(ssp),
                    "n": n,
                    "csv": str(work / f"chain{n}_{c}_{tag}.csv"),
                    "signals": [f"link{n}.y"],
                    "kinds": {f"link{n}.y": "real"},
                    "interval_ticks": 100,
                }
        times, last, errs = _run_rounds(jobs, args.chain_runs, work, args.timeout, f"chain N={n}")
        cpu = last["_cpu"]
        errors += errs
        rows[n] = {c: _median(times[f"{c}/long"]) for c in args.chain_contenders}
        per_step[n] = {
            c: 1e6 * (_median(times[f"{c}/long"]) - _median(times[f"{c}/short"])) / steps
            for c in args.chain_contenders
        }
        per_step_cpu[n] = {
            c: 1e6 * (_median(cpu[f"{c}/long"]) - _median(cpu[f"{c}/short"])) / steps
            for c in args.chain_contenders
        }
    slopes = {}
    ns = np.array(sorted(rows), float)
    for c in args.chain_contenders:
        fit = {}
        for key, table in (("", per_step), ("cpu_", per_step_cpu)):
            ys = np.array([table[int(n)][c] for n in ns])
            if np.all(np.isfinite(ys)) and len(ns) >= 2:
                b, a = np.polyfit(ns, ys, 1)
                fit[f"{key}per_fmu_step_us"] = b
                fit[f"{key}per_step_fixed_us"] = a
        slopes[c] = fit
    return {
        "steps": round(long_stop / 1e-3),
        "net_steps": steps,
        "contenders": args.chain_contenders,
        "median_s": rows,
        "per_step_us": per_step,
        "per_step_cpu_us": per_step_cpu,
        "fit": slopes,
        "errors": errors,
    }


def _render(report: dict[str, Any]) -> str:
    lines: list[str] = []
    if "paper" in report:
        p = report["paper"]
        lines += [
            f"Machine: {p['machine']}",
            f"Paper 2-DOF experiment, {p['stop_time_s']:g} s simulated, median of {p['runs']} "
            f"(1-min load average {p['load_average_1min'][0]:.1f} before, "
            f"{p['load_average_1min'][1]:.1f} after)",
            "",
            "| contender | median wall [s] | ratio to ours | median CPU [s] | runs, wall [s] |",
            "|---|---:|---:|---:|---|",
        ]
        for c, m in p["median_s"].items():
            r = p["ratio_to_ours"][c]
            runs = ", ".join(f"{x:.2f}" for x in p["all_s"][c])
            cpu = p["cpu_median_s"][c]
            lines.append(f"| {c} | {_fmt_s(m)} | {r:.2f} | {_fmt_s(cpu)} | {runs} |")
        if p.get("ours_components_s"):
            comp = ", ".join(f"{k} {v:.2f} s" for k, v in p["ours_components_s"].items())
            lines += [
                "",
                f"ours: setup {p['ours_setup_s']:.2f} s, loop {p['ours_loop_s']:.2f} s; "
                f"fmi2DoStep per component: {comp}",
            ]
        for other in ("direct", "native"):
            if p.get(f"{other}_vs_ours_max_abs_dev"):
                lines.append(f"{other} vs ours, max |dev|: {p[f'{other}_vs_ours_max_abs_dev']}")
        for e in p["errors"]:
            lines.append(f"error: {e}")
    if "chain" in report:
        ch = report["chain"]
        cs = ch["contenders"]
        lines += [
            "",
            f"Chain of N trivial FMUs, {ch['steps']} steps of 1 ms, median wall [s]",
            "",
            "| N | " + " | ".join(cs) + " |",
            "|---:|" + "---:|" * len(cs),
        ]
        for n, row in ch["median_s"].items():
            lines.append(f"| {n} | " + " | ".join(_fmt_s(row[c]) for c in cs) + " |")
        lines += [
            "",
            f"Cost of one step of the whole chain [us] ((T({ch['steps']} steps) - T(short)) / "
            f"{ch['net_steps']}: loading and initialisation removed)",
            "",
            "| N | " + " | ".join(cs) + " |",
            "|---:|" + "---:|" * len(cs),
        ]
        for n, row in ch["per_step_us"].items():
            lines.append(f"| {n} | " + " | ".join(f"{row[c]:.1f}" for c in cs) + " |")
        lines.append(
            "| slope: per FMU and step [us] | "
            + " | ".join(
                f"{ch['fit'][c]['per_fmu_step_us']:.1f}" if c in ch["fit"] else "n/a" for c in cs
            )
            + " |"
        )
        for e in ch["errors"]:
            lines.append(f"error: {e}")
    if "calls" in report:
        lines += ["", "Per-call cost on one trivial pythonfmu FMU [us]", ""]
        lines += ["| call | ours (bound ctypes) | FMPy wrapper | same method in Python |"]
        lines += ["|---|---:|---:|---:|"]
        for k, v in report["calls"]["calls_us"].items():
            lines.append(f"| {k} | {v['ours']:.2f} | {v['fmpy']:.2f} | {v['python']:.2f} |")
        empty = report["calls"]["empty_ctypes_us"]
        lines.append(f"ctypes call of an empty C function (getpid): {empty:.2f} us")
    if "memory" in report:
        m = report["memory"]
        lines += [
            "",
            f"Memory: {m['sim_time_s']:g} s simulated at 1 ms ({m['ticks']} ticks) in "
            f"{m['wall_s']:.0f} s; peak RSS {m['peak_rss_mb']:.1f} MB; RSS at the first sample "
            f"{m['rss_samples_mb'][0]:.1f} MB, at the end {m['rss_samples_mb'][-1]:.1f} MB; "
            f"results file {m['csv_mb']:.0f} MB ({m['rows']} rows)",
        ]
    if "hooks" in report:
        hk = report["hooks"]
        lines += ["", "1 ms adapters from Python, per step [us] (best of 7 x 2000)", ""]
        lines += ["| | adapter: set, do_step, get | core: step + outputs |", "|---|---:|---:|"]
        for k in ("plant", "controller"):
            a, c = hk.get(f"{k}_adapter_us", math.nan), hk.get(f"{k}_core_us", math.nan)
            lines.append(f"| {k} | {a:.2f} | {c:.2f} |")
    if "shares" in report:
        s = report["shares"]
        lines += ["", f"Direct floor, {s['stop_time_s']:g} s: share of each block", ""]
        lines += ["| block | time [s] | share |", "|---|---:|---:|"]
        for k, v in s["blocks_s"].items():
            lines.append(f"| {k} | {v:.3f} | {100 * v / s['total_s']:.1f} % |")
        lines.append(f"| total | {s['total_s']:.3f} | 100 % |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--runs", type=int, default=3, help="runs per contender (default 3)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--stop-time", type=float, default=60.0, help="paper case stop time [s]")
    ap.add_argument("--contenders", default=",".join(CONTENDERS[:6]), help="comma-separated")
    ap.add_argument("--no-paper", action="store_true", help="skip the paper case")
    ap.add_argument("--chain", action="store_true", help="run the chain-scaling case")
    ap.add_argument("--chain-sizes", default="2,4,8,16")
    ap.add_argument("--chain-stop", type=float, default=10.0, help="chain stop time [s]")
    ap.add_argument("--chain-runs", type=int, default=3)
    ap.add_argument("--chain-contenders", default=",".join(_CHAIN_CONTENDERS))
    ap.add_argument("--calls", action="store_true", help="per-call FMI costs")
    ap.add_argument("--memory", action="store_true", help="1 h simulated: peak RSS")
    ap.add_argument("--memory-stop", type=float, default=3600.0, help="[s]")
    ap.add_argument("--shares", action="store_true", help="block shares of the direct floor")
    ap.add_argument("--hooks", action="store_true", help="per-step cost of the 1 ms adapters")
    ap.add_argument("--fmu-dir", type=Path, default=None, help="use these crane FMUs")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per run [s]")
    args = ap.parse_args(argv)
    if args.child:
        return _child_main(Path(args.child))
    args.contenders = [c.strip() for c in args.contenders.split(",") if c.strip()]
    bad = [c for c in args.contenders if c not in CONTENDERS]
    if bad:
        ap.error(f"unknown contender(s) {bad}; known: {', '.join(CONTENDERS)}")
    args.chain_sizes = [int(x) for x in args.chain_sizes.split(",")]
    args.chain_contenders = [c.strip() for c in args.chain_contenders.split(",") if c.strip()]
    bad = [c for c in args.chain_contenders if c not in CONTENDERS]
    if bad:
        ap.error(f"unknown chain contender(s) {bad}; known: {', '.join(CONTENDERS)}")
    report: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="cosim-speed-") as tmp:
        work = Path(tmp)
        if not args.no_paper:
            report["paper"] = _paper(args, work)
        if args.chain:
            report["chain"] = _chain(args, work)
        if args.calls:
            _build_chain(work, 2, 1.0)
            report["calls"] = _child(
                {"case": "calls", "contender": "ours", "fmu": str(work / "chain/ChainLink.fmu")},
                work,
                args.timeout,
            )
        if args.shares or args.memory or args.hooks:
            ssp, sig = _build_crane(work, args.fmu_dir, args.stop_time)
        if args.hooks:
            report["hooks"] = _child(
                {"case": "hooks", "contender": "adapters", "ssp": str(ssp)}, work, args.timeout
            )
        if args.shares:
            report["shares"] = _child(
                {"case": "shares", "contender": "direct", "ssp": str(ssp), **sig},
                work,
                args.timeout,
            )
        if args.memory:
            mem_ssp = work / "memory.ssp"
            _repack(ssp, mem_ssp, args.memory_stop)
            report["memory"] = _child(
                {
                    "case": "memory",
                    "contender": "ours",
                    "ssp": str(mem_ssp),
                    "csv": str(work / "memory.csv"),
                    "interval": 0.01,
                },
                work,
                args.timeout,
            )
    if args.json:
        obj: dict[str, Any] = {}
        if "paper" in report:
            obj.update({_JSON_KEYS[c]: m for c, m in report["paper"]["median_s"].items()})
        obj.update(report)
        print(json.dumps(obj, indent=1, default=str, allow_nan=True))
    else:
        print(_render(report))
    return 0


def _repack(ssp: Path, out: Path, stop: float) -> None:
    from crane_cosim.master.ssp import open_system, write_ssp

    with open_system(ssp, stop_time=stop) as loaded:
        write_ssp(loaded.spec, out)


# =========================================================================== child side
def _preload() -> None:
    """Import what every contender's FMUs import (excluded from the timings)."""
    import control  # noqa: F401
    import numpy  # noqa: F401
    import scipy.linalg
    import scipy.signal  # noqa: F401


def _drive_ours_timed(job: dict[str, Any]) -> dict[str, Any]:
    """``crane_cosim.master.othertools._drive_ours``, plus loop and per-component wall times."""
    from crane_cosim.master.engine import Execution
    from crane_cosim.master.engine.fmpy_slave import FmpySlave
    from crane_cosim.master.observers import CsvObserver
    from crane_cosim.master.othertools import _load

    t0 = time.perf_counter()
    with _load(job["ssp"]) as loaded:
        spec = loaded.spec
        obs = CsvObserver(
            job["csv"], job["signals"], decimation=job["interval_ticks"], flush_every=1000
        )
        with Execution.from_spec(
            spec, observers=[obs], slave_factory=lambda c: FmpySlave(c.fmu, c.name)
        ) as ex:
            ex.initialize()
            t1 = time.perf_counter()
            result = ex.run()
    return {
        "rows": obs.rows,
        "setup_s": t1 - t0,
        "loop_s": result.wall_time,
        "components": {n: s.wall_time for n, s in result.components.items()},
    }


def _adapters(ssp: str) -> tuple[dict[str, Any], Any]:
    """The four adapters of the SSP's system, initialised as the engine would (no FMI)."""
    from crane_cosim.fmus.anti_sway_controller import AntiSwayController
    from crane_cosim.fmus.crane_plant import CranePlant
    from crane_cosim.fmus.path_planner import PathPlanner
    from crane_cosim.fmus.ultrasonic_sensor import UltrasonicSensor
    from crane_cosim.master.othertools import _load

    classes = {
        "plant": CranePlant,
        "sensor": UltrasonicSensor,
        "planner": PathPlanner,
        "controller": AntiSwayController,
    }
    with _load(ssp) as loaded:
        spec = loaded.spec
    sl: dict[str, Any] = {}
    for c in spec.components:
        s = classes[c.name](instance_name=c.name, resources=tempfile.gettempdir())
        decl = {v.name: v for v in s.VARIABLES}
        for k, v in c.parameters.items():
            s._set(decl[k], v)
        s.enter_initialization_mode()
        sl[c.name] = s
    # the engine's initial exchange: the outputs hold still in initialisation mode,
    # so one round of inputs from outputs settles it
    for conn in spec.connections:
        src, dst = sl[conn.start_component], sl[conn.end_component]
        dst._set(
            next(v for v in dst.VARIABLES if v.name == conn.end_variable),
            src._get(conn.start_variable),
        )
    for s in sl.values():
        s.exit_initialization_mode()
        if s.phase != "step":
            raise RuntimeError(f"{s.instance_name}: {s.failure}")
    return sl, spec


def _drive_adapters(job: dict[str, Any]) -> dict[str, Any]:
    """The four adapters (``fmus/*.py``) driven from Python, no FMI: the engine's schedule
    and batched get/set by value reference, called as plain methods."""
    from crane_cosim.master.engine.schedule import Clock

    sl, spec = _adapters(job["ssp"])
    clock = Clock(spec.start_time, spec.base_step)
    n_end = clock.ticks(spec.stop_time - spec.start_time, "run")
    names = [c.name for c in spec.components]
    ks = {c.name: clock.ticks(c.step_size, "step") for c in spec.components}
    hs = {c.name: c.step_size for c in spec.components}
    outs = {
        n: [v for v in sl[n].VARIABLES if v.causality == "output" and v.type == "Real"]
        for n in names
    }
    ints = {
        n: [v for v in sl[n].VARIABLES if v.causality == "output" and v.type == "Integer"]
        for n in names
    }
    pos = {n: {v.name: i for i, v in enumerate(outs[n])} for n in names}
    vr_of = {n: {v.name: v.vr for v in sl[n].VARIABLES} for n in names}
    feeds: dict[str, tuple[list[int], list[tuple[str, int]]]] = {n: ([], []) for n in names}
    for c in spec.connections:
        vrs, srcs = feeds[c.end_component]
        vrs.append(vr_of[c.end_component][c.end_variable])
        srcs.append((c.start_component, pos[c.start_component][c.start_variable]))
    out_vrs = {n: [v.vr for v in outs[n]] for n in names}
    int_vrs = {n: [v.vr for v in ints[n]] for n in names}
    pub = {n: sl[n].get_real(out_vrs[n]) for n in names}
    pub_i = {n: sl[n].get_integer(int_vrs[n]) for n in names}
    every = job["interval_ticks"]
    order = [(n, sl[n], ks[n], hs[n], feeds[n], out_vrs[n], int_vrs[n]) for n in names]
    f = open(job["csv"], "w", encoding="utf-8")
    f.write("time," + ",".join(job["signals"]) + "\n")

    def row(t: float) -> None:
        vals: list[Any] = []
        for n in names:
            vals += pub[n]
            vals += pub_i[n]
        f.write(repr(t) + "," + ",".join(map(repr, vals)) + "\n")

    row(clock.time(0))
    rows = 1
    for tick in range(n_end):
        t = clock.time(tick)
        due = [e for e in order if tick % e[2] == 0]
        for _, s, _, _, (vrs, srcs), _, _ in due:
            s.set_real(vrs, [pub[a][i] for a, i in srcs])
        for n, s, _, h, _, _, _ in due:
            if not s.do_step(t, h):
                raise RuntimeError(f"{n}: step refused at t = {t!r} s")
        for n, s, k, _, _, ov, iv in order:
            if (tick + 1) % k == 0:
                pub[n] = s.get_real(ov)
                if iv:
                    pub_i[n] = s.get_integer(iv)
        if (tick + 1) % every == 0:
            row(clock.time(tick + 1))
            rows += 1
    f.close()
    return {"rows": rows}


def _drive_hooks(job: dict[str, Any]) -> dict[str, Any]:
    """Per-step cost of the 1 ms adapters from Python (no FMI), next to their cores.

    For the plant and the controller: one ``set_real`` of the connected inputs,
    ``do_step`` and ``get_real`` of the Real outputs (what the engine calls every
    tick, minus pythonfmu's crossing), and the core alone (``step`` + outputs),
    in microseconds, best of 7 x 2000 calls after the paper run's first 5 s.
    """
    import timeit

    sl, spec = _adapters(job["ssp"])
    plant, ctrl = sl["plant"], sl["controller"]
    h = spec.component("plant").step_size
    for k in range(5000):  # move away from rest: the cores then do their usual work
        ctrl.set_real([10, 11, 14], [plant.outputs["x_t"], plant.outputs["y_t"], 0.0])
        ctrl.set_real([0, 1, 2], [0.3, 0.2, 0.3])
        ctrl.do_step(k * h, h)
        plant.set_real([0, 1, 2], ctrl.get_real([100, 101, 102]))
        plant.do_step(k * h, h)
    p_in = [0, 1, 2]
    p_out = [v.vr for v in plant.VARIABLES if v.causality == "output"]
    c_in = [v.vr for v in ctrl.VARIABLES if v.causality == "input"]
    c_out = [v.vr for v in ctrl.VARIABLES if v.causality == "output"]
    u3 = ctrl.get_real([100, 101, 102])
    c_vals = ctrl.get_real(c_in)
    pc, cc = plant.core, ctrl.core
    meas = pc.outputs()
    target = (0.3, 0.2, 0.3)

    def best(fn: Any, n: int = 2000) -> float:
        return min(timeit.repeat(fn, number=n, repeat=7)) / n * 1e6

    def plant_adapter() -> None:
        plant.set_real(p_in, u3)
        plant.do_step(0.0, h)
        plant.get_real(p_out)

    def ctrl_adapter() -> None:
        ctrl.set_real(c_in, c_vals)
        ctrl.do_step(0.0, h)
        ctrl.get_real(c_out)

    plant_state, ctrl_state = plant._get_fmu_state(), ctrl._get_fmu_state()
    out = {
        "plant_adapter_us": best(plant_adapter),
        "plant_core_us": best(lambda: (pc.step(h, *u3), pc.outputs())),
        "controller_adapter_us": best(ctrl_adapter),
        "controller_core_us": best(lambda: cc.step(target, meas)),
    }
    plant._set_fmu_state(plant_state)
    ctrl._set_fmu_state(ctrl_state)
    return out


def _drive_direct(job: dict[str, Any], shares: bool = False) -> dict[str, Any]:
    """The cores in one Python loop: Jacobi, plant and controller every tick, sensor and
    planner every ``k`` ticks (their outputs published at the end of their step)."""
    import numpy as np
    from crane_cosim.master.engine.schedule import Clock

    sl, spec = _adapters(job["ssp"])
    plant = sl["plant"].core
    sensor = sl["sensor"].core
    planner = sl["planner"].core
    rec = sl["planner"].memo["recognizer"]
    ctrl = sl["controller"].core
    clock = Clock(spec.start_time, spec.base_step)
    n_end = clock.ticks(spec.stop_time - spec.start_time, "run")
    steps = {c.name: c.step_size for c in spec.components}
    h = steps["plant"]
    k = clock.ticks(steps["sensor"], "slow step")
    if clock.ticks(steps["planner"], "slow step") != k or steps["controller"] != h:
        raise RuntimeError("direct floor: expects plant = controller and sensor = planner steps")
    every = job["interval_ticks"]
    if every % k:
        raise RuntimeError("direct floor: the recording interval must be a multiple of k")
    # published values (after the initial exchange)
    po = plant.outputs()
    r = np.array(sl["sensor"].memo["r"], float)
    npo = sl["planner"].read_outputs()
    target = (npo["x_n"], npo["y_n"], npo["z_n"])
    u = tuple(sl["controller"].memo["u"])
    pending = None
    # recording: each adapter's read_outputs (every ``every`` ticks only), its memo set to
    # the latest values; at a multiple of k these are the published ones
    cols = []
    for full in job["signals"]:
        inst = next(c.name for c in spec.components if full.startswith(c.name + "."))
        cols.append((inst, full[len(inst) + 1 :]))
    f = open(job["csv"], "w", encoding="utf-8")
    f.write("time," + ",".join(job["signals"]) + "\n")
    last_step = None

    def row(t: float) -> None:
        sl["sensor"].memo["r"] = r
        sl["planner"].memo["step"] = last_step
        sl["controller"].memo["u"] = u
        outs = {name: a.read_outputs() for name, a in sl.items()}
        vals = [outs[i][v] for i, v in cols]
        f.write(repr(t) + "," + ",".join(map(repr, vals)) + "\n")

    cost = dict.fromkeys(("plant", "controller", "sensor", "planner", "recording"), 0.0)
    pc = time.perf_counter
    hypot, array = math.hypot, np.array
    row(clock.time(0))
    rows = 1
    for n in range(n_end):
        if n % k == 0:
            t0 = pc() if shares else 0.0
            r_new = sensor.measure(po.x_t, po.y_t)
            t1 = pc() if shares else 0.0
            grid = rec.update(r, po.x_t, po.y_t)
            step = planner.update(
                array([po.x_load, po.y_load, po.z_load]),
                hypot(po.vx_t, po.vy_t),
                grid,
                array([po.x_t, po.y_t, po.z_load]),
            )
            t2 = pc() if shares else 0.0
            x, y, z = (float(c) for c in step.np)
            pending = (array(r_new, float), (x, y, z), step)
            if shares:
                cost["sensor"] += t1 - t0
                cost["planner"] += t2 - t1
        t0 = pc() if shares else 0.0
        plant.step(h, *u)
        t1 = pc() if shares else 0.0
        u = ctrl.step(target, po)  # the plant outputs published before this tick
        t2 = pc() if shares else 0.0
        po = plant.outputs()
        if shares:
            cost["plant"] += t1 - t0 + pc() - t2
            cost["controller"] += t2 - t1
        if (n + 1) % k == 0:  # the slow step ends: its outputs are published now
            r, target, last_step = pending
        if (n + 1) % every == 0:
            t0 = pc() if shares else 0.0
            row(clock.time(n + 1))
            rows += 1
            if shares:
                cost["recording"] += pc() - t0
    f.close()
    out: dict[str, Any] = {"rows": rows, "stop_time_s": spec.stop_time - spec.start_time}
    if shares:
        out["blocks_s"] = cost
    return out


def _drive_calls(job: dict[str, Any]) -> dict[str, Any]:
    """Per-call costs on one instance of the trivial FMU (see ``--calls``)."""
    import ctypes
    import importlib.util
    import timeit

    import numpy as np
    from crane_cosim.master.engine.fmpy_slave import FmpySlave
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    s = FmpySlave(job["fmu"], "link")
    try:
        s.setup(0.0, None)
        s.enter_initialization()
        s.exit_initialization()
        buf = np.zeros(1)
        read = s.reader("real", [1], buf)
        write = s.writer("real", [0], buf)
        fmu = s._fmu
        vr = (fmi2ValueReference * 1)(1)
        ptr = buf.ctypes.data_as(ctypes.POINTER(fmi2Real))
        comp = fmu.component

        def best(fn: Any, n: int = 20000) -> float:
            return min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e6

        calls = {
            "fmi2DoStep": {
                "ours": best(lambda: s.do_step(0.0, 1e-3)),
                "fmpy": best(lambda: fmu.doStep(0.0, 1e-3)),
            },
            "fmi2GetReal (1 value)": {
                "ours": best(read),
                "fmpy": best(lambda: fmu.fmi2GetReal(comp, vr, 1, ptr)),
            },
            "fmi2SetReal (1 value)": {
                "ours": best(write),
                "fmpy": best(lambda: fmu.fmi2SetReal(comp, vr, 1, ptr)),
            },
        }
        # the same methods of the pythonfmu slave, called from Python without FMI
        spec = importlib.util.spec_from_file_location("_chain_direct", _CHAIN_SCRIPT)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        py = mod.ChainLink(instance_name="py")
        calls["fmi2DoStep"]["python"] = best(lambda: py.do_step(0.0, 1e-3))
        calls["fmi2GetReal (1 value)"]["python"] = best(lambda: py.get_real([1]))
        calls["fmi2SetReal (1 value)"]["python"] = best(lambda: py.set_real([0], [1.0]))
        libc = ctypes.CDLL(None)
        getpid = libc.getpid
        getpid.argtypes = []
        getpid.restype = ctypes.c_int
        empty = best(getpid, 200000)
    finally:
        s.free()
    return {"calls_us": calls, "empty_ctypes_us": empty}


def _drive_memory(job: dict[str, Any]) -> dict[str, Any]:
    """Our master on a long run, all outputs streamed every ``interval``: peak RSS."""
    import resource

    from crane_cosim.master.engine import Execution
    from crane_cosim.master.observers import CallbackObserver, CsvObserver
    from crane_cosim.master.othertools import _load

    page = os.sysconf("SC_PAGE_SIZE")
    samples: list[float] = []

    def rss(*_: Any) -> None:
        with open("/proc/self/statm") as f:
            samples.append(int(f.read().split()[1]) * page / 2**20)

    t0 = time.perf_counter()
    with _load(job["ssp"]) as loaded:
        spec = loaded.spec
        csv = CsvObserver(job["csv"], None, interval=job["interval"], flush_every=1000)
        probe = CallbackObserver(rss, interval=60.0)
        with Execution.from_spec(spec, observers=[csv, probe]) as ex:
            result = ex.run()
    rss()
    size = Path(job["csv"]).stat().st_size / 2**20
    Path(job["csv"]).unlink()
    return {
        "sim_time_s": result.time - spec.start_time,
        "ticks": result.ticks,
        "wall_s": time.perf_counter() - t0,
        "rows": csv.rows,
        "csv_mb": size,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "rss_samples_mb": samples,
    }


def _drive(job: dict[str, Any]) -> dict[str, Any]:
    case, c = job["case"], job["contender"]
    if case == "calls":
        return _drive_calls(job)
    if case == "memory":
        return _drive_memory(job)
    if case == "hooks":
        return _drive_hooks(job)
    if case == "shares":
        job = {**job, "csv": os.devnull}
        t0 = time.perf_counter()
        res = _drive_direct(job, shares=True)
        res["total_s"] = time.perf_counter() - t0
        return res
    if c == "direct" and case == "chain":
        return _drive_chain_direct(job)
    if c == "direct":
        return _drive_direct(job)
    if c == "adapters":
        return _drive_adapters(job)
    if c in ("ours", "native"):  # native: our master with the C plant and controller
        return _drive_ours_timed(job)
    from crane_cosim.master import othertools

    if c == "libcosim":
        return othertools._drive_libcosim(job)
    if c == "ecos_pinned":
        return othertools._drive_ecos(job)
    if c == "ecos":  # as installed: the driver's pinning disabled
        pin = os.sched_setaffinity
        os.sched_setaffinity = lambda pid, cpus: None
        try:
            res = othertools._drive_ecos(job)
        finally:
            os.sched_setaffinity = pin
        res["affinity"] = sorted(os.sched_getaffinity(0))
        return res
    raise ValueError(f"unknown contender {c!r}")


def _drive_chain_direct(job: dict[str, Any]) -> dict[str, Any]:
    """The chain's arithmetic in one Python loop (Jacobi: every link reads the old y)."""
    from crane_cosim.master.engine.schedule import Clock
    from crane_cosim.master.othertools import _load

    with _load(job["ssp"]) as loaded:
        spec = loaded.spec
    clock = Clock(spec.start_time, spec.base_step)
    n_end = clock.ticks(spec.stop_time - spec.start_time, "run")
    n, every = job["n"], job["interval_ticks"]
    y = [1.0] * n
    u = [0.0] * n
    rows = 0
    with open(job["csv"], "w", encoding="utf-8") as f:
        f.write("time," + ",".join(job["signals"]) + "\n")
        for tick in range(n_end):
            for i in range(1, n):
                u[i] = y[i - 1]
            for i in range(n):
                y[i] = u[i] + 1.0
            if (tick + 1) % every == 0:
                f.write(repr(clock.time(tick + 1)) + "," + repr(y[-1]) + "\n")
                rows += 1
    return {"rows": rows}


def _child_main(job_path: Path) -> int:
    job = json.loads(job_path.read_text())
    res: dict[str, Any] = {"ok": False}
    try:
        _preload()
        t0, c0 = time.perf_counter(), time.process_time()
        res.update(_drive(job))
        res["seconds"] = time.perf_counter() - t0
        res["cpu_s"] = time.process_time() - c0  # all threads of the process
        res["ok"] = True
    except Exception as exc:
        res["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    try:
        import resource

        res["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    except ImportError:  # pragma: no cover - not Linux
        pass
    Path(job["out"]).write_text(json.dumps(res, default=float))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # skip the teardown with pythonfmu FMUs loaded (see master/othertools.py)


if __name__ == "__main__":
    sys.exit(main())
