"""The contenders of ``benchmarks/cosim_speed.py``: what runs inside each child process.

``cosim_speed.py`` writes one JSON job per run and starts ``cosim_speed.py --child
JOB`` in a fresh interpreter; :func:`child_main` runs the job's contender (see the
table in ``cosim_speed.py``'s docstring), times it from before its FMUs are loaded
to after the last row is written (wall and CPU of the process), and writes the
report next to the job.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["child_main", "drive_direct", "native_cores", "plain_spec"]

CHAIN_SCRIPT = ROOT / "benchmarks" / "chain_fmus" / "crane_cosim_chain_link.py"


def _preload() -> None:
    """Import what every contender's FMUs import (excluded from the timings)."""
    import control  # noqa: F401
    import numpy  # noqa: F401
    import scipy.linalg
    import scipy.signal  # noqa: F401


def _drive_ours_timed(job: dict[str, Any]) -> dict[str, Any]:
    """``crane_cosim.master.othertools._drive_ours``, plus loop and per-component wall times."""
    from crane_cosim.master.observers import CsvObserver
    from crane_cosim.master.othertools import _load

    from benchmarks.common import run_in_process

    t0 = time.perf_counter()
    with _load(job["ssp"]) as loaded:
        obs = CsvObserver(
            job["csv"], job["signals"], decimation=job["interval_ticks"], flush_every=1000
        )
        result, t1 = run_in_process(loaded.spec, [obs], time.perf_counter)
    return {
        "rows": obs.rows,
        "setup_s": t1 - t0,
        "loop_s": result.wall_time,
        "components": {n: s.wall_time for n, s in result.components.items()},
    }


def plain_spec(ssp: str | Path) -> Any:
    """The system of an SSP as plain data: read and its defaults resolved as
    ``open_system`` does, without validating it against the FMUs' model descriptions
    (the direct floor loads no FMU; for a valid system the spec is the same)."""
    from crane_cosim.master.ssp import load_system

    with load_system(ssp) as loaded:
        loaded.resolve_defaults()
        return loaded.spec


def _adapters(ssp: Any, validate: bool = True) -> tuple[dict[str, Any], Any]:
    """The four adapters of the SSP's system (a path, or its ``SystemSpec``), initialised
    as the engine would (no FMI); ``validate`` False: the path read by :func:`plain_spec`."""
    from crane_cosim.fmus.anti_sway_controller import AntiSwayController
    from crane_cosim.fmus.crane_plant import CranePlant
    from crane_cosim.fmus.path_planner import PathPlanner
    from crane_cosim.fmus.ultrasonic_sensor import UltrasonicSensor

    classes = {
        "plant": CranePlant,
        "sensor": UltrasonicSensor,
        "planner": PathPlanner,
        "controller": AntiSwayController,
    }
    if isinstance(ssp, (str, Path)) and not validate:
        spec = plain_spec(ssp)
    elif isinstance(ssp, (str, Path)):
        from crane_cosim.master.othertools import _load

        with _load(ssp) as loaded:
            spec = loaded.spec
    else:
        spec = ssp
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


def native_cores(sl: dict[str, Any]) -> None:
    """Swap the adapters' cores for the compiled ones (same state): the plant and the
    controller (``ccore``), the sensor's ray casts and the recognizer (``ccore_sense``)."""
    from crane_cosim.crane_components.ccore import NativeAntiSwayController, NativeCranePlant
    from crane_cosim.crane_components.ccore_sense import as_native

    py_plant, py_ctrl = sl["plant"].core, sl["controller"].core
    plant = NativeCranePlant(py_plant.params, py_plant.linear, py_plant.max_substep)
    plant.set_state(py_plant.get_state())
    if py_ctrl.time != 0.0:
        raise RuntimeError("native_cores: the controller has already ticked")
    sl["plant"].core = plant
    sl["controller"].core = NativeAntiSwayController(py_ctrl.params, py_ctrl.config, py_ctrl.h)
    sl["sensor"].core = as_native(sl["sensor"].core)
    memo = sl["planner"].memo
    rec = memo["recognizer"]
    if rec is not None:
        memo["recognizer"] = as_native(rec)
        if memo["grid"] is rec.grid:
            memo["grid"] = memo["recognizer"].grid


def _pair_ticks(plant: Any, ctrl: Any, h: float, target: Any, u: Any, po: Any, m: int) -> Any:
    """``m`` ticks of the Python plant and controller (Jacobi), the methods bound once."""
    step, ctrl_step, outputs = plant.step, ctrl.step, plant.outputs
    for _ in range(m):
        step(h, *u)
        u = ctrl_step(target, po)  # the plant outputs published before this tick
        po = outputs()
    return u, po


def drive_direct(job: dict[str, Any], shares: bool = False, core: int = 0) -> dict[str, Any]:
    """The cores in one Python loop: Jacobi, plant and controller every tick, sensor and
    planner every ``k`` ticks (their outputs published at the end of their step).

    ``job``: ``ssp`` (path or ``SystemSpec``), ``csv``, ``signals``, ``interval_ticks``;
    ``core`` 1: every core that has a compiled variant runs it (:func:`native_cores`):
    the plant and the controller, the ticks between two slow steps in one C call
    (``ccore_pair.run_pair``; with ``shares`` their cost is all in ``plant``), the
    sensor's ray casts and the obstacle recognition (``ccore_sense``).
    """
    import numpy as np
    from crane_cosim.master.engine.schedule import Clock

    sl, spec = _adapters(job["ssp"], validate=False)
    if core:
        native_cores(sl)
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
    if core:  # the k ticks of the pair between two slow steps in one C call
        from crane_cosim.crane_components.ccore_pair import run_pair
    for n0 in range(0, n_end, k):  # one slow period: sensor and planner, then k ticks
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
        m = min(k, n_end - n0)
        if core:
            t0 = pc() if shares else 0.0
            u = run_pair(plant, ctrl, h, target, u, m)
            po = plant.outputs()
            if shares:
                cost["plant"] += pc() - t0  # plant and controller together
        elif not shares:
            u, po = _pair_ticks(plant, ctrl, h, target, u, po, m)
        else:
            for _ in range(m):
                t0 = pc() if shares else 0.0
                plant.step(h, *u)
                t1 = pc() if shares else 0.0
                u = ctrl.step(target, po)  # the plant outputs published before this tick
                t2 = pc() if shares else 0.0
                po = plant.outputs()
                if shares:
                    cost["plant"] += t1 - t0 + pc() - t2
                    cost["controller"] += t2 - t1
        n = n0 + m
        if n % k == 0:  # the slow step ends: its outputs are published now
            r, target, last_step = pending
        if n % every == 0:
            t0 = pc() if shares else 0.0
            row(clock.time(n))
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
        spec = importlib.util.spec_from_file_location("_chain_direct", CHAIN_SCRIPT)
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
        res = drive_direct(job, shares=True, core=job.get("core", 0))
        res["total_s"] = time.perf_counter() - t0
        return res
    if c == "direct" and case == "chain":
        return _drive_chain_direct(job)
    if c == "direct":
        return drive_direct(job)
    if c == "direct_native":  # the direct floor with the compiled plant and controller cores
        return drive_direct(job, core=1)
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


def child_main(job_path: Path) -> int:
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
