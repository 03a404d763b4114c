"""Helpers shared by several test modules (``from tests.helpers import ...``)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
#: The default scenario (the paper's 2-DOF case 2).
SCENARIO = ROOT / "scenarios" / "paper_2dof_case2"
#: The transport figures every crane run reports (summary.json, the benchmarks' rows).
TRANSPORT_FIGURES = (
    "transport_time_s",
    "max_swing_deg",
    "residual_swing_deg",
    "final_error_mm",
    "min_clearance_mm",
    "collisions",
)


def cli(
    *args: str, cwd: Path = ROOT, tmpdir: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """Run ``python -m crane_cosim.app.cli ARGS`` as a user would.

    Parameters
    ----------
    *args : str
        The command line after ``crane-cosim``.
    cwd : Path
        Working folder (default: the repository).
    tmpdir : Path, optional
        ``TMPDIR`` of the run (created).
    timeout : float
        [s].
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
        env["TMPDIR"] = str(tmpdir)
    return subprocess.run(
        [sys.executable, "-m", "crane_cosim.app.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def points(lower: Sequence[float], upper: Sequence[float]) -> st.SearchStrategy[np.ndarray]:
    """Hypothesis: points of the box ``[lower, upper]`` (coordinates drawn one by one) [m]."""
    coords = (st.floats(lo, hi) for lo, hi in zip(lower, upper, strict=True))
    return st.tuples(*coords).map(np.array)


def run_script(
    tmp_path: Path,
    source: str,
    *args: object,
    env: dict[str, str] | None = None,
    timeout: float = 120,
) -> subprocess.CompletedProcess:
    """Run the Python script ``source`` (dedented) in a fresh interpreter, from the repository.

    Parameters
    ----------
    tmp_path : Path
        Folder the script is written to (``driver.py``).
    source : str
        The script.
    *args : object
        Its command line (as strings).
    env : dict, optional
        Its environment (default: this one's).
    timeout : float
        [s].
    """
    script = tmp_path / "driver.py"
    script.write_text(textwrap.dedent(source))
    return subprocess.run(
        [sys.executable, str(script), *(str(a) for a in args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def script_report(proc: subprocess.CompletedProcess) -> object:
    """The JSON a :func:`run_script` script printed last; the script must have exited 0."""
    assert proc.returncode == 0, f"exit code {proc.returncode}\n{proc.stderr[-2000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def cosim_summary(
    run_dir: Path,
    params: dict,
    *,
    timeout_s: float = 240.0,
    settle_after_s: float = 2.0,
    interval: float = 0.05,
    fmu_dir: Path | None = None,
) -> dict:
    """Run one sweep point (:func:`crane_cosim.app.sweep.execute_run`); return its summary.

    Parameters
    ----------
    run_dir : Path
        The run's folder (kept).
    params : dict
        The point's parameters (``variant``, ``stop_time``, dotted FMU parameters).
    timeout_s, settle_after_s, interval : float
        As in :class:`crane_cosim.app.sweep.RunTask` [s].
    fmu_dir : Path, optional
        Folder of the built FMUs (default: the run builds or finds them itself).

    Returns
    -------
    dict
        The run's summary; the run must have ended with status ``ok`` (asserted).
    """
    from crane_cosim.app.sweep import RunPoint, RunTask, execute_run

    kw = {} if fmu_dir is None else {"fmu_dir": str(fmu_dir)}
    task = RunTask(
        point=RunPoint(0, "run", {}, params),
        run_dir=str(run_dir),
        timeout_s=timeout_s,
        settle_after_s=settle_after_s,
        interval=interval,
        keep=True,
        **kw,
    )
    row = execute_run(task)
    assert row["status"] == "ok", row["error"]
    return json.loads((Path(run_dir) / "summary.json").read_text())


def read_results(path: Path) -> tuple[list[str], np.ndarray]:
    """``results.csv`` as its header and a float array (one row per output time)."""
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        head = next(rows)
        data = np.array([[float(x) for x in r] for r in rows])
    return head, data


def run_with_and_without_swap(
    tmp_path: Path, common: list[str], swap: list[str], timeout: float
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``crane-cosim`` run twice in parallel, as given and with ``swap`` added.

    Both runs must complete without arriving (exit 3, ``ended: completed``) and
    write the same columns and number of rows (asserted).

    Returns
    -------
    head, plain, swapped
        The common header and the two result arrays.
    """
    exe = str(Path(sys.executable).with_name("crane-cosim"))
    procs = [
        subprocess.Popen(
            [exe, *common, "--out", str(tmp_path / out), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
        )
        for out, extra in (("plain", []), ("swapped", swap))
    ]
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=timeout)
        assert proc.returncode == 3, stdout + stderr  # completed, not arrived
        assert "ended: completed" in stdout, stdout
    head, plain = read_results(tmp_path / "plain" / "results.csv")
    head2, swapped = read_results(tmp_path / "swapped" / "results.csv")
    assert head == head2 and plain.shape == swapped.shape
    return head, plain, swapped


def variable_table(md: object) -> dict[str, tuple]:
    """Name -> (value reference, type, causality, variability, initial, unit, start)
    of an FMPy ``ModelDescription`` (start as a string, None without one)."""
    return {
        v.name: (
            v.valueReference,
            v.type,
            v.causality,
            v.variability,
            v.initial,
            v.unit,
            None if v.start is None else str(v.start),
        )
        for v in md.modelVariables
    }


def built_native(fmu: Path) -> tuple[Path, object, str]:
    """A built native FMU as ``(fmu, FMPy model description, extracted dir)``."""
    from fmpy import extract, read_model_description

    return fmu, read_model_description(str(fmu)), extract(str(fmu))


class NativeInstance:
    """One FMPy instance of a native FMU in initialisation mode, with a capturing logger.

    Parameters
    ----------
    built : tuple
        ``(fmu, model description, extracted dir)`` (:func:`built_native`).
    name : str
        Instance name.
    **params
        Start values set before :meth:`init` (by the variable's declared type).
    """

    def __init__(self, built: tuple, name: str, **params: float | bool | int) -> None:
        import fmpy
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        _, md, d = built
        self.log: list[tuple[int, str, str]] = []
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        self.cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.s = FMU2Slave(
            guid=md.guid,
            unzipDirectory=d,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.s.instantiate(callbacks=self.cb, loggingOn=False)
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        setters = {"Boolean": self.s.setBoolean, "Integer": self.s.setInteger}
        for k, v in params.items():
            setters.get(types[k], self.s.setReal)([self.vr[k]], [v])

    def _logger(self, env, name, status, category, message) -> None:
        self.log.append((int(status), (category or b"").decode(), message.decode()))

    @staticmethod
    def call(fn: Callable, *args: object) -> int:
        """``fn(*args)``; the FMI status it raised (0: OK)."""
        from fmpy.fmi1 import FMICallException

        try:
            fn(*args)
        except FMICallException as e:
            return int(e.status)
        return 0

    def init(self) -> int:
        return self.call(self.s.exitInitializationMode)

    def step(self, t: float, h: float) -> int:
        return self.call(self.s.doStep, t, h)

    def free(self) -> None:
        self.s.terminate()
        self.s.freeInstance()
