"""Run CranePlantNative.fmu in another master and compare with the Python plant core.

Usage::

    python -m native.run_tools {fmpy,libcosim,ecos} FMU {linear,nonlinear}

Constant inputs ``u_x = 1 V``, ``u_y = -0.5 V``, ``u_z = 0.3 V`` for 1000 steps of
1 ms; prints one JSON object ``{"tool", "scenario", "outputs", "reference",
"max_abs_diff"}`` where ``reference`` is ``crane_cosim.crane_components.plant.CranePlant`` run
in the same process. Meant to be started in a fresh subprocess per tool (the
Ecos run re-executes itself with the ``tbb`` wheel's library folder on
``LD_LIBRARY_PATH``, which must be set before the process starts).
"""

from __future__ import annotations

import json
import os
import stat
import sys
from pathlib import Path

from crane_cosim.crane_components.plant import CranePlant

__all__ = ["INPUTS", "N_STEPS", "OUTPUTS", "STEP", "main"]

OUTPUTS = (
    "x_t",
    "y_t",
    "vx_t",
    "vy_t",
    "alpha",
    "beta",
    "dalpha",
    "dbeta",
    "L",
    "x_load",
    "y_load",
    "z_load",
)
INPUTS = {"u_x": 1.0, "u_y": -0.5, "u_z": 0.3}
STEP = 1e-3
N_STEPS = 1000


def _reference(linear: bool) -> dict[str, float]:
    p = CranePlant(linear=linear)
    for _ in range(N_STEPS):
        p.step(STEP, INPUTS["u_x"], INPUTS["u_y"], INPUTS["u_z"])
    o = p.outputs()
    return {n: getattr(o, n) for n in OUTPUTS}


def _vrs(fmu: str) -> dict[str, int]:
    from fmpy import read_model_description

    return {v.name: v.valueReference for v in read_model_description(fmu).modelVariables}


def _fmpy(fmu: str, linear: bool) -> dict[str, float]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(fmu),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setBoolean([vr["linear"]], [linear])
    s.exitInitializationMode()
    s.setReal([vr[n] for n in INPUTS], list(INPUTS.values()))
    for k in range(N_STEPS):
        s.doStep(k * STEP, STEP)
    out = dict(zip(OUTPUTS, s.getReal([vr[n] for n in OUTPUTS]), strict=True))
    s.terminate()
    s.freeInstance()
    return out


def _libcosim(fmu: str, linear: bool) -> dict[str, float]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    vr = _vrs(fmu)
    ex = CosimExecution.from_step_size(step_size=round(STEP * 1e9))
    idx = ex.add_local_slave(
        CosimLocalSlave(fmu_path=str(Path(fmu).resolve()), instance_name="plant")
    )
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    ex.boolean_initial_value(idx, vr["linear"], linear)
    for n, v in INPUTS.items():
        ex.real_initial_value(idx, vr[n], v)
    ex.step(step_count=N_STEPS)
    vals = obs.last_real_values(idx, [vr[n] for n in OUTPUTS])
    return dict(zip(OUTPUTS, (float(v) for v in vals), strict=True))


def _ecos(fmu: str, linear: bool) -> dict[str, float]:
    import ecospy
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.EcosSimulationStructure import EcosSimulationStructure

    for helper in ("ecos", "proxyfmu"):  # shipped without their run bit
        p = Path(ecospy.__file__).parent / "binaries" / helper
        if p.is_file() and not os.access(p, os.X_OK):
            p.chmod(p.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    ss = EcosSimulationStructure()
    ss.add_model("plant", str(Path(fmu).resolve()))
    ss.add_parameter_set("init", {"plant::linear": linear})
    sim = EcosSimulation(structure=ss, step_size=STEP)
    sim.init(parameter_set="init")
    for n, v in INPUTS.items():
        sim.set_real(f"plant::{n}", v)
    sim.step(N_STEPS)
    out = {n: float(sim.get_real(f"plant::{n}")) for n in OUTPUTS}
    sim.terminate()
    return out


def main(argv: list[str] | None = None) -> int:
    """Run one tool on one scenario and print the JSON result."""
    tool, fmu, scenario = (sys.argv[1:] if argv is None else argv)[:3]
    linear = scenario == "linear"
    if tool == "ecos":
        lib = str(Path(sys.prefix) / "lib")
        if lib not in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep):
            env = dict(os.environ)
            env["LD_LIBRARY_PATH"] = os.pathsep.join(
                filter(None, [lib, os.environ.get("LD_LIBRARY_PATH", "")])
            )
            root = str(Path(__file__).resolve().parents[1])  # the checkout, for -m
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH", "")]))
            argv2 = [sys.executable, "-m", "native.run_tools", tool, fmu, scenario]
            os.execve(sys.executable, argv2, env)
    run = {"fmpy": _fmpy, "libcosim": _libcosim, "ecos": _ecos}[tool]
    out = run(fmu, linear)
    ref = _reference(linear)
    diff = max(abs(out[n] - ref[n]) for n in OUTPUTS)
    print(
        json.dumps(
            {
                "tool": tool,
                "scenario": scenario,
                "outputs": out,
                "reference": ref,
                "max_abs_diff": diff,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
