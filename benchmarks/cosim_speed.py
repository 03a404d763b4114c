"""Speed of our master against libcosim, Ecos and the direct-call floor (run by hand).

Cases
-----
``paper`` (default)
    The paper's 2-DOF experiment (``crane_cosim.app.scenario.CraneScenario()``: Case 2,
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
    - ``direct_native``: the same loop with every core that has a compiled C
      variant on it: plant and controller (``crane_components.ccore``), the
      sensor's ray casts and the recognition (``crane_components.ccore_sense``);
      same numbers, the difference is reported;
    - ``native``: ours with the C plant and controller (``CranePlantNative.fmu``,
      ``AntiSwayControllerNative.fmu``, built by ``native.build``) swapped in;
    - ``adapters`` (diagnostic, not by default): the adapters of ``fmus/*.py``
      driven from Python without FMI.

    Every contender records every output every 50 ms to a CSV file, and is
    timed inside its process from before its FMUs are loaded to after the
    last row is written (interpreter start and the import of numpy, scipy and
    python-control, shared by all, excluded). The table gives the medians of
    CPU and wall time, their ratios to ours, and the CPU ratios the targets of
    issue 17 are stated in (ours/direct, libcosim/ours, Ecos/ours,
    direct/direct_native, ours/native).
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
    Where the time of the direct floor goes: each block's share, with the Python
    cores and with the native cores (those of ``direct_native``).

Usage::

    .venv/bin/python -m benchmarks.cosim_speed                   # paper case, 3 runs
    .venv/bin/python -m benchmarks.cosim_speed --runs 5 --json
    .venv/bin/python -m benchmarks.cosim_speed --chain --calls --memory --shares
    .venv/bin/python -m benchmarks.cosim_speed --contenders ours,direct --stop-time 10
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

from benchmarks.cosim_contenders import CHAIN_SCRIPT, _adapters, child_main  # noqa: E402

__all__ = ["CONTENDERS", "_adapters", "main"]

#: Contenders of the paper case, in the order of the table.
CONTENDERS = (
    "ours",
    "libcosim",
    "ecos",
    "ecos_pinned",
    "direct",
    "direct_native",
    "native",
    "adapters",
)
_DEFAULT = CONTENDERS[:7]
_CHAIN_CONTENDERS = ("ours", "libcosim", "ecos_pinned", "direct")
_JSON_KEYS = {c: f"{c}_s" for c in CONTENDERS}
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
            [sys.executable, "-m", "benchmarks.cosim_speed", "--child", str(job_path)],
            cwd=ROOT,  # the checkout's packages first on the module path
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
    from crane_cosim.master.ssp import write_ssp

    from crane_cosim.app.crosscheck import _outputs
    from crane_cosim.app.scenario import CraneScenario, crane_system

    if fmu_dir is None:  # build from the current sources: the FMUs measured are the code read
        from crane_cosim.fmus.build import build_all

        fmu_dir = work / "fmus"
        build_all(fmu_dir)
    spec = crane_system(CraneScenario(stop_time=stop), fmu_dir)
    ssp = write_ssp(spec, work / "paper.ssp")
    signals, kinds = _outputs(spec)
    return ssp, {"signals": signals, "kinds": kinds, "interval_ticks": _SLOW}


def _build_native(work: Path, ssp: Path) -> Path:
    """The paper SSP with the native (C) plant and controller swapped in (``native.build``)."""
    from dataclasses import replace

    from crane_cosim.master.ssp import open_system, write_ssp

    from native.build import build_native_controller, build_native_plant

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

        FmuBuilder.build_FMU(CHAIN_SCRIPT, dest=fmu.parent)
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
    cpu = {c: _median(last["_cpu"][c]) for c in args.contenders}
    ours, ours_cpu = med.get("ours", math.nan), cpu.get("ours", math.nan)
    out: dict[str, Any] = {
        "machine": _machine(),
        "versions": _versions(),
        "stop_time_s": args.stop_time,
        "runs": args.runs,
        "median_s": med,
        "all_s": times,
        "ratio_to_ours": {c: med[c] / ours if ours else math.nan for c in med},
        "cpu_median_s": cpu,
        "cpu_all_s": last["_cpu"],
        "cpu_ratio_to_ours": {c: cpu[c] / ours_cpu if ours_cpu else math.nan for c in cpu},
        "cpu_ratios": _ratios(cpu),
        "load_average_1min": [load0[0], os.getloadavg()[0]],  # before, after
        "errors": errors,
    }
    if "ours" in last:
        out["ours_components_s"] = last["ours"].get("components")
        out["ours_loop_s"] = last["ours"].get("loop_s")
        out["ours_setup_s"] = last["ours"].get("setup_s")
    for ref, other in (("ours", "direct"), ("ours", "native"), ("direct", "direct_native")):
        if ref in last and other in last:
            out[f"{other}_vs_{ref}_max_abs_dev"] = _compare_csv(
                Path(jobs[ref]["csv"]), Path(jobs[other]["csv"])
            )
    return out


#: The ratios the targets of issue 17 are stated in (numerator, denominator).
_RATIOS = (
    ("ours", "direct"),
    ("libcosim", "ours"),
    ("ecos", "ours"),
    ("ecos_pinned", "ours"),
    ("direct", "direct_native"),
    ("ours", "native"),
)


def _ratios(cpu: dict[str, float]) -> dict[str, float]:
    return {f"{a}/{b}": cpu[a] / cpu[b] for a, b in _RATIOS if a in cpu and b in cpu and cpu[b]}


def _compare_csv(a: Path, b: Path) -> dict[str, float]:
    """Largest |difference| between two result files: a few named columns, then all."""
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
    common = [c for c in ha if c in hb]
    dev = [np.max(np.abs(da[:n, ha.index(c)] - db[:n, hb.index(c)])) for c in common]
    out["all_columns"] = float(max(dev)) if dev else math.nan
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
            "| contender | median CPU [s] | CPU ratio to ours | median wall [s] | wall ratio "
            "| CPU of the runs [s] |",
            "|---|---:|---:|---:|---:|---|",
        ]
        for c, m in p["median_s"].items():
            cpus = ", ".join(f"{x:.2f}" for x in p["cpu_all_s"][c])
            lines.append(
                f"| {c} | {_fmt_s(p['cpu_median_s'][c])} | {p['cpu_ratio_to_ours'][c]:.2f} "
                f"| {_fmt_s(m)} | {p['ratio_to_ours'][c]:.2f} | {cpus} |"
            )
        lines += [
            "",
            "CPU ratios: " + ", ".join(f"{k} {v:.2f}" for k, v in p["cpu_ratios"].items()),
        ]
        if p.get("ours_components_s"):
            comp = ", ".join(f"{k} {v:.2f} s" for k, v in p["ours_components_s"].items())
            lines += [
                "",
                f"ours: setup {p['ours_setup_s']:.2f} s, loop {p['ours_loop_s']:.2f} s; "
                f"fmi2DoStep per component: {comp}",
            ]
        for key in [k for k in p if k.endswith("_max_abs_dev")]:
            lines.append(
                f"{key[: -len('_max_abs_dev')].replace('_vs_', ' vs ')}, max |dev|: {p[key]}"
            )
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
    for key, cores in (("shares", "Python"), ("shares_native", "native")):
        if key not in report:
            continue
        s = report[key]
        lines += ["", f"Direct floor ({cores} cores), {s['stop_time_s']:g} s: each block", ""]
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
    ap.add_argument("--contenders", default=",".join(_DEFAULT), help="comma-separated")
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
        return child_main(Path(args.child))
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
        if args.shares:  # the Python cores, then the native plant and controller cores
            for key, core in (("shares", 0), ("shares_native", 1)):
                job = {"case": "shares", "contender": "direct", "core": core, "ssp": str(ssp)}
                report[key] = _child({**job, **sig}, work, args.timeout)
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


if __name__ == "__main__":
    sys.exit(main())
