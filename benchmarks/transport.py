"""Transport benchmark (issue 8): controller x planner combinations, paper and random layouts.

For each combination the paper's experiment (§5, nonlinear plant, sensor noise)
and ``--layouts N`` random obstacle layouts (:func:`crane_cosim.app.layouts.random_layout`
seeds ``0 .. N-1``, each with and without sensor noise) are run through the
four FMUs and our master, several at a time, each in a warm worker process
(:func:`crane_cosim.app.sweep.execute_run`, :mod:`crane_cosim.app.warm`: the
FMUs are loaded once per worker and reset between runs; progress on stderr in runs
per minute). Each run stops :data:`crane_cosim.app.crane_sweep.SETTLE_AFTER_S`
(3 s) after the planner reports reached / stuck / too close, once the trolley
rests (the settle rule of ``crane-cosim run --settle-after``,
:class:`crane_cosim.master.run.RunOptions`).

Columns: transport time, peak swing, residual swing 2 s after arrival, final
position error, minimum clearance and collisions of the paper experiment; the
success rate (goal reached, no collision), collision count and the planner's
stop reasons over the layouts.

    .venv/bin/python -m benchmarks.transport                 # table, 200 layouts
    .venv/bin/python -m benchmarks.transport --layouts 20 --json

``--family NAME|all`` runs the layout families of :mod:`crane_cosim.app.families`
instead (seeds ``--seeds``, default 1000-1039: reporting seeds; tune on seeds
below 1000 only), by default with the ``beyond_paper`` combination only. The
feasibility filter (:func:`crane_cosim.crane_components.layout.feasibility`, on the true
map with the planner's margin) drops the layouts without a route; success
(reached, no collision) is reported per family on the feasible ones, with and
without noise, one row each:

    .venv/bin/python -m benchmarks.transport --family wall --seeds 1000-1003 --json

``--native plant`` swaps the plant instance for the C FMU ``CranePlantNative.fmu``
of ``native/`` (built into a temporary folder, ``python -m native.build``), the
master's ``--swap`` (:attr:`crane_cosim.master.run.RunOptions.swaps`), so that the
plant's 1 ms steps run in C; ``--native pair`` swaps the controller too
(``AntiSwayControllerNative.fmu``). A combination that sets a parameter the native
FMU lacks is refused before any run, naming the parameters (docs/performance.md,
"Native FMUs in the transports").
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

from crane_cosim.master.progress import progress_bar  # noqa: E402

from crane_cosim.app import families  # noqa: E402
from crane_cosim.app.crane_sweep import SETTLE_AFTER_S  # noqa: E402
from crane_cosim.app.families import family_layout, family_names, feasible_seeds, parse_seeds  # noqa: E402
from crane_cosim.app.sweep import RunPoint, RunTask, execute_run  # noqa: E402

__all__ = [
    "COMBINATIONS",
    "NATIVE",
    "main",
    "native_swaps",
    "run_combination",
    "run_family",
    "unsupported_parameters",
]

#: Sensor noise of the "noisy" runs [m] (one HC-SR04 quantisation step).
NOISE = 0.003
#: Planner settings of the new modes (docs/results.md, "Beyond the paper").
_CONT = {"planner.mode": 1}
_ESC = {"planner.escape": True}
_FAST = {"controller.v_max_x": 0.15, "controller.v_max_y": 0.15, "controller.a_max": 0.3}
#: guarded unknown cells (docs/model/planner.md, "Guarded unknown")
_GUARD = {"planner.unknown_policy": 1}
_SCHED_NOTCH = {"controller.schedule_L": True}
_SCHED_ZVD = {"controller.shaper": 3, "controller.schedule_L": True}
#: the sensor fan (both the sensor's and the planner's copy) turned from +x to the
#: paper's start-goal bearing atan2(0.55, 1.0) = 28.8 deg: detours to +y stay in view
_TOWARD_GOAL = {"sensor.heading": math.atan2(0.55, 1.0), "planner.heading": math.atan2(0.55, 1.0)}
_NEW = {"variant": "paper_2dof_case2", **_CONT, **_ESC, **_GUARD, **_FAST}
#: the best combination: ``beyond_paper`` (steered fan, fast hoist, time limit 90 s)
BEYOND = "beyond: cont + escape + guarded, steered fan, fast + fast hoist, sched ZVD"
#: label -> sweep parameters (variant + bindings). The paper's rows come first.
COMBINATIONS: dict[str, dict[str, Any]] = {
    "feedforward + paper planner": {"variant": "paper_feedforward"},
    "2dof case2 + paper planner": {"variant": "paper_2dof_case2"},
    "2dof case2 + paper planner + escape": {"variant": "paper_2dof_case2", **_ESC},
    "2dof case2 + continuous": {"variant": "paper_2dof_case2", **_CONT},
    "2dof case2 + continuous + escape": {"variant": "paper_2dof_case2", **_CONT, **_ESC},
    "2dof case2 + continuous + escape, fast": {
        "variant": "paper_2dof_case2",
        **_CONT,
        **_ESC,
        **_FAST,
    },
    "2dof case2 + paper planner + guarded": {"variant": "paper_2dof_case2", **_GUARD},
    "new: cont + escape + guarded, fast, sched notch": {**_NEW, **_SCHED_NOTCH},
    "new: cont + escape + guarded, fast, sched ZVD": {**_NEW, **_SCHED_ZVD},
    "new: cont + escape + guarded, fast, sched ZVD, fan toward the goal": {
        **_NEW,
        **_SCHED_ZVD,
        **_TOWARD_GOAL,
    },
    # the scenario folder scenarios/beyond_paper (crane_cosim.app.scenario.BEYOND_VARIANTS)
    BEYOND: {"variant": "beyond_paper"},
    f"{BEYOND}, L x0.8": {"variant": "beyond_paper", "controller.L_scale": 0.8},
    f"{BEYOND}, L x1.2": {"variant": "beyond_paper", "controller.L_scale": 1.2},
    # the faster, less calm shaper: peak swing above the planner's 2-deg swing margin
    f"{BEYOND}, ZV": {"variant": "beyond_paper", "controller.shaper": 2},
    "new: cont + escape + guarded, fast, sched notch, L x0.8": {
        **_NEW,
        **_SCHED_NOTCH,
        "controller.L_scale": 0.8,
    },
    "new: cont + escape + guarded, fast, sched notch, L x1.2": {
        **_NEW,
        **_SCHED_NOTCH,
        "controller.L_scale": 1.2,
    },
    "new: cont + escape + guarded, fast, sched ZVD, L x0.8": {
        **_NEW,
        **_SCHED_ZVD,
        "controller.L_scale": 0.8,
    },
    "new: cont + escape + guarded, fast, sched ZVD, L x1.2": {
        **_NEW,
        **_SCHED_ZVD,
        "controller.L_scale": 1.2,
    },
}


#: ``--native``: the instances swapped for the C FMUs of ``native/`` (docs/native.md)
NATIVE: dict[str, tuple[str, ...]] = {"plant": ("plant",), "pair": ("plant", "controller")}


def native_swaps(which: str, out_dir: Path) -> tuple[str, ...]:
    """Build the native FMUs of ``NATIVE[which]`` into ``out_dir``; return their swaps.

    Each swap is ``INSTANCE=FILE.fmu`` with an absolute path (``--swap``).
    """
    from native.build import build_native_controller, build_native_plant

    build = {"plant": build_native_plant, "controller": build_native_controller}
    return tuple(f"{inst}={build[inst](out_dir).resolve()}" for inst in NATIVE[which])


def unsupported_parameters(label: str, swaps: tuple[str, ...]) -> list[str]:
    """``instance.variable`` parameters of combination ``label`` missing in a swapped FMU.

    The parameters are those the variant's system sets
    (:func:`crane_cosim.app.scenario.crane_system`) plus the combination's own
    bindings; a swapped FMU must declare each of its instance's (names from its
    ``modelDescription.xml``).
    """
    from fmpy import read_model_description

    from crane_cosim.app.scenario import VARIANTS, crane_system

    combo = COMBINATIONS[label]
    spec = crane_system(VARIANTS[combo["variant"]])
    wanted = {f"{c.name}.{k}" for c in spec.components for k in c.parameters}
    wanted |= {k for k in combo if "." in k}
    missing = []
    for swap in swaps:
        inst, _, fmu = swap.partition("=")
        have = {f"{inst}.{v.name}" for v in read_model_description(fmu).modelVariables}
        missing += sorted(k for k in wanted if k.startswith(f"{inst}.") and k not in have)
    return missing


def _run(
    params: dict[str, Any],
    fmu_dir: str | None,
    timeout: float,
    settle: float = SETTLE_AFTER_S,
    swaps: tuple[str, ...] = (),
) -> dict[str, Any]:
    """One isolated run; its whole summary.json (plus ``status``, ``error``, ``run_cpu_s``)."""
    tmp = Path(tempfile.mkdtemp(prefix="crane_bench_"))
    try:
        point = RunPoint(0, "run", {}, params)
        task = RunTask(
            point=point,
            run_dir=str(tmp / "run"),
            timeout_s=timeout,
            settle_after_s=settle,
            interval=0.01,
            keep=True,
            fmu_dir=fmu_dir,
            swaps=swaps,
        )
        row = execute_run(task)
        summary: dict[str, Any] = {}
        p = tmp / "run" / "summary.json"
        if p.exists():
            summary = json.loads(p.read_text())
        summary["status"] = row["status"]
        summary["error"] = row.get("error", "")
        summary["run_cpu_s"] = row.get("run_cpu_s")
        return summary
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


_JOURNAL_KEYS = (
    "status",
    "error",
    "reached_goal",
    "planner_status",
    "planner_reason_code",
    "planner_reason",
    "collisions",
    "transport_time_s",
    "max_swing_deg",
    "residual_swing_deg",
    "final_error_mm",
    "min_clearance_mm",
    "success",
    "outcome",
    "sim_time_s",
    "run_cpu_s",
)


class _Progress:
    """Runs done, runs per minute and CPU per run, as the project's bar (master.progress)."""

    def __init__(self, total: int, label: str) -> None:
        self.bar = progress_bar(total, unit=" runs", desc=label, delay=0.0)
        self.n, self.t0, self.cpu = 0, time.perf_counter(), 0.0

    def done(self, cpu: float | None = None) -> None:
        self.n += 1
        self.cpu += cpu or 0.0
        rate = 60.0 * self.n / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{rate:.1f} runs/min, {self.cpu / self.n:.1f} s CPU/run", False)
        self.bar.update(1)
        if self.n >= self.bar.total:
            self.bar.close()


