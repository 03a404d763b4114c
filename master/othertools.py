"""Drivers that run one SSP system in one master each, every run in its own subprocess.

pythonfmu FMUs run inside the host's Python interpreter and their scripts are
imported under fixed module names, so two masters that load the same FMUs in
one process collide (see ``docs/crosscheck.md``). Every run therefore gets a
fresh interpreter: :func:`run_tool` writes a small JSON job, starts
``python -m crane_cosim.master.othertools JOB`` and waits for it; the child writes the
trajectories (CSV) and a ``<tool>.json`` with the run's metadata.

Tools
-----
``ours``
    Our engine (:class:`crane_cosim.master.engine.Execution`), Jacobi as in the SSD.
``ours-early``
    Our engine with the multi-rate publication rule of Ecos 0.7.2 emulated:
    a component slower than the base step publishes the outputs of its step
    right after that step, at ``t_n + base``, not at the end of the step
    ``t_n + k * base`` (the engine's ``"jacobi-early"`` algorithm,
    :class:`crane_cosim.master.engine.algorithms.EarlyPublication`). Only used as the
    like-for-like reference of Ecos on multi-rate systems.
``libcosim``
    OSP libcosim through libcosimpy: ``CosimExecution.from_ssp_file`` (applies
    the SSP parameter bindings), a last-value observer read after every
    recording interval.
``ecos``
    Ecos through ecospy: ``EcosSimulation(ssp_path=..., step_size=base)``,
    ``init(parameter_set="default")``; the process is pinned to one CPU and
    ``libtbb.so.12`` (from the ``tbb`` wheel) is put on ``LD_LIBRARY_PATH``
    before the child starts.

Every tool records the same signals on the same grid: every ``interval_ticks``
base ticks, each row stamped with the time *after* the step, computed with our
integer clock (``crane_cosim.master.engine.schedule.Clock``) so that the time columns are
identical floats in every file. libcosim has no row at the start time (its C
API initialises inside the first step).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import crane_cosim

from .errors import ConfigError, MasterError

__all__ = [
    "TOOLS",
    "ToolRun",
    "main",
    "run_tool",
    "tool_environment",
    "tool_missing",
]

#: Tools :func:`run_tool` can drive.
TOOLS = ("ours", "ours-early", "libcosim", "ecos")
#: Python package each tool needs (None: part of crane-cosim).
_PACKAGES = {"ours": None, "ours-early": None, "libcosim": "libcosimpy", "ecos": "ecospy"}
#: Default time limit of one run [s].
DEFAULT_TIMEOUT = 1800.0


@dataclass
class ToolRun:
    """What one tool produced.

    Attributes
    ----------
    tool : str
    csv : Path
        Trajectories: ``time`` then one column per signal.
    ok : bool
        The run reached the stop time.
    error : str
        One-line reason if not ``ok``.
    wall_time : float
        Wall time of the subprocess [s].
    meta : dict
        What the child reported (version, step factors seen, time drift ...).
    """

    tool: str
    csv: Path
    ok: bool
    error: str = ""
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- parent side


def tool_missing(tool: str) -> str | None:
    """Why ``tool`` cannot run here (None if it can).

    Parameters
    ----------
    tool : str
        One of :data:`TOOLS`.
    """
    if tool not in TOOLS:
        return f"unknown tool {tool!r} (known: {', '.join(TOOLS)})"
    pkg = _PACKAGES[tool]
    if pkg is not None and importlib.util.find_spec(pkg) is None:
        return f"{tool}: Python package {pkg!r} not installed (pip install crane-cosim[crosscheck])"
    if tool == "ecos" and _tbb_dir() is None:
        return "ecos: libtbb.so.12 not found (pip install tbb)"
    return None


def _tbb_dir() -> Path | None:
    """Folder holding ``libtbb.so.12`` of the ``tbb`` wheel (the environment's ``lib``)."""
    candidates = [Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"]
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        try:
            dist = distribution("tbb")
            for f in dist.files or ():
                if f.name.startswith("libtbb.so.12"):
                    candidates.insert(0, Path(str(dist.locate_file(f))).resolve().parent)
                    break
        except PackageNotFoundError:
            pass
    except ImportError:  # pragma: no cover - Python without importlib.metadata
        pass
    for d in candidates:
        if (d / "libtbb.so.12").exists():
            return d
    return None


def tool_environment(tool: str, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of the subprocess of ``tool``.

    For ``ecos``, the folder of ``libtbb.so.12`` goes in front of
    ``LD_LIBRARY_PATH``: the dynamic loader reads that variable only when the
    process starts, so it cannot be set from inside the child.
    """
    env = dict(os.environ if base is None else base)
    root = str(Path(crane_cosim.__file__).resolve().parents[1])  # holds crane_cosim
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    if tool == "ecos":
        d = _tbb_dir()
        if d is not None:
            old = env.get("LD_LIBRARY_PATH", "")
            env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(d), old) if p)
    return env


def run_tool(
    tool: str,
    ssp: Path,
    out_csv: Path,
    signals: Sequence[str],
    *,
    interval_ticks: int,
    kinds: Mapping[str, str] | None = None,
    timeout: float = DEFAULT_TIMEOUT,
) -> ToolRun:
    """Run the packed system ``ssp`` in ``tool`` (in a subprocess) and record ``signals``.

    Parameters
    ----------
    tool : str
        One of :data:`TOOLS`.
    ssp : Path
        A self-contained ``.ssp`` (as written by :func:`crane_cosim.master.ssp.write_ssp`),
        whose stop time is the end of the run.
    out_csv : Path
        Where the trajectories go; ``<out_csv stem>.json`` gets the metadata.
    signals : sequence of str
        ``"instance.variable"`` outputs to record.
    interval_ticks : int
        Recording interval in base ticks (a multiple of every component's
        step, so that every tool sees every component at a communication point).
    kinds : mapping, optional
        ``{signal: "real" | "integer" | "boolean"}``; default real.
    timeout : float
        Time limit of the subprocess [s].

    Returns
    -------
    ToolRun
        ``ok`` False (with ``error``) if the tool failed; never raises for a
        failure inside the tool.
    """
    missing = tool_missing(tool)
    if missing:
        raise ConfigError(missing)
    if int(interval_ticks) != interval_ticks or interval_ticks < 1:
        raise ConfigError(f"interval_ticks = {interval_ticks!r} must be a whole number >= 1")
    out_csv = Path(out_csv)
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    meta_path = out_csv.with_suffix(".json")
    job = {
        "tool": tool,
        "ssp": str(Path(ssp).resolve()),
        "csv": str(out_csv.resolve()),
        "meta": str(meta_path.resolve()),
        "signals": list(signals),
        "kinds": {s: (kinds or {}).get(s, "real") for s in signals},
        "interval_ticks": int(interval_ticks),
    }
    job_path = out_csv.with_suffix(".job.json")
    job_path.write_text(json.dumps(job, indent=1))
    if meta_path.exists():
        meta_path.unlink()
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "crane_cosim.master.othertools", str(job_path)],
            env=tool_environment(tool),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return ToolRun(tool, out_csv, False, f"{tool}: no result within {timeout:g} s")
    finally:
        job_path.unlink(missing_ok=True)
    wall = time.perf_counter() - t0
    meta: dict[str, Any] = {}
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
    if proc.returncode != 0 or not meta.get("ok"):
        why = meta.get("error") or _last_line(proc.stderr) or f"exit code {proc.returncode}"
        return ToolRun(tool, out_csv, False, f"{tool}: {why}", wall, meta)
    return ToolRun(tool, out_csv, True, "", wall, meta)


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    return lines[-1] if lines else ""


# --------------------------------------------------------------------------- child side


class _Rows:
    """Writes ``time,<signals>`` rows (floats in shortest round-trip form)."""

    def __init__(self, path: Path, signals: Sequence[str]) -> None:
        self._file = open(path, "w", newline="", encoding="utf-8")
        csv.writer(self._file).writerow(["time", *signals])
        self.rows = 0

    def write(self, t: float, values: Sequence[float | int]) -> None:
        self._file.write(repr(float(t)) + "," + ",".join(map(repr, values)) + "\n")
        self.rows += 1

    def close(self) -> None:
        self._file.close()


def _load(ssp: str) -> Any:
    from .ssp import open_system

    return open_system(ssp)


def _drive_ours(job: dict[str, Any], early: bool) -> dict[str, Any]:
    from .engine import Execution, ExecutionConfig
    from .engine.fmpy_slave3 import open_fmu_slave
    from .observers import CsvObserver

    with _load(job["ssp"]) as loaded:
        spec = loaded.spec

        def factory(c: Any) -> Any:
            return open_fmu_slave(c.fmu, c.name)

        obs = CsvObserver(
            job["csv"], job["signals"], decimation=job["interval_ticks"], flush_every=1000
        )
        config = ExecutionConfig.from_spec(spec, algorithm="jacobi-early" if early else None)
        with Execution.from_spec(spec, config, observers=[obs], slave_factory=factory) as ex:
            result = ex.run()
        return {
            "rows": obs.rows,
            "init_rounds": result.init_rounds,
            "init_settled": result.init_settled,
            "steps": {n: s.steps for n, s in result.components.items()},
        }


def _signal_parts(signals: Sequence[str], instances: Sequence[str]) -> list[tuple[str, str]]:
    from .ssp.read import _split_component

    out = []
    for s in signals:
        inst = _split_component(s, instances)
        if inst is None:
            raise ConfigError(f"signal {s!r}: no instance of that name")
        out.append((inst, s[len(inst) + 1 :]))
    return out


def _grid(spec: Any, interval_ticks: int) -> tuple[Any, int]:
    from .engine.schedule import Clock

    clock = Clock(spec.start_time, spec.base_step)
    n_end = clock.ticks(spec.stop_time - spec.start_time, "interval")
    if n_end % interval_ticks:
        raise ConfigError(
            f"the run of {n_end} ticks is not a whole number of recording intervals "
            f"({interval_ticks} ticks)"
        )
    return clock, n_end


def _drive_libcosim(job: dict[str, Any]) -> dict[str, Any]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    with _load(job["ssp"]) as loaded:
        spec = loaded.spec
        from .engine.fmpy_slave3 import fmi_version

        fmi3 = [c.name for c in spec.components if fmi_version(c.fmu) == "3.0"]
    if fmi3:  # libcosimpy segfaults loading an FMI 3.0 FMU: refuse before it sees one
        raise ConfigError(f"libcosim runs FMI 2.0 FMUs only; FMI 3.0: {', '.join(fmi3)}")
    log_output_level(CosimLogLevel.WARNING)
    clock, n_end = _grid(spec, job["interval_ticks"])
    base_ns = round(spec.base_step * 1e9)
    if abs(base_ns - spec.base_step * 1e9) > 1e-6 * base_ns:
        raise ConfigError(f"base step {spec.base_step!r} s is not a whole number of nanoseconds")
    ex = CosimExecution.from_ssp_file(job["ssp"], step_size=base_ns)
    index = {i.name.decode(): int(i.index) for i in ex.slave_infos()}
    refs: dict[str, dict[str, int]] = {}
    for name, idx in index.items():
        refs[name] = {v.name.decode(): int(v.reference) for v in ex.slave_variables(idx)}
    parts = _signal_parts(job["signals"], list(index))
    getters = []
    for (inst, var), sig in zip(parts, job["signals"], strict=True):
        if var not in refs[inst]:
            raise ConfigError(f"libcosim: {inst} has no variable {var!r}")
        getters.append((index[inst], refs[inst][var], job["kinds"][sig]))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    typed = {
        "real": obs.last_real_values,
        "integer": obs.last_integer_values,
        "boolean": obs.last_boolean_values,
    }
    rows = _Rows(Path(job["csv"]), job["signals"])
    k = job["interval_ticks"]
    try:
        n = 0
        while n < n_end:
            if not ex.step(step_count=k):
                from libcosimpy._internal import get_last_error_message

                raise MasterError(
                    f"libcosim step failed at t={clock.time(n)!r} s: {get_last_error_message()}"
                )
            n += k
            values = []
            for idx, ref, kind in getters:
                v = typed[kind](idx, [ref])[0]
                values.append(int(v) if kind != "real" else float(v))
            rows.write(clock.time(n), values)
    finally:
        rows.close()
    status = ex.status()
    t_ns = int(status.current_time)
    return {
        "rows": rows.rows,
        "final_time_ns": t_ns,
        "final_time_matches": t_ns
        == round((spec.stop_time - spec.start_time) * 1e9) + round(spec.start_time * 1e9),
        "version": _version("libcosimpy"),
    }


def _drive_ecos(job: dict[str, Any]) -> dict[str, Any]:
    # Pin to one CPU before the TBB pool exists: Ecos steps instances on
    # parallel threads, and pythonfmu FMUs then fight over the GIL (10-30x slower).
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.lib import EcosLib

    from .ssp import DEFAULT_PARAMETER_SET

    with _load(job["ssp"]) as loaded:
        spec = loaded.spec
    EcosLib.set_log_level("warn")
    clock, n_end = _grid(spec, job["interval_ticks"])
    sim = EcosSimulation(ssp_path=job["ssp"], step_size=spec.base_step)
    parts = _signal_parts(job["signals"], [c.name for c in spec.components])
    typed = {"real": sim.get_real, "integer": sim.get_integer, "boolean": sim.get_bool}
    getters = [
        (typed[job["kinds"][sig]], f"{inst}::{var}", job["kinds"][sig])
        for (inst, var), sig in zip(parts, job["signals"], strict=True)
    ]
    rows = _Rows(Path(job["csv"]), job["signals"])
    drift = 0.0
    try:
        if not sim.init(start_time=spec.start_time, parameter_set=DEFAULT_PARAMETER_SET):
            raise MasterError(f"Ecos init failed: {EcosLib.get_last_error()}")

        def sample(n: int) -> None:
            values = []
            for get, ident, kind in getters:
                v = get(ident)
                values.append(float(v) if kind == "real" else int(v))
            rows.write(clock.time(n), values)

        sample(0)
        k = job["interval_ticks"]
        n = 0
        while n < n_end:
            t = sim.step(k)
            n += k
            drift = max(drift, abs(t - clock.time(n)))
            sample(n)
        sim.terminate()
    finally:
        rows.close()
        sim.free()
    return {
        "rows": rows.rows,
        "time_drift_s": drift,
        "version": _version("ecospy"),
        "affinity": [cpus[0]],
    }


def _version(pkg: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(pkg)
    except Exception:  # pragma: no cover - metadata missing
        return None


def main(argv: Sequence[str] | None = None) -> int:
    """Child entry point, ``python -m crane_cosim.master.othertools JOB.json``: the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m crane_cosim.master.othertools JOB.json", file=sys.stderr)
        return 2
    job = json.loads(Path(args[0]).read_text())
    meta: dict[str, Any] = {"tool": job["tool"], "ok": False}
    t0 = time.perf_counter()
    try:
        tool = job["tool"]
        if tool == "ours":
            meta.update(_drive_ours(job, early=False))
        elif tool == "ours-early":
            meta.update(_drive_ours(job, early=True))
        elif tool == "libcosim":
            meta.update(_drive_libcosim(job))
        elif tool == "ecos":
            meta.update(_drive_ecos(job))
        else:
            raise ConfigError(f"unknown tool {tool!r}")
        meta["ok"] = True
    except Exception as exc:  # the parent reports it as one line
        meta["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    meta["wall_time_s"] = time.perf_counter() - t0
    Path(job["meta"]).write_text(json.dumps(meta, indent=1, default=_np_default))
    return 0 if meta["ok"] else 1


def _np_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o).__name__)


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Skip the interpreter's teardown: with pythonfmu FMUs loaded into this
    # process it has aborted with "corrupted double-linked list" after a run
    # whose files were already complete. Every file is closed by now.
    os._exit(code)
