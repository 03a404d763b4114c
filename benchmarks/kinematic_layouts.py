"""Kinematic drives on the random layouts: planner + sensing without the plant (issues 5, 8).

A quick stand-in for ``benchmarks/transport.py`` when only planning and
sensing matter (:func:`crane_cosim.crane_components.kinematic.kinematic_drive`: ideal
trolley at 0.1 m/s, hoist 0.05 m/s, no swing). For each fan setting it drives
:func:`crane_cosim.app.layouts.random_layout` seeds ``0 .. N-1``, each with and
without 3 mm sensor noise, with the planner in continuous + escape + guarded
mode, and prints success, collisions, the smallest true clearance and the
stop codes.

    .venv/bin/python -m benchmarks.kinematic_layouts --layouts 200 --fan fixed --fan steer

With ``--family NAME|all`` it drives the layout families of
:mod:`crane_cosim.app.families` instead, on the seeds of ``--seeds`` (default
1000-1039: reporting seeds; tune on seeds below 1000 only), with the planner
and reference speeds of the ``beyond_paper`` scenario (its ``planner.*``
bindings, trolley 0.2 m/s, hoist 0.1 m/s) and the steered fan. Layouts that
:func:`crane_cosim.crane_components.layout.feasibility` finds infeasible on the true map
are not driven; success is reported per family on the feasible ones, with and
without noise:

    .venv/bin/python -m benchmarks.kinematic_layouts --family all --seeds 1000-1019

``beyond_paper`` selects the route mode (``planner.algorithm = 1``,
``docs/route_mode.md``); ``--srinivas`` drives the Srinivas planner with the
scenario's other options instead (the planner before the route mode).
``--cost`` prints the CPU time of recognition + planning per 50 ms period of
both planners, measured in the same process:

    .venv/bin/python -m benchmarks.kinematic_layouts --cost --family random --seeds 0-2
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from multiprocessing import Pool
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

from crane_cosim.crane_components.kinematic import kinematic_drive, kinematic_route_drive  # noqa: E402
from crane_cosim.crane_components.planner import PlannerConfig  # noqa: E402
from crane_cosim.crane_components.uss import SensorConfig  # noqa: E402

from crane_cosim.app.families import (  # noqa: E402
    family_layout,
    family_names,
    feasible_seeds,
    parse_seeds,
    success_cell,
)
from crane_cosim.app.layouts import random_layout  # noqa: E402
from crane_cosim.app.scenario import BEYOND_EXTRA, PAPER_GOAL, PAPER_START  # noqa: E402

__all__ = ["BEYOND_PLANNER", "FANS", "drive_family", "drive_one", "main"]

#: Sensor noise of the noisy drives [m].
NOISE = 0.003
#: fan setting -> (initial bearing [rad], steered)
FANS: dict[str, tuple[float, bool]] = {
    "fixed": (0.0, False),
    "toward-goal": (
        math.atan2(PAPER_GOAL[1] - PAPER_START[1], PAPER_GOAL[0] - PAPER_START[0]),
        False,
    ),
    "steer": (0.0, True),
}


def drive_one(job: tuple[str, int, float]) -> dict[str, Any]:
    """One drive: ``(fan, seed, noise)`` -> a result row."""
    fan, seed, noise = job
    heading, steer = FANS[fan]
    sensor = SensorConfig(noise_std=noise, seed=seed, heading=heading)
    cfg = PlannerConfig(mode=1, escape=True, unknown_policy=1)
    r = kinematic_drive(
        random_layout(seed), PAPER_START, PAPER_GOAL, cfg, sensor, steer=steer, t_max=400.0
    )
    return {
        "fan": fan,
        "seed": seed,
        "noise": noise,
        "code": int(r.step.code),
        "status": int(r.step.status),
        "time_s": round(r.time, 2),
        "timed_out": r.timed_out,
        "min_clearance_mm": 1e3 * r.min_clearance if math.isfinite(r.min_clearance) else None,
        "reason": r.step.reason,
    }


#: The planner of the ``beyond_paper`` scenario: its ``planner.*`` bindings.
BEYOND_PLANNER: dict[str, Any] = {
    k.split(".", 1)[1]: v for k, v in BEYOND_EXTRA.items() if k.startswith("planner.")
}
#: Its reference speeds [m/s]: trolley (X-Y) and hoist.
BEYOND_SPEED = (
    float(BEYOND_EXTRA["controller.v_max_x"]),
    float(BEYOND_EXTRA["controller.v_max_z"]),
)


#: ``--srinivas``: drive the Srinivas planner with beyond_paper's options even
#: where beyond_paper selects the route mode (``planner.algorithm = 1``).
FORCE_SRINIVAS = False


def drive_family(job: tuple[str, int, float]) -> dict[str, Any]:
    """One family drive ``(family, seed, noise)`` with the beyond_paper planner -> a row.

    ``planner.algorithm = 1`` (the route mode, docs/route_mode.md) drives
    :func:`~crane_cosim.crane_components.kinematic.kinematic_route_drive`; otherwise the
    Srinivas planner with the scenario's options.
    """
    family, seed, noise = job
    lay = family_layout(family, seed)
    sensor = SensorConfig(noise_std=noise, seed=seed)
    opts = {k: v for k, v in BEYOND_PLANNER.items() if k != "algorithm"}
    speeds = {"speed": BEYOND_SPEED[0], "hoist_speed": BEYOND_SPEED[1], "t_max": 400.0}
    t0 = time.process_time()
    if BEYOND_PLANNER.get("algorithm", 0) == 1 and not FORCE_SRINIVAS:
        r = kinematic_route_drive(lay.boxes, lay.start, lay.goal, sensor=sensor, **speeds)
    else:
        r = kinematic_drive(
            lay.boxes, lay.start, lay.goal, PlannerConfig(**opts), sensor, steer=True, **speeds
        )
    return {
        "family": family,
        "seed": seed,
        "noise": noise,
        "code": int(r.step.code),
        "success": int(r.step.code) == 1 and not r.min_clearance < 0.0,
        "time_s": round(r.time, 2),
        "timed_out": r.timed_out,
        "min_clearance_mm": 1e3 * r.min_clearance if math.isfinite(r.min_clearance) else None,
        "reason": r.step.reason,
        "cpu_s": round(time.process_time() - t0, 2),
        "cpu_ms_per_period": round(1e3 * r.cpu_s / max(r.steps, 1), 3),
    }


def family_summary(rows: list[dict[str, Any]], checked: dict[str, list[int]]) -> list[dict]:
    """Per family and noise: feasible layouts, successes, collisions, stop codes."""
    out = []
    for fam, feasible in checked.items():
        for noise in (0.0, NOISE):
            mine = [r for r in rows if r["family"] == fam and r["noise"] == noise]
            ok = sum(r["success"] for r in mine)
            clear = [r["min_clearance_mm"] for r in mine if r["min_clearance_mm"] is not None]
            out.append(
                {
                    "family": fam,
                    "noise": noise,
                    "layouts": feasible[1],
                    "feasible": feasible[0],
                    "success": ok,
                    "success_rate": ok / len(mine) if mine else math.nan,
                    "collisions": sum(c < 0 for c in clear),
                    "timed_out": sum(r["timed_out"] for r in mine),
                    "stops": dict(
                        sorted(Counter(r["code"] for r in mine if not r["success"]).items())
                    ),
                    "cpu_s": round(sum(r["cpu_s"] for r in mine), 1),
                }
            )
    return out


def _family_main(a: argparse.Namespace) -> int:
    families = family_names(a.family)
    seeds = parse_seeds(a.seeds)
    checked: dict[str, list[int]] = {}
    infeasible: list[dict[str, Any]] = []
    jobs = []
    for fam in families:
        ok, bad = feasible_seeds(fam, seeds)
        jobs += [(fam, seed, noise) for seed in ok for noise in (0.0, NOISE)]
        infeasible += bad
        checked[fam] = [len(ok), len(seeds)]
    # seed-major: a run stopped half-way has every family on its first seeds
    jobs.sort(key=lambda j: (seeds.index(j[1]), families.index(j[0]), j[2]))
    t0 = time.perf_counter()
    rows = []
    with Pool(a.workers) as pool:
        for row in pool.imap_unordered(drive_family, jobs, chunksize=1):
            rows.append(row)
            if a.journal is not None:  # every finished drive at once: a stopped run keeps them
                with open(a.journal, "a", encoding="utf-8") as f:
                    f.write(json.dumps(row) + "\n")
    wall = time.perf_counter() - t0
    order = {job: k for k, job in enumerate(jobs)}
    rows.sort(key=lambda r: order[(r["family"], r["seed"], r["noise"])])
    summary = family_summary(rows, checked)
    if a.json:
        doc = {
            "seeds": a.seeds,
            "planner": BEYOND_PLANNER,
            "srinivas": FORCE_SRINIVAS,
            "speed_m_s": BEYOND_SPEED,
            "summary": summary,
            "infeasible": infeasible,
            "drives": rows,
            "wall_s": round(wall, 1),
            "workers": a.workers,
        }
        print(json.dumps(doc, indent=1))
        return 0
    which = "Srinivas options of" if FORCE_SRINIVAS else "planner of"
    print(f"seeds {a.seeds}; {which} beyond_paper {BEYOND_PLANNER}, steered fan")
    print("| family | noise [mm] | feasible | success | collisions | timed out | stops | cpu [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in summary:
        print(
            f"| {r['family']} | {1e3 * r['noise']:.0f} | {r['feasible']}/{r['layouts']} "
            f"| {success_cell(r)} | {r['collisions']} | {r['timed_out']} | {r['stops']} "
            f"| {r['cpu_s']} |"
        )
    print(f"wall {wall:.0f} s for {len(rows)} drives, {a.workers} workers")
    return 0


def main_cost(seeds: str, family: str) -> int:
    """``--cost``: CPU time of recognition + planning per 50 ms period, both planners,
    same process, on ``family`` (a name, a comma list or ``all``) and ``seeds``
    (3 mm noise). The route mode's recognition (``OccupancyRecognizer.update``) is
    also timed on its own."""
    from crane_cosim.crane_components.occupancy import OccupancyRecognizer

    tot = {"srinivas (beyond_paper options)": [0.0, 0], "route mode": [0.0, 0]}
    opts = {k: v for k, v in BEYOND_PLANNER.items() if k != "algorithm"}
    rec_cpu = [0.0]
    update = OccupancyRecognizer.update

    def timed(self: OccupancyRecognizer, *args: Any, **kw: Any) -> None:
        c0 = time.process_time()
        update(self, *args, **kw)
        rec_cpu[0] += time.process_time() - c0

    OccupancyRecognizer.update = timed  # type: ignore[method-assign]
    jobs = [(f, seed) for seed in parse_seeds(seeds) for f in family_names(family)]
    for fam, seed in jobs:
        lay = family_layout(fam, seed)
        sensor = SensorConfig(noise_std=NOISE, seed=seed)
        r0 = kinematic_drive(
            lay.boxes, lay.start, lay.goal, PlannerConfig(**opts), sensor, steer=True, t_max=60.0
        )
        r1 = kinematic_route_drive(lay.boxes, lay.start, lay.goal, sensor=sensor, t_max=60.0)
        for k, r in zip(tot, (r0, r1), strict=True):
            tot[k][0] += r.cpu_s
            tot[k][1] += r.steps
    OccupancyRecognizer.update = update  # type: ignore[method-assign]
    for k, (cpu, n) in tot.items():
        print(f"{k}: {1e3 * cpu / max(n, 1):.2f} ms CPU per period over {n} periods")
    n = max(tot["route mode"][1], 1)
    print(f"  of which the occupancy recognizer's update: {1e3 * rec_cpu[0] / n:.2f} ms per period")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line: one summary line per fan setting (or ``--json`` rows); exit code 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=200, help="random layouts (seeds 0..N-1)")
    ap.add_argument("--fan", action="append", choices=list(FANS), help="fan setting(s)")
    ap.add_argument("--workers", type=int, default=2, help="drives at a time")
    ap.add_argument("--json", action="store_true", help="print every drive as JSON")
    ap.add_argument("--family", help="layout family (crane_cosim.app.families) or 'all'")
    ap.add_argument("--seeds", default="1000-1039", help="family seeds, e.g. 1000-1039 (default)")
    ap.add_argument("--journal", type=Path, help="family drives: append each to this JSONL file")
    ap.add_argument(
        "--srinivas",
        action="store_true",
        help="family drives: the Srinivas planner with beyond_paper's options (not the route mode)",
    )
    ap.add_argument(
        "--cost",
        action="store_true",
        help="recognition + planning CPU per period of both planners (--family, --seeds)",
    )
    a = ap.parse_args(argv)
    global FORCE_SRINIVAS
    FORCE_SRINIVAS = bool(a.srinivas)  # before the pool forks
    if a.cost:
        return main_cost(a.seeds, a.family or "random")
    if a.family is not None:
        try:
            return _family_main(a)
        except ValueError as exc:
            ap.error(str(exc))
    fans = a.fan or ["fixed", "steer"]
    jobs = [(f, s, n) for f in fans for s in range(a.layouts) for n in (0.0, NOISE)]
    t0 = time.perf_counter()
    with Pool(a.workers) as pool:
        rows = pool.map(drive_one, jobs, chunksize=1)
    wall = time.perf_counter() - t0
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    for f in fans:
        mine = [r for r in rows if r["fan"] == f]
        ok = sum(r["code"] == 1 for r in mine)
        codes = Counter(r["code"] for r in mine if r["code"] != 1)
        clear = [r["min_clearance_mm"] for r in mine if r["min_clearance_mm"] is not None]
        print(
            f"{f}: reached {ok}/{len(mine)} ({100 * ok / len(mine):.1f} %), "
            f"collisions {sum(c < 0 for c in clear)}, "
            f"smallest clearance {min(clear, default=math.inf):.1f} mm, "
            f"timed out {sum(r['timed_out'] for r in mine)}, stops {dict(sorted(codes.items()))}"
        )
    print(f"wall {wall:.0f} s for {len(rows)} drives, {a.workers} workers")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
