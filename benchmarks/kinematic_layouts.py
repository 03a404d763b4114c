"""Kinematic drives on the random layouts: planner + sensing without the plant (issues 5, 8).

A quick stand-in for ``benchmarks/transport.py`` when only planning and
sensing matter (:func:`crane_components.kinematic.kinematic_drive`: ideal
trolley at 0.1 m/s, hoist 0.05 m/s, no swing). For each fan setting it drives
:func:`master.layouts.random_layout` seeds ``0 .. N-1``, each with and
without 3 mm sensor noise, with the planner in continuous + escape + guarded
mode, and prints success, collisions, the smallest true clearance and the
stop codes.

    .venv/bin/python benchmarks/kinematic_layouts.py --layouts 200 --fan fixed --fan steer

``--route`` drives the route mode (:mod:`crane_components.route_policy`) on
the layout families of :mod:`master.families` instead, with and without
noise, and reports per family on the feasible layouts:

    .venv/bin/python benchmarks/kinematic_layouts.py --route --family all --seeds 1000:1005

``--cost`` measures the CPU time of recognition + planning per 50 ms period
of both modes in the same process (paper recognizer + Srinivas continuous/
escape/guarded with the steered fan, against the route mode):

    .venv/bin/python benchmarks/kinematic_layouts.py --cost --family random --seeds 0:3
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from multiprocessing import Pool
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from crane_components.kinematic import kinematic_drive  # noqa: E402
from crane_components.planner import PlannerConfig  # noqa: E402
from crane_components.uss import SensorConfig  # noqa: E402
from master.layouts import random_layout  # noqa: E402
from master.scenario import PAPER_GOAL, PAPER_START  # noqa: E402

__all__ = ["FANS", "drive_one", "main"]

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


def drive_route(job: tuple[str, int, float]) -> dict[str, Any]:
    """One route-mode drive on a layout family: ``(family, seed, noise)`` -> a result row."""
    from crane_components.kinematic import kinematic_route_drive
    from crane_components.layout import feasibility
    from master.families import family_layout

    family, seed, noise = job
    lay = family_layout(family, seed)
    feas = feasibility(lay)
    sensor = SensorConfig(noise_std=noise, seed=seed)
    r = kinematic_route_drive(lay.boxes, lay.start, lay.goal, sensor=sensor, t_max=120.0)
    return {
        "family": family,
        "seed": seed,
        "noise": noise,
        "feasible": bool(feas.feasible),
        "code": int(r.step.code),
        "time_s": round(r.time, 2),
        "min_clearance_mm": 1e3 * r.min_clearance if math.isfinite(r.min_clearance) else None,
        "cpu_ms_per_step": 1e3 * r.cpu_s / max(r.steps, 1),  # type: ignore[attr-defined]
        "reason": r.step.reason,
    }


def main_route(argv: list[str]) -> int:
    """``--route``: the route mode on layout families (per family and seed range)."""
    from master.families import family_names

    ap = argparse.ArgumentParser(description="route mode on layout families")
    ap.add_argument("--route", action="store_true")
    ap.add_argument("--family", default="all", help="family names, comma separated, or all")
    ap.add_argument("--seeds", default="0:5", help="seed range A:B (tune below 1000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    s0, s1 = (int(v) for v in a.seeds.split(":"))
    fams = family_names(a.family)
    jobs = [(f, s, n) for f in fams for s in range(s0, s1) for n in (0.0, NOISE)]
    t0 = time.perf_counter()
    with Pool(a.workers) as pool:
        rows = pool.map(drive_route, jobs, chunksize=1)
    wall = time.perf_counter() - t0
    if a.json:
        print(json.dumps(rows, indent=1))
    for f in fams:
        for n in (0.0, NOISE):
            mine = [r for r in rows if r["family"] == f and r["noise"] == n and r["feasible"]]
            ok = sum(r["code"] == 1 for r in mine)
            clear = [r["min_clearance_mm"] for r in mine if r["min_clearance_mm"] is not None]
            codes = Counter(r["code"] for r in mine if r["code"] != 1)
            cpu = [r["cpu_ms_per_step"] for r in mine]
            print(
                f"{f:8s} noise {1e3 * n:.0f} mm: reached {ok}/{len(mine)} feasible, "
                f"collisions {sum(c < 0 for c in clear)}, smallest clearance "
                f"{min(clear, default=math.inf):.1f} mm, stops {dict(sorted(codes.items()))}, "
                f"cpu {sum(cpu) / max(len(cpu), 1):.2f} ms/step"
            )
    print(f"wall {wall:.0f} s for {len(rows)} drives, {a.workers} workers")
    return 0


def main_cost(argv: list[str]) -> int:
    """``--cost``: CPU time of recognition + planning per 50 ms period, both modes, same run."""
    from crane_components.kinematic import kinematic_drive, kinematic_route_drive
    from master.families import family_layout

    ap = argparse.ArgumentParser(description="recognition + planning cost per period")
    ap.add_argument("--cost", action="store_true")
    ap.add_argument("--family", default="random")
    ap.add_argument("--seeds", default="0:3")
    a = ap.parse_args(argv)
    s0, s1 = (int(v) for v in a.seeds.split(":"))
    tot = {"paper": [0.0, 0], "route": [0.0, 0]}
    for seed in range(s0, s1):
        lay = family_layout(a.family, seed)
        sensor = SensorConfig(noise_std=NOISE, seed=seed)
        cfg = PlannerConfig(mode=1, escape=True, unknown_policy=1)
        r0 = kinematic_drive(lay.boxes, lay.start, lay.goal, cfg, sensor, steer=True, t_max=60.0)
        r1 = kinematic_route_drive(lay.boxes, lay.start, lay.goal, sensor=sensor, t_max=60.0)
        for k, r in (("paper", r0), ("route", r1)):
            tot[k][0] += r.cpu_s
            tot[k][1] += r.steps
    for k, (cpu, n) in tot.items():
        print(f"{k}: {1e3 * cpu / max(n, 1):.2f} ms CPU per period over {n} periods")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line: one summary line per fan setting (or ``--json`` rows); exit code 0."""
    args = sys.argv[1:] if argv is None else argv
    if "--route" in args:
        return main_route(args)
    if "--cost" in args:
        return main_cost(args)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", type=int, default=200, help="random layouts (seeds 0..N-1)")
    ap.add_argument("--fan", action="append", choices=list(FANS), help="fan setting(s)")
    ap.add_argument("--workers", type=int, default=2, help="drives at a time")
    ap.add_argument("--json", action="store_true", help="print every drive as JSON")
    a = ap.parse_args(argv)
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
