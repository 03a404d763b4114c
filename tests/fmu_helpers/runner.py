"""Drive the built FMUs through FMPy in THIS (fresh) process; print one JSON result.

Usage (from the repository root): ``python -m tests.fmu_helpers.runner SCENARIO
FMU_DIR``. Each scenario also runs the plain cores directly, in the same process,
so the test can compare the two exactly. Used by ``tests/test_fmus.py`` only.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import ClassVar

import fmpy
import numpy as np
from crane_cosim.crane_components.controller import AntiSwayController as CtrlCore
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.planner import SrinivasPlanner
from crane_cosim.crane_components.plant import CranePlant as PlantCore
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

LOG: list[tuple[str, int, str, str]] = []
BOXES = [Box(0.35, 0.55, 0.0, 0.45, 0.15), Box(0.70, 0.90, 0.30, 0.75, 0.25)]


def _logger(env, name, status, category, message):
    LOG.append((name.decode(), int(status), (category or b"").decode(), message.decode()))


_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)


class Fmu:
    """One FMU instance with name-based access (thin FMPy wrapper)."""

    _cache: ClassVar[dict[str, tuple]] = {}

    def __init__(self, path: Path, instance: str, **params: float | int | bool) -> None:
        if str(path) not in self._cache:
            self._cache[str(path)] = (read_model_description(str(path)), extract(str(path)))
        md, d = self._cache[str(path)]
        self.vars = {v.name: v for v in md.modelVariables}
        self.s = FMU2Slave(
            guid=md.guid,
            unzipDirectory=d,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance,
        )
        self.s.instantiate(callbacks=_CALLBACKS, loggingOn=True)
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.set(**params)

    def init(self) -> None:
        self.s.exitInitializationMode()

    def set(self, **values: float | int | bool) -> None:
        for name, value in values.items():
            v = self.vars[name.replace("__", ".")]
            {"Real": self.s.setReal, "Integer": self.s.setInteger, "Boolean": self.s.setBoolean}[
                v.type
            ]([v.valueReference], [value])

    def get(self, *names: str) -> list:
        out = []
        for name in names:
            v = self.vars[name]
            f = {"Real": self.s.getReal, "Integer": self.s.getInteger}.get(
                v.type, self.s.getBoolean
            )
            out.append(f([v.valueReference])[0])
        return out

    def outputs(self) -> list[str]:
        return [n for n, v in self.vars.items() if v.causality == "output"]

    def step(self, t: float, h: float) -> int:
        try:
            self.s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except fmpy.fmi1.FMICallException as e:
            return int(e.status)
        return 0

    def free(self) -> None:
        self.s.terminate()
        self.s.freeInstance()


PLANT_OUT = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "L")
PLANT_OUT += ("x_load", "y_load", "z_load")


def _u(k: int) -> tuple[float, float, float]:
    t = k * 1e-3
    return (1.0 if t < 0.3 else -0.4, 0.5 * math.sin(7.0 * t), 0.3 if t < 0.2 else -0.2)


def plant_run(fmu: Fmu, core: PlantCore, n: int, k0: int = 0) -> tuple[list, list]:
    a, b = [], []
    for k in range(k0, k0 + n):
        ux, uy, uz = _u(k)
        fmu.set(u_x=ux, u_y=uy, u_z=uz)
        assert fmu.step(k * 1e-3, 1e-3) == 0
        a.append(fmu.get(*PLANT_OUT))
        if core is not None:
            core.step(1e-3, ux, uy, uz)
            o = core.outputs()
            b.append([getattr(o, n) for n in PLANT_OUT])
    return a, b


def scenario_exact(d: Path) -> dict:
    res: dict = {}
    # --- plant, linear and nonlinear, with two parameters changed
    for linear in (True, False):
        f = Fmu(d / "CranePlant.fmu", f"plant{linear}", linear=linear, T_x=0.12, L0=0.6)
        f.init()
        core = PlantCore(DEFAULT_PARAMETERS.replace(T_x=0.12, L0=0.6), linear=linear)
        init = f.get(*PLANT_OUT)
        o = core.outputs()
        res[f"plant_init_{linear}"] = [init, [getattr(o, n) for n in PLANT_OUT]]
        res[f"plant_{linear}"] = plant_run(f, core, 400)
        f.free()
    # analytic: vx_t(t) = K_x (1 - exp(-t/T_x)) for u_x = 1 V from rest
    f = Fmu(d / "CranePlant.fmu", "analytic")
    f.init()
    f.set(u_x=1.0)
    for k in range(10):
        f.step(0.1 * k, 0.1)
    res["plant_vx_1s"] = f.get("vx_t")[0]
    f.free()
    # --- sensor with obstacles, noise and dropouts
    slots = {}
    for k, b in enumerate(BOXES, 1):
        for fld in ("x_min", "x_max", "y_min", "y_max", "height"):
            slots[f"obstacle[{k}]__{fld}"] = getattr(b, fld)
    f = Fmu(
        d / "UltrasonicSensor.fmu",
        "uss",
        obstacle_count=2,
        noise_std=0.002,
        dropout_prob=0.1,
        seed=3,
        **slots,
    )
    f.set(x_t=0.05, y_t=0.10)
    f.init()
    cfg = SensorConfig(noise_std=0.002, dropout_prob=0.1, seed=3)
    core = UltrasonicArray(BOXES, Workspace(), cfg)
    ranges = [f"r[{i}]" for i in range(1, 8)]
    a, b = [f.get(*ranges)], [core.measure(0.05, 0.10).tolist()]
    for k in range(40):
        x, y = 0.05 + 0.02 * k, 0.10 + 0.012 * k
        f.set(x_t=x, y_t=y)
        assert f.step(0.05 * k, 0.05) == 0
        assert f.get("fan_heading") == [0.0]  # the paper's fixed fan
        a.append(f.get(*ranges))
        b.append(core.measure(x, y).tolist())
    res["sensor"] = [a, b]
    f.free()
    # --- planner in a loop with the real sensor core and a perfect tracker
    uss = UltrasonicArray(BOXES, Workspace())
    f = Fmu(d / "PathPlanner.fmu", "planner")
    f.init()
    rec = ObstacleRecognizer(Workspace(), 0.05, SensorConfig(), DEFAULT_PARAMETERS)
    pl = SrinivasPlanner(np.array([1.05, 0.65, 0.32]), Workspace(), params=DEFAULT_PARAMETERS)
    T = np.array([0.05, 0.10, 0.0])
    a, b = [], []
    for k in range(60):
        r = uss.measure(T[0], T[1])
        f.set(x_t=T[0], y_t=T[1], vx_t=0.0, vy_t=0.0, x_load=T[0], y_load=T[1], z_load=T[2])
        f.set(**{f"r[{i + 1}]": float(r[i]) for i in range(7)})
        assert f.step(0.05 * k, 0.05) == 0
        out = f.get("x_n", "y_n", "z_n", "status", "r_fc")
        s = pl.update(T, 0.0, rec.update(r, T[0], T[1]))
        a.append(out)
        b.append([*map(float, s.np), int(s.status), float(s.r_fc)])
        T = np.array(out[:3])
    res["planner"] = [a, b]
    f.free()
    # --- controller in a loop with a plant core, and its calculated gains
    f = Fmu(d / "AntiSwayController.fmu", "ctrl")
    f.init()
    gains = f.get(*[f"F_{a}[{i}]" for a in "xy" for i in range(1, 5)])
    ctl = CtrlCore(DEFAULT_PARAMETERS)
    res["gains"] = [gains, [*ctl.F_x.tolist(), *ctl.F_y.tolist()]]
    plant = PlantCore()
    target = (0.35, 0.30, 0.10)
    f.set(x_n=target[0], y_n=target[1], z_n=target[2])
    a, b = [], []
    for k in range(1500):
        o = plant.outputs()
        f.set(**{n: getattr(o, n) for n in PLANT_OUT if n not in ("x_load", "y_load")})
        assert f.step(k * 1e-3, 1e-3) == 0
        out = f.get(*f.outputs())
        u = ctl.step(target, o)
        a.append(out)
        b.append([*u, *ctl.reference])
        plant.step(1e-3, *u)
    res["controller"] = [a, b]
    f.free()
    # a 10 ms communication step = 10 controller ticks with held inputs
    f = Fmu(d / "AntiSwayController.fmu", "ctrl10")
    f.init()
    ctl = CtrlCore(DEFAULT_PARAMETERS)
    o = PlantCore().outputs()
    f.set(x_n=0.3, y_n=0.2, z_n=0.0, **{n: getattr(o, n) for n in PLANT_OUT[:9]}, z_load=o.z_load)
    f.step(0.0, 0.01)
    for _ in range(10):
        u = ctl.step((0.3, 0.2, 0.0), o)
    res["controller_10ms"] = [f.get("u_x", "u_y", "u_z"), list(u)]
    f.free()
    return res


def scenario_state(d: Path) -> dict:
    res = {}
    f = Fmu(d / "CranePlant.fmu", "p", linear=False)
    f.init()
    plant_run(f, None, 200)
    st = f.s.getFMUstate()
    a, _ = plant_run(f, None, 150, 200)
    f.s.setFMUstate(st)
    b, _ = plant_run(f, None, 150, 200)
    blob = f.s.serializeFMUstate(st)
    f.s.setFMUstate(f.s.deSerializeFMUstate(blob))
    c, _ = plant_run(f, None, 150, 200)
    f.s.freeFMUstate(st)
    res["plant"] = [a, b, c]
    f.free()
    # sensor: the noise generator must be part of the state
    f = Fmu(d / "UltrasonicSensor.fmu", "s", noise_std=0.01, dropout_prob=0.2, seed=5)
    f.init()
    st = f.s.getFMUstate()
    runs = []
    for _ in range(2):
        f.s.setFMUstate(st)
        seq = []
        for k in range(20):
            f.set(x_t=0.05 + 0.01 * k, y_t=0.1)
            f.step(0.05 * k, 0.05)
            seq.append(f.get(*f.outputs()))
        runs.append(seq)
    res["sensor"] = runs
    f.free()
    # controller: save mid-transfer, restore twice
    f = Fmu(d / "AntiSwayController.fmu", "c")
    f.init()
    f.set(x_n=0.4, y_n=0.3, z_n=0.1)
    for k in range(300):
        f.step(k * 1e-3, 1e-3)
    st = f.s.getFMUstate()
    runs = []
    for _ in range(2):
        f.s.setFMUstate(st)
        seq = []
        for k in range(300, 600):
            f.set(alpha=0.01 * math.sin(k * 1e-3), vx_t=0.05)
            f.step(k * 1e-3, 1e-3)
            seq.append(f.get(*f.outputs()))
        runs.append(seq)
    res["controller"] = runs
    f.free()
    return res


def scenario_independent(d: Path) -> dict:
    """Two plants with different parameters/inputs, interleaved, next to all other FMUs."""
    others = [
        Fmu(d / "UltrasonicSensor.fmu", "u"),
        Fmu(d / "PathPlanner.fmu", "pp"),
        Fmu(d / "AntiSwayController.fmu", "ac"),
    ]
    for o in others:
        o.init()
    p1 = Fmu(d / "CranePlant.fmu", "p1")
    p2 = Fmu(d / "CranePlant.fmu", "p2", L0=0.4, x0=0.3, y0=0.2, linear=False)
    c1 = PlantCore()
    c2 = PlantCore(DEFAULT_PARAMETERS.replace(L0=0.4, x0=0.3, y0=0.2), linear=False)
    # outputs read in initialisation mode: those of the parameters set, not the defaults
    init = [p1.get(*PLANT_OUT) + p2.get(*PLANT_OUT)]
    init.append([getattr(c.outputs(), n) for c in (c1, c2) for n in PLANT_OUT])
    p1.init()
    p2.init()
    a, b = [], []
    for k in range(300):
        p1.set(u_x=1.0, u_y=0.0, u_z=0.0)
        p2.set(u_x=-1.0, u_y=0.7, u_z=0.2)
        for o in others:
            o.step(k * 1e-3, 1e-3)
        p1.step(k * 1e-3, 1e-3)
        p2.step(k * 1e-3, 1e-3)
        c1.step(1e-3, 1.0, 0.0, 0.0)
        c2.step(1e-3, -1.0, 0.7, 0.2)
        a.append(p1.get(*PLANT_OUT) + p2.get(*PLANT_OUT))
        b.append([getattr(c1.outputs(), n) for n in PLANT_OUT])
        b[-1] += [getattr(c2.outputs(), n) for n in PLANT_OUT]
    for f in (*others, p1, p2):
        f.free()
    return {"plants": [a, b], "init": init}


def scenario_bad(d: Path) -> dict:
    res = {}

    def logs_of(name: str) -> list:
        return [m for m in LOG if m[0] == name]

    # NaN input: discard, message names the variable, state unchanged, recovers
    f = Fmu(d / "CranePlant.fmu", "nan")
    f.init()
    f.set(u_x=1.0)
    f.step(0.0, 1e-3)
    before = f.get(*PLANT_OUT)
    f.set(u_x=float("nan"))
    st_nan = f.step(1e-3, 1e-3)
    after = f.get(*PLANT_OUT)
    f.set(u_x=float("inf"))
    st_inf = f.step(1e-3, 1e-3)
    st_h0 = f.step(1e-3, 0.0)
    st_hneg = f.step(1e-3, -1e-3)
    f.set(u_x=1.0)
    st_ok = f.step(1e-3, 1e-3)
    # after a valid step size (checked once per distinct size): NaN size and NaN time
    st_hnan = f.step(2e-3, float("nan"))
    st_tnan = f.step(float("nan"), 1e-3)
    core = PlantCore()
    core.step(1e-3, 1.0, 0.0, 0.0)
    core.step(1e-3, 1.0, 0.0, 0.0)
    res["plant"] = dict(
        statuses=[st_nan, st_inf, st_h0, st_hneg, st_ok, st_hnan, st_tnan],
        before=before,
        after=after,
        final=f.get(*PLANT_OUT),
        ref=[getattr(core.outputs(), n) for n in PLANT_OUT],
        logs=logs_of("nan"),
    )
    f.free()
    # invalid rope length: error logged at initialisation, steps discarded
    f = Fmu(d / "CranePlant.fmu", "L0")
    f.set(L0=-0.5)
    exit_ok = True
    try:
        f.init()
    except fmpy.fmi1.FMICallException:
        exit_ok = False
    res["L0"] = dict(exit_ok=exit_ok, step=f.step(0.0, 1e-3), logs=logs_of("L0"))
    f.free()
    # LQR weights that cannot stabilise: same
    f = Fmu(d / "AntiSwayController.fmu", "Q", **{"Q[1]": 0.0, "Q[3]": 0.0})
    f.init()
    res["Q"] = dict(step=f.step(0.0, 1e-3), logs=logs_of("Q"))
    f.free()
    f = Fmu(d / "AntiSwayController.fmu", "Qneg", **{"Q[2]": -1.0})
    f.init()
    res["Qneg"] = dict(step=f.step(0.0, 1e-3), logs=logs_of("Qneg"))
    f.free()
    # wrong state: a step before initialisation; a parameter set after it
    f = Fmu(d / "CranePlant.fmu", "early")
    res["early"] = dict(step=f.step(0.0, 1e-3))
    f.init()
    f.set(L0=0.3)
    res["early"].update(L=f.get("L")[0], ok=f.step(0.0, 1e-3), logs=logs_of("early"))
    f.free()
    # controller: a communication step that is not a multiple of its period
    f = Fmu(d / "AntiSwayController.fmu", "frac")
    f.init()
    res["frac"] = dict(step=f.step(0.0, 1.5e-3), logs=logs_of("frac"))
    f.free()
    # planner: a NaN range
    f = Fmu(d / "PathPlanner.fmu", "pnan")
    f.init()
    f.set(**{"r[4]": float("nan")})
    res["planner_nan"] = dict(step=f.step(0.0, 0.05), logs=logs_of("pnan"))
    f.free()
    # sensor: an obstacle slot with x_max < x_min
    f = Fmu(d / "UltrasonicSensor.fmu", "slot", obstacle_count=1, **{"obstacle[1]__x_max": -1.0})
    f.init()
    res["slot"] = dict(step=f.step(0.0, 0.05), logs=logs_of("slot"))
    f.free()
    return res


def scenario_steer(d: Path) -> dict:
    """The steered sensor FMU against the core + turret, and its state mid-turn."""
    from crane_cosim.crane_components.uss import FanTurret

    res = {}
    slots = {}
    for k, b in enumerate(BOXES, 1):
        for fld in ("x_min", "x_max", "y_min", "y_max", "height"):
            slots[f"obstacle[{k}]__{fld}"] = getattr(b, fld)
    kw = dict(obstacle_count=2, fan_steering=True, fan_rate=1.5, heading=0.3, **slots)
    f = Fmu(d / "UltrasonicSensor.fmu", "uss", **kw)
    f.set(x_t=0.05, y_t=0.10)
    f.init()
    core = UltrasonicArray(BOXES, Workspace(), SensorConfig(heading=0.3))
    tur = FanTurret(0.3, 1.5)
    ranges = [f"r[{i}]" for i in range(1, 8)]
    a, b = [], []

    def cmd(k: int) -> float:  # swings through +-pi (wrap-around) and back
        return 3.0 if k < 25 else -2.5

    for k in range(50):
        x, y = 0.05 + 0.015 * k, 0.10 + 0.01 * k
        f.set(x_t=x, y_t=y, heading_cmd=cmd(k))
        assert f.step(0.05 * k, 0.05) == 0
        a.append(f.get(*ranges, "fan_heading"))
        h = tur.heading
        b.append([*core.measure(x, y, h).tolist(), h])
        tur.step(cmd(k), 0.05)
        if k == 19:
            st = f.s.getFMUstate()
    res["exact"] = [a, b]
    runs = []
    for _ in range(2):  # restore the state saved mid-turn: the same continuation
        f.s.setFMUstate(st)
        seq = []
        for k in range(20, 50):
            f.set(x_t=0.05 + 0.015 * k, y_t=0.10 + 0.01 * k, heading_cmd=cmd(k))
            f.step(0.05 * k, 0.05)
            seq.append(f.get(*ranges, "fan_heading"))
        runs.append(seq)
    res["state"] = [runs[0], runs[1], a[20:]]
    f.free()
    return res


if __name__ == "__main__":
    scenario, fmu_dir = sys.argv[1], Path(sys.argv[2])
    result = globals()[f"scenario_{scenario}"](fmu_dir)
    print(json.dumps(result))