def _ok(s: dict[str, Any]) -> bool:
    if "success" in s:  # the summary's own outcome rule, where it has one
        return bool(s["success"])
    return bool(s.get("reached_goal")) and not s.get("collisions")


def _stopped_with_reason(s: dict[str, Any]) -> bool:
    return s.get("planner_status") in ("stuck", "too_close") and bool(s.get("planner_reason"))


def run_combination(
    label: str,
    n_layouts: int,
    workers: int,
    fmu_dir: str | None,
    timeout: float,
    first_seed: int = 0,
    stop_time: float = 60.0,
    journal: Path | None = None,
    swaps: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Paper experiment + layouts for one combination; one result row.

    The paper run settles 10 s after arrival (residual swing from 2 s after it);
    the layout runs :data:`SETTLE_AFTER_S`, all stop at ``stop_time`` [s] at the latest. With
    ``journal``, every finished run is appended to that JSON-lines file at once
    (label, parameters, the summary's main keys), so a long run stopped half-way
    keeps what it has done.
    """
    base = dict(COMBINATIONS[label])
    jobs: list[tuple[dict[str, Any], float]] = [
        ({**base, "sensor_noise_std": NOISE, "stop_time": stop_time}, 10.0)
    ]
    for seed in range(first_seed, first_seed + n_layouts):
        for noise in (0.0, NOISE):
            jobs.append(
                (
                    {
                        **base,
                        "layout_seed": seed,
                        "sensor_noise_std": noise,
                        "stop_time": stop_time,
                    },
                    SETTLE_AFTER_S,
                )
            )
    lock = threading.Lock()
    progress = _Progress(len(jobs), label)

    def one(job: tuple[dict[str, Any], float]) -> dict[str, Any]:
        s = _run(job[0], fmu_dir, timeout, job[1], swaps)
        _journal_line(journal, lock, label, job[0], s)
        with lock:
            progress.done(s.get("run_cpu_s"))
        return s

    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(one, jobs))
    paper, lay = results[0], results[1:]
    reasons = Counter(
        s.get("planner_reason") or s.get("error") or s.get("planner_status") or "?"
        for s in lay
        if not _ok(s)
    )
    n = len(lay)
    return {
        "mode": label,
        "layouts": n_layouts,
        "runs": n,
        "success_rate": (sum(_ok(s) for s in lay) / n) if n else math.nan,
        "collisions": int(sum(int(s.get("collisions") or 0) for s in lay))
        + int(paper.get("collisions") or 0),
        "unexplained_failures": sum(1 for s in lay if not _ok(s) and not _stopped_with_reason(s)),
        "failure_reasons": dict(reasons),
        "transport_time_s": paper.get("transport_time_s"),
        "max_swing_deg": paper.get("max_swing_deg"),
        "residual_swing_deg": paper.get("residual_swing_deg"),
        "final_error_mm": paper.get("final_error_mm"),
        "min_clearance_mm": paper.get("min_clearance_mm"),
        "paper_collisions": paper.get("collisions"),
        "paper_status": paper.get("planner_status"),
        "paper_reason": paper.get("planner_reason"),
        "residual_swing_x_deg": paper.get("residual_swing_x_deg"),
        "residual_swing_y_deg": paper.get("residual_swing_y_deg"),
        "failures": [
            {
                "seed": j[0].get("layout_seed"),
                "noise": j[0].get("sensor_noise_std"),
                "status": s.get("planner_status"),
                "code": s.get("planner_reason_code"),
                "collisions": s.get("collisions"),
            }
            for j, s in zip(jobs[1:], lay, strict=True)
            if not _ok(s)
        ],
    }


def _journal_line(
    journal: Path | None, lock: threading.Lock, label: str, params: dict, s: dict
) -> None:
    """Append one finished run to the JSON-lines journal (if any)."""
    if journal is None:
        return
    keep = {k: s.get(k) for k in _JOURNAL_KEYS}
    line = json.dumps({"mode": label, "params": params, **keep}, default=str)
    with lock, open(journal, "a", encoding="utf-8") as f:
        f.write(line + "\n")


def run_family(
    label: str,
    family: str,
    seeds: list[int],
    workers: int,
    fmu_dir: str | None,
    timeout: float,
    stop_time: float = 100.0,
    journal: Path | None = None,
    swaps: tuple[str, ...] = (),
) -> list[dict[str, Any]]:
    """The feasible layouts of one family, with and without noise: one row per noise.

    Each run's world is the family layout (``obstacles``, ``start`` and ``goal``
    of the sweep parameters); the run stops :data:`SETTLE_AFTER_S` after the
    planner's verdict once the trolley rests, at ``stop_time`` at the latest.
    Each row also has ``wall_s`` (the whole family), ``cpu_s`` (the warm
    workers' CPU time of its runs) and ``sim_s`` (simulated time of its runs).
    """
    base = dict(COMBINATIONS[label])
    ok, infeasible = feasible_seeds(family, seeds)
    jobs: list[dict[str, Any]] = []
    for seed in ok:
        lay = family_layout(family, seed)
        world = {
            "obstacles": [[b.x_min, b.x_max, b.y_min, b.y_max, b.height] for b in lay.boxes],
            "start": list(lay.start),
            "goal": list(lay.goal),
        }
        for noise in (0.0, NOISE):
            jobs.append({**base, **world, "sensor_noise_std": noise, "stop_time": stop_time})
    lock = threading.Lock()
    progress = _Progress(len(jobs), f"{label} | {family}")

    def one(params: dict[str, Any]) -> dict[str, Any]:
        s = _run(params, fmu_dir, timeout, SETTLE_AFTER_S, swaps)
        _journal_line(journal, lock, f"{label} | {family}", params, s)
        with lock:
            progress.done(s.get("run_cpu_s"))
        return s

    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(one, jobs))
    wall = time.perf_counter() - t0
    rows = []
    for noise in (0.0, NOISE):
        mine = [
            (j, s) for j, s in zip(jobs, results, strict=True) if j["sensor_noise_std"] == noise
        ]
        n = len(mine)
        rows.append(
            {
                "mode": label,
                "family": family,
                "noise": noise,
                "seeds": f"{min(seeds)}-{max(seeds)}" if seeds else "",
                "layouts": len(seeds),
                "feasible": len(ok),
                "infeasible": infeasible,
                "runs": n,
                "success": sum(_ok(s) for _, s in mine),
                "success_rate": (sum(_ok(s) for _, s in mine) / n) if n else math.nan,
                "collisions": int(sum(int(s.get("collisions") or 0) for _, s in mine)),
                "failure_reasons": dict(
                    Counter(
                        s.get("planner_reason") or s.get("error") or s.get("planner_status") or "?"
                        for _, s in mine
                        if not _ok(s)
                    )
                ),
                "failures": [
                    {
                        "seed": ok[k // 2],
                        "status": s.get("planner_status"),
                        "code": s.get("planner_reason_code"),
                        "collisions": s.get("collisions"),
                    }
                    for k, (j, s) in enumerate(zip(jobs, results, strict=True))
                    if j["sensor_noise_std"] == noise and not _ok(s)
                ],
                "wall_s": round(wall, 1),
                "cpu_s": round(sum(float(s.get("run_cpu_s") or 0.0) for _, s in mine), 1),
                "sim_s": round(sum(float(s.get("sim_time_s") or 0.0) for _, s in mine), 1),
            }
        )
    return rows


def _throughput(rows: list[dict[str, Any]], wall: float, workers: int) -> str:
    """One line: runs, wall, CPU per run and what 500 runs take on ``workers`` cores."""
    n = sum(r["runs"] for r in rows)
    cpu = sum(r.get("cpu_s", 0.0) for r in rows)
    sim = sum(r.get("sim_s", 0.0) for r in rows)
    if not n:
        return "throughput: no runs"
    per = cpu / n
    return (
        f"throughput: {n} runs in {wall:.0f} s wall ({60 * n / wall:.1f} runs/min), "
        f"{per:.2f} s CPU and {sim / n:.1f} s simulated per run; 500 runs on {workers} "
        f"cores from the CPU time: {500 * per / workers / 60:.1f} min"
    )


def _family_main(a: argparse.Namespace, labels: list[str]) -> int:
    t0 = time.perf_counter()
    rows = []
    for lb in labels:
        for fam in family_names(a.family):
            rows += run_family(
                lb,
                fam,
                parse_seeds(a.seeds),
                a.workers,
                a.fmu_dir,
                a.timeout,
                a.stop_time,
                a.journal,
                a.swaps,
            )
    print(_throughput(rows, time.perf_counter() - t0, a.workers), file=sys.stderr)
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print("| combination | family | noise [mm] | feasible | success | collisions | failures |")
    print("|" + "---|" * 7)
    for r in rows:
        print(
            f"| {r['mode']} | {r['family']} | {1e3 * r['noise']:.0f} "
            f"| {r['feasible']}/{r['layouts']} | {families.success_cell(r)} | {r['collisions']} "
            f"| {r['failure_reasons']} |"
        )
    return 0


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    """Command line: print the table (or ``--json``); exit code 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=200, help="random layouts (seeds 0..N-1)")
    ap.add_argument("--json", action="store_true", help="print a JSON list of row objects")
    ap.add_argument("--workers", type=int, default=2, help="runs at a time")
    ap.add_argument("--only", action="append", help="run only the combinations named")
    ap.add_argument("--fmu-dir", default=None, help="folder of the four FMUs")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall limit per run [s]")
    ap.add_argument("--first-seed", type=int, default=0, help="first layout seed")
    ap.add_argument(
        "--stop-time",
        type=float,
        default=None,
        help="simulated time per run [s] (default 60; with --family 100, beyond the planner's "
        "90 s time limit of beyond_paper, so every run ends with a verdict)",
    )
    ap.add_argument(
        "--journal", type=Path, default=None, help="append every finished run to this JSONL file"
    )
    ap.add_argument("--family", help="layout family (crane_cosim.app.families) or 'all'")
    ap.add_argument("--seeds", default="1000-1039", help="family seeds (default 1000-1039)")
    ap.add_argument(
        "--native",
        choices=sorted(NATIVE),
        help="run the plant (plant) or the plant and the controller (pair) as the C FMUs "
        "of native/, swapped in for the pythonfmu ones",
    )
    a = ap.parse_args(argv)
    if a.stop_time is None:
        a.stop_time = 100.0 if a.family else 60.0
    labels = a.only or ([BEYOND] if a.family else list(COMBINATIONS))
    unknown = [lb for lb in labels if lb not in COMBINATIONS]
    if unknown:
        ap.error(f"unknown combination {unknown[0]!r}; known: {', '.join(COMBINATIONS)}")
    if a.family is not None:
        try:
            family_names(a.family)
            parse_seeds(a.seeds)
        except ValueError as exc:
            ap.error(str(exc))
    if a.native is None:
        a.swaps = ()
        return _main(a, labels)
    with tempfile.TemporaryDirectory(prefix="crane_native_") as tmp:
        a.swaps = native_swaps(a.native, Path(tmp))
        for lb in labels:
            missing = unsupported_parameters(lb, a.swaps)
            if missing:
                ap.error(
                    f"--native {a.native}: combination {lb!r} sets {', '.join(missing)}, "
                    "which the native FMUs do not have"
                )
        return _main(a, labels)


def _main(a: argparse.Namespace, labels: list[str]) -> int:
    """The benchmark of the parsed command line ``a`` (``a.swaps``: the swaps of every run)."""
    if a.family is not None:
        return _family_main(a, labels)
    rows = [
        run_combination(
            lb,
            a.layouts,
            a.workers,
            a.fmu_dir,
            a.timeout,
            a.first_seed,
            a.stop_time,
            a.journal,
            a.swaps,
        )
        for lb in labels
    ]
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    head = (
        "| combination | transport [s] | peak swing [deg] | residual [deg] | final error [mm] "
        "| min clearance [mm] | collisions | layouts | success |"
    )
    print(head)
    print("|" + "---|" * 9)
    for r in rows:
        print(
            f"| {r['mode']} | {_fmt(r['transport_time_s'])} | {_fmt(r['max_swing_deg'])} "
            f"| {_fmt(r['residual_swing_deg'])} | {_fmt(r['final_error_mm'])} "
            f"| {_fmt(r['min_clearance_mm'], 1)} | {r['collisions']} | {r['layouts']} "
            f"| {_fmt(100 * r['success_rate'], 1)} % |"
        )
    for r in rows:
        if r["layouts"] and r["failure_reasons"]:
            print(f"\n{r['mode']}: failures {r['failure_reasons']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
