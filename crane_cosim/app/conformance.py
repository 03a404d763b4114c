"""Conformance kits: run one replacement FMU alone against a reference trajectory.

``crane-cosim conformance BLOCK FMU`` first checks the FMU against the block's
contract (:mod:`crane_cosim.master.contracts`), then drives it through FMI (FMPy) with every
parameter it has set to the contract's start value, and compares its outputs with
a reference computed in Python, step by step, with the tolerances of
:data:`TOLERANCES`:

* **CranePlant**: a step case and a sine case of the three servo voltages
  (4 s each at the contract step 1 ms) against the reference plant core
  :class:`crane_cosim.crane_components.plant.CranePlant`; all twelve outputs compared.
* **AntiSwayController**: a swing probe (20 ms at rest on the target with
  ``alpha = beta = +0.02 rad``: the voltages that answer a swing) and a closed
  loop on the reference plant core (Jacobi exchange every 1 ms, 8 s, a move of
  0.40 m in X, 0.30 m in Y and a 0.08 m lift); the reference is our controller
  adapter run in-process. The plant's trolley position, swing angles, rope
  length and the controller's voltages are compared.
* **UltrasonicSensor**: the seven ranges at 48 trolley positions over the
  paper's two boxes and a third one, against the cone first-echo ray cast of
  :class:`crane_cosim.crane_components.uss.UltrasonicArray` (no noise).
* **PathPlanner**: a known map (``known_map`` true, the paper's boxes) with an
  ideal trolley that puts the load on every next position NP at once; the
  route (the NP after each planner step) against the route of our planner
  adapter run in-process, and the final status (1 reached) must agree.

The worst deviation of each compared signal is printed with the time (or
position) where it occurs; a failing signal whose values are close to the
reference's negated is named as a flipped sign. Exit code 0 pass, 1 fail.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crane_cosim.master.contracts import check_fmu, load_contract
from crane_cosim.master.errors import ConfigError

__all__ = ["BLOCKS", "KIT_NEEDS", "TOLERANCES", "Check", "ConformanceReport", "run_conformance"]

#: Signal -> (tolerance on |candidate - reference|, unit); per block.
TOLERANCES: dict[str, dict[str, tuple[float, str]]] = {
    "CranePlant": {
        **dict.fromkeys(("x_t", "y_t", "L", "x_load", "y_load", "z_load"), (1e-4, "m")),
        **dict.fromkeys(("vx_t", "vy_t"), (1e-4, "m/s")),
        **dict.fromkeys(("alpha", "beta"), (1e-4, "rad")),
        **dict.fromkeys(("dalpha", "dbeta"), (1e-3, "rad/s")),
    },
    "AntiSwayController": {
        **dict.fromkeys(("x_t", "y_t", "L"), (1e-3, "m")),
        **dict.fromkeys(("alpha", "beta"), (1e-3, "rad")),
        **dict.fromkeys(("u_x", "u_y", "u_z"), (0.05, "V")),
    },
    "UltrasonicSensor": {f"r[{k}]": (5e-3, "m") for k in range(1, 8)},
    "PathPlanner": {"route": (0.01, "m"), "status": (0.0, "-")},
}
BLOCKS = tuple(TOLERANCES)
#: Optional variables a kit cannot do without (the planner kit plans on a known map).
KIT_NEEDS: dict[str, tuple[str, ...]] = {"PathPlanner": ("known_map",)}
_SWING = ("alpha", "beta", "dalpha", "dbeta")


@dataclass
class Check:
    """One compared signal: the worst deviation and where it occurs."""

    case: str
    signal: str
    worst: float
    at: str
    tolerance: float
    unit: str
    note: str = ""

    @property
    def passed(self) -> bool:
        """True when the worst deviation is within the tolerance."""
        return self.worst <= self.tolerance

    def line(self) -> str:
        """One line: verdict, case, signal, worst deviation, where, tolerance."""
        verdict = "ok  " if self.passed else "FAIL"
        note = f"; {self.note}" if self.note else ""
        return (
            f"{verdict} {self.case}: {self.signal}: worst |deviation| {self.worst:.3g} "
            f"{self.unit} at {self.at} (tolerance {self.tolerance:g} {self.unit}){note}"
        )


@dataclass
class ConformanceReport:
    """Outcome of :func:`run_conformance`."""

    block: str
    fmu: Path
    checks: list[Check] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """True when the FMU meets the contract and every check passes."""
        return not self.problems and bool(self.checks) and all(c.passed for c in self.checks)

    def lines(self) -> list[str]:
        """Every check, the problems, and a last verdict line naming what differs."""
        out = [*self.problems, *(c.line() for c in self.checks)]
        failed = sorted({c.signal for c in self.checks if not c.passed})
        if self.passed:
            worst = max(self.checks, key=lambda c: c.worst / (c.tolerance or 1.0))
            out.append(
                f"PASS {self.block} {self.fmu.name}: {len(self.checks)} checks; largest "
                f"deviation relative to its tolerance: {worst.case} {worst.signal} "
                f"{worst.worst:.3g} {worst.unit}"
            )
        else:
            what = ", ".join(failed) if failed else "the contract"
            out.append(f"FAIL {self.block} {self.fmu.name}: differs in {what}")
        return out


# --------------------------------------------------------------------------- drivers
class _Driver:
    """Set, step and get a block by variable name (an FMU, or an adapter in-process)."""

    names: dict[str, tuple[str, int]]  # name -> (kind, value reference)

    def has(self, name: str) -> bool:
        return name in self.names

    def set(self, values: Mapping[str, Any]) -> None:
        for name, value in values.items():
            if name in self.names:
                kind, vr = self.names[name]
                self._set(kind, vr, value)

    def get(self, names: Sequence[str]) -> dict[str, float]:
        return {n: float(self._get(*self.names[n])) for n in names}

    def _set(self, kind: str, vr: int, value: Any) -> None:
        raise NotImplementedError

    def _get(self, kind: str, vr: int) -> Any:
        raise NotImplementedError


class _FmuDriver(_Driver):
    def __init__(self, fmu: Path, parameters: Mapping[str, Any]) -> None:
        from crane_cosim.master.engine.fmpy_slave3 import open_fmu_slave

        self.slave = open_fmu_slave(fmu, "candidate")  # FMI 2.0 or 3.0
        self.names = {n: (v.kind, v.reference) for n, v in self.slave.variables.items()}
        self.slave.setup(0.0, None)
        self.set(parameters)
        self.slave.enter_initialization()
        self.slave.exit_initialization()

    def get(self, names: Sequence[str]) -> dict[str, float]:
        by_kind: dict[str, list[str]] = {}
        for n in names:
            by_kind.setdefault(self.names[n][0], []).append(n)
        out: dict[str, float] = {}
        for kind, group in by_kind.items():  # one fmi2Get* call per type
            values = self.slave.get_values(kind, [self.names[n][1] for n in group])
            out.update(zip(group, map(float, values), strict=True))
        return {n: out[n] for n in names}

    def _set(self, kind: str, vr: int, value: Any) -> None:
        self.slave.set_values(kind, [vr], [value])

    def _get(self, kind: str, vr: int) -> Any:
        return self.slave.get_values(kind, [vr])[0]

    def step(self, t: float, h: float) -> None:
        self.slave.do_step(t, h)

    def close(self) -> None:
        try:
            self.slave.terminate()
        finally:
            self.slave.free()


class _AdapterDriver(_Driver):
    """Our pythonfmu adapter class run in-process (the reference of a block)."""

    def __init__(self, block: str, parameters: Mapping[str, Any]) -> None:
        import importlib

        from crane_cosim.fmus.build import ADAPTERS

        cls = getattr(importlib.import_module(f"fmus.{ADAPTERS[block]}"), block)
        self.slave = cls(instance_name="reference")
        self.names = {v.name: (v.type, v.vr) for v in cls.VARIABLES}
        self.slave.setup_experiment(0.0, None, None)
        self.set(parameters)
        self.slave.enter_initialization_mode()
        self.slave.exit_initialization_mode()

    def _set(self, kind: str, vr: int, value: Any) -> None:
        getattr(self.slave, f"set_{kind.lower()}")([vr], [value])

    def _get(self, kind: str, vr: int) -> Any:
        return getattr(self.slave, f"get_{kind.lower()}")([vr])[0]

    def step(self, t: float, h: float) -> None:
        if self.slave.do_step(t, h) is False:
            raise RuntimeError(f"reference {type(self.slave).__name__} refused a step at t={t}")

    def close(self) -> None:
        pass


def _defaults(contract: Mapping[str, Any]) -> dict[str, Any]:
    return {
        v["name"]: v["start"]
        for v in contract["variables"]
        if v["causality"] == "parameter" and v["start"] is not None
    }


def _box_parameters(boxes: Sequence[Any]) -> dict[str, Any]:
    p: dict[str, Any] = {"obstacle_count": len(boxes)}
    for k, b in enumerate(boxes, start=1):
        for f in ("x_min", "x_max", "y_min", "y_max", "height"):
            p[f"obstacle[{k}].{f}"] = getattr(b, f)
    return p


# --------------------------------------------------------------------------- comparing
def _compare(
    block: str,
    case: str,
    got: Mapping[str, np.ndarray],
    ref: Mapping[str, np.ndarray],
    where: Sequence[str],
) -> list[Check]:
    out = []
    for name, (tol, unit) in TOLERANCES[block].items():
        if name not in ref:
            continue
        a, b = np.asarray(got[name], float), np.asarray(ref[name], float)
        dev = np.abs(a - b)
        dev = np.where(np.isfinite(dev), dev, np.inf)
        k = int(np.argmax(dev))
        note = ""
        if dev[k] > tol:
            flipped = float(np.max(np.abs(a + b)))
            if flipped <= max(tol, 0.05 * float(np.max(np.abs(b)))) and np.max(np.abs(b)) > tol:
                note = f"sign flipped: the candidate's {name} is close to minus the reference's"
            else:
                note = f"candidate {a[k]:.6g}, reference {b[k]:.6g}"
        out.append(Check(case, name, float(dev[k]), where[k], tol, unit, note))
    return out


# --------------------------------------------------------------------------- kits
def _plant_inputs(case: str, t: float) -> tuple[float, float, float]:
    if case == "step":
        return (1.0 if t >= 0.5 else 0.0, -1.0 if t >= 1.0 else 0.0, 0.5 if 2.0 <= t < 3.0 else 0.0)
    w = 2.0 * math.pi
    return (
        0.5 * math.sin(w * 0.4 * t),
        0.4 * math.sin(w * 0.7 * t),
        0.3 * (1.0 - math.cos(w * 0.3 * t)),
    )


def _kit_plant(fmu: Path, contract: Mapping[str, Any]) -> list[Check]:
    from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
    from crane_cosim.crane_components.plant import CranePlant as PlantCore

    names = list(TOLERANCES["CranePlant"])
    h, n = 1e-3, 4000
    checks: list[Check] = []
    for case in ("step", "sine"):
        dut = _FmuDriver(fmu, _defaults(contract))
        core = PlantCore(DEFAULT_PARAMETERS, linear=True, max_substep=1e-3)
        got = {k: np.empty(n) for k in names}
        ref = {k: np.empty(n) for k in names}
        try:
            for i in range(n):
                t = i * h
                u = _plant_inputs(case, t)
                dut.set(dict(zip(("u_x", "u_y", "u_z"), u, strict=True)))
                dut.step(t, h)
                core.step(h, *u)
                o = core.outputs()
                for k, v in dut.get(names).items():
                    got[k][i] = v
                    ref[k][i] = getattr(o, k)
        finally:
            dut.close()
        where = [f"t={(i + 1) * h:.3f} s" for i in range(n)]
        checks += _compare("CranePlant", f"{case} response", got, ref, where)
    return checks


_PLANT_TO_CONTROLLER = tuple("x_t y_t vx_t vy_t alpha beta dalpha dbeta L z_load".split())


def _closed_loop(ctrl: Any, target: Sequence[float], h: float, n: int) -> dict[str, np.ndarray]:
    """Jacobi closed loop of a controller driver on the reference plant core."""
    from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
    from crane_cosim.crane_components.plant import CranePlant as PlantCore

    plant = PlantCore(DEFAULT_PARAMETERS, linear=True, max_substep=1e-3)
    keys = list(TOLERANCES["AntiSwayController"])
    rec = {k: np.empty(n) for k in keys}
    ctrl.set(dict(zip(("x_n", "y_n", "z_n"), target, strict=True)))
    u = ctrl.get(["u_x", "u_y", "u_z"])
    for i in range(n):
        o = plant.outputs()
        ctrl.set({k: getattr(o, k) for k in _PLANT_TO_CONTROLLER})
        ctrl.step(i * h, h)
        plant.step(h, u["u_x"], u["u_y"], u["u_z"])
        u = ctrl.get(["u_x", "u_y", "u_z"])
        o = plant.outputs()
        for k in keys:
            rec[k][i] = u[k] if k in u else getattr(o, k)
    return rec


def _swing_probe(ctrl: Any, h: float, n: int) -> dict[str, np.ndarray]:
    """Voltages of a controller at rest on its target while the load swings +0.02 rad."""
    from crane_cosim.crane_components.params import DEFAULT_PARAMETERS

    from .scenario import PAPER_START

    x, y, z = PAPER_START
    ctrl.set({"x_n": x, "y_n": y, "z_n": z, "x_t": x, "y_t": y, "z_load": z})
    ctrl.set({"L": DEFAULT_PARAMETERS.L0, "alpha": 0.02, "beta": 0.02})
    rec = {k: np.empty(n) for k in ("u_x", "u_y")}
    for i in range(n):
        ctrl.step(i * h, h)
        for k, v in ctrl.get(["u_x", "u_y"]).items():
            rec[k][i] = v
    return rec


def _kit_controller(fmu: Path, contract: Mapping[str, Any]) -> list[Check]:
    from .scenario import PAPER_START

    target = (PAPER_START[0] + 0.40, PAPER_START[1] + 0.30, PAPER_START[2] + 0.08)
    h, n, n_probe = 1e-3, 8000, 20
    params = _defaults(contract)
    ref = _closed_loop(_AdapterDriver("AntiSwayController", params), target, h, n)
    ref_probe = _swing_probe(_AdapterDriver("AntiSwayController", params), h, n_probe)
    dut = _FmuDriver(fmu, params)
    try:
        got = _closed_loop(dut, target, h, n)
    finally:
        dut.close()
    dut = _FmuDriver(fmu, params)
    try:
        got_probe = _swing_probe(dut, h, n_probe)
    finally:
        dut.close()
    where = [f"t={(i + 1) * h:.3f} s" for i in range(n)]
    block = "AntiSwayController"
    return [
        *_compare(
            block, "swing probe (at rest, alpha = beta = +0.02 rad)", got_probe, ref_probe, where
        ),
        *_compare(block, "closed loop on the reference plant", got, ref, where),
    ]


def _sensor_boxes() -> tuple[Any, ...]:
    from crane_cosim.crane_components.geometry import Box

    from .scenario import PAPER_LAYOUT

    return (*PAPER_LAYOUT, Box(0.20, 0.32, 0.45, 0.60, 0.10))


def _kit_sensor(fmu: Path, contract: Mapping[str, Any]) -> list[Check]:
    from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
    from crane_cosim.crane_components.uss import UltrasonicArray
    from crane_cosim.fmus._sensing import obstacles, sensor_config, workspace

    params = {**_defaults(contract), **_box_parameters(_sensor_boxes())}
    truth = UltrasonicArray(
        obstacles(params), workspace(params), sensor_config(params), DEFAULT_PARAMETERS
    )
    names = list(TOLERANCES["UltrasonicSensor"])
    points = [(x, y) for x in np.linspace(0.05, 1.10, 8) for y in np.linspace(0.05, 0.70, 6)]
    got = {k: np.empty(len(points)) for k in names}
    ref = {k: np.empty(len(points)) for k in names}
    dut = _FmuDriver(fmu, params)
    h = 0.05
    try:
        for i, (x, y) in enumerate(points):
            dut.set({"x_t": x, "y_t": y})
            dut.step(i * h, h)
            r = truth.measure(x, y)
            for j, k in enumerate(names):
                got[k][i] = dut.get([k])[k]
                ref[k][i] = r[j]
    finally:
        dut.close()
    where = [f"trolley ({x:.3f}, {y:.3f}) m" for x, y in points]
    return _compare("UltrasonicSensor", "ranges on known boxes", got, ref, where)


def _route(planner: Any, h: float, max_steps: int) -> tuple[np.ndarray, int]:
    """NP after each step with an ideal trolley (the load put on NP at once)."""
    from .scenario import PAPER_START

    pos = np.array(PAPER_START, float)
    route, status = [], 0
    for i in range(max_steps):
        planner.set(
            {"x_t": pos[0], "y_t": pos[1], "vx_t": 0.0, "vy_t": 0.0}
            | {"x_load": pos[0], "y_load": pos[1], "z_load": pos[2]}
        )
        planner.step(i * h, h)
        out = planner.get(["x_n", "y_n", "z_n", "status"])
        pos = np.array([out["x_n"], out["y_n"], out["z_n"]])
        route.append(pos)
        status = int(out["status"])
        if status != 0:
            break
    return np.array(route), status


def _distance_to_polyline(p: np.ndarray, line: np.ndarray) -> float:
    if len(line) == 1:
        return float(np.linalg.norm(p - line[0]))
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(
        np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1
    )
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def _kit_planner(fmu: Path, contract: Mapping[str, Any]) -> list[Check]:
    from .scenario import PAPER_LAYOUT, PAPER_START

    params = {**_defaults(contract), **_box_parameters(PAPER_LAYOUT), "known_map": True}
    h, max_steps = 0.05, 400
    ref_route, ref_status = _route(_AdapterDriver("PathPlanner", params), h, max_steps)
    dut = _FmuDriver(fmu, params)
    try:
        got_route, got_status = _route(dut, h, max_steps)
    finally:
        dut.close()
    ref_line = np.vstack([PAPER_START, ref_route])
    dev = [_distance_to_polyline(p, ref_line) for p in got_route]
    end = float(np.linalg.norm(got_route[-1] - ref_route[-1]))
    k = int(np.argmax(dev)) if dev else 0
    worst, at = (end, "the last NP") if end >= max(dev, default=0.0) else (dev[k], f"NP {k + 1}")
    tol, unit = TOLERANCES["PathPlanner"]["route"]
    note = (
        f"{len(got_route)} NPs, the reference {len(ref_route)}; last NP "
        f"({', '.join(f'{v:.3f}' for v in got_route[-1])}) m"
    )
    status_check = Check(
        "known map, ideal trolley",
        "status",
        float(got_status != ref_status),
        "the end",
        0.0,
        "-",
        f"final status {got_status}, the reference {ref_status} (1 reached)",
    )
    return [Check("known map, ideal trolley", "route", worst, at, tol, unit, note), status_check]


_KITS: dict[str, Callable[[Path, Mapping[str, Any]], list[Check]]] = {
    "CranePlant": _kit_plant,
    "AntiSwayController": _kit_controller,
    "UltrasonicSensor": _kit_sensor,
    "PathPlanner": _kit_planner,
}


def run_conformance(block: str, fmu: Path) -> ConformanceReport:
    """Run the conformance kit of ``block`` on ``fmu``.

    Parameters
    ----------
    block : str
        One of :data:`BLOCKS`.
    fmu : Path
        The candidate FMU.

    Raises
    ------
    ConfigError
        Unknown block or no such file.
    """
    if block not in _KITS:
        raise ConfigError(f"conformance {block}: no such block (known: {', '.join(BLOCKS)})")
    fmu = Path(fmu)
    if not fmu.is_file():
        raise ConfigError(f"conformance {block} {fmu}: no such file")
    from crane_cosim.fmus.contracts import CONTRACT_DIR

    contract = load_contract(block, CONTRACT_DIR)
    report = ConformanceReport(block, fmu)
    devs = check_fmu(fmu, contract)
    report.problems = [d.line(f"{fmu} against {block}") for d in devs if d.refused]
    absent = {d.variable for d in devs if not d.refused and "missing" in d.text}
    report.problems += [
        f"{fmu}: the {block} kit needs the optional variable {n!r}"
        for n in KIT_NEEDS.get(block, ())
        if n in absent
    ]
    if report.problems:
        return report
    from crane_cosim.master.errors import MasterError

    try:
        report.checks = _KITS[block](fmu, contract)
    except MasterError as exc:  # the candidate failed an FMI call
        report.problems.append(f"{fmu}: the kit could not run the FMU: {exc}")
    return report
