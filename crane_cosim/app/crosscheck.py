"""Cross-check: run one SSP system in our master, libcosim and Ecos and compare.

``crane-cosim crosscheck SCENARIO [--tools ours,libcosim,ecos] [--swap I=F.fmu]
[--stop-time S] [--out DIR]`` (:mod:`crane_cosim.app.cli`); the report is written by
:mod:`crane_cosim.app.crosscheck_table`.

1. The scenario is read and checked (with the swaps and the stop time), the
   algorithm is Jacobi, and the system is packed into one self-contained
   ``system.ssp`` (FMUs in ``resources/``, one parameter set ``default`` per
   component). Every tool runs *that file*, each in its own subprocess
   (:mod:`crane_cosim.master.othertools`).
2. Every tool records every output of every component on the same grid: every
   ``interval`` (default: the least common multiple of the component steps, so
   the slow components are at a communication point in every sample), rows
   stamped with the time after the step.
3. Each signal of a tool is compared with the reference, our master, by the
   rule of :func:`compare_signal`: a sample is *out of band* if
   ``|y - y_ref| > rtol * |y_ref| + atol_scale * R`` with ``R = max |y_ref|``
   over the run, and a signal fails if more than ``max_share`` of its samples
   are out of band (or samples are missing).

Ecos 0.7.2 publishes the outputs of a component whose step is longer than the
base step right after that component's step, ``k - 1`` base ticks earlier than
our engine and libcosim (see ``docs/crosscheck.md``). On a multi-rate system
its like-for-like reference is therefore our engine with that publication rule
(``ours-early``); its distance from plain ``ours`` is printed too, for
information.
"""

from __future__ import annotations

import csv
import math
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crane_cosim.master.errors import ConfigError

from .crosscheck_table import format_table, write_report

__all__ = [
    "DEFAULT_TOLERANCE",
    "CrosscheckReport",
    "SignalComparison",
    "Tolerance",
    "compare_runs",
    "compare_signal",
    "crosscheck",
    "format_table",
    "read_trajectories",
]


@dataclass(frozen=True)
class Tolerance:
    """The band around the reference and the share of samples allowed outside it.

    Parameters
    ----------
    rtol : float
        Relative part of the band (of the reference sample) [-].
    atol_scale : float
        Absolute part of the band, as a fraction of the signal's scale
        ``R = max |y_ref|`` over the run [-]. An all-zero reference uses
        ``R = 1`` (in the signal's unit).
    max_share : float
        Largest share of samples allowed out of band for a pass [-].
    """

    rtol: float = 1e-6
    atol_scale: float = 1e-6
    max_share: float = 0.01

    def __post_init__(self) -> None:
        for name in ("rtol", "atol_scale", "max_share"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"Tolerance.{name} = {v!r} must be finite and >= 0")
        if self.max_share >= 1:
            raise ConfigError(f"Tolerance.max_share = {self.max_share!r} must be < 1")


#: The default band: 1e-6 relative + 1e-6 of the signal's scale, at most 1 % outside.
DEFAULT_TOLERANCE = Tolerance()


@dataclass(frozen=True)
class SignalComparison:
    """One signal of one tool against the reference.

    Attributes
    ----------
    tool, reference, signal : str
    samples : int
        Samples compared (times present in both).
    missing : int
        Reference samples the tool has no value for (beyond the ones allowed).
    out_of_band : int
        Compared samples outside the band (NaN counts as outside).
    max_abs : float
        Largest ``|y - y_ref|`` [signal unit].
    max_rel : float
        ``max_abs / R``, ``R = max |y_ref|`` [-].
    t_max : float
        Time of the largest deviation [s].
    passed : bool
    """

    tool: str
    reference: str
    signal: str
    samples: int
    missing: int
    out_of_band: int
    max_abs: float
    max_rel: float
    t_max: float
    passed: bool

    @property
    def share_out(self) -> float:
        """Share of samples out of band or missing [-]."""
        total = self.samples + self.missing
        return (self.out_of_band + self.missing) / total if total else 1.0


def compare_signal(
    t_ref: np.ndarray,
    y_ref: np.ndarray,
    t: np.ndarray,
    y: np.ndarray,
    tolerance: Tolerance = DEFAULT_TOLERANCE,
    *,
    signal: str = "",
    tool: str = "",
    reference: str = "",
    optional_times: Sequence[float] = (),
) -> SignalComparison:
    """Compare one trajectory with its reference on their common time grid.

    Parameters
    ----------
    t_ref, y_ref : numpy.ndarray
        Reference times [s] (increasing) and values.
    t, y : numpy.ndarray
        The tool's times [s] and values.
    tolerance : Tolerance
    signal, tool, reference : str
        Labels for the result.
    optional_times : sequence of float
        Reference times the tool may lack without counting as missing [s]
        (libcosim has no sample at the start time).

    Returns
    -------
    SignalComparison
        Samples are matched by time rounded to the nanosecond. The signal
        passes if ``(out_of_band + missing) <= max_share * (samples + missing)``
        and at least one sample was compared.
    """
    t_ref = np.asarray(t_ref, dtype=float)
    y_ref = np.asarray(y_ref, dtype=float)
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t_ref.shape != y_ref.shape or t.shape != y.shape:
        raise ConfigError(f"signal {signal!r}: times and values differ in length")
    k_ref = np.round(t_ref * 1e9).astype(np.int64)
    k = np.round(t * 1e9).astype(np.int64)
    common, i_ref, i = np.intersect1d(k_ref, k, assume_unique=False, return_indices=True)
    allowed = set(np.round(np.asarray(optional_times, dtype=float) * 1e9).astype(np.int64))
    absent = np.setdiff1d(k_ref, common)
    missing = int(sum(1 for a in absent if a not in allowed))
    yr, yt = y_ref[i_ref], y[i]
    finite_ref = y_ref[np.isfinite(y_ref)]
    scale = float(np.max(np.abs(finite_ref))) if finite_ref.size else 0.0
    if scale == 0.0:
        scale = 1.0
    dev = np.abs(yt - yr)
    band = tolerance.rtol * np.abs(yr) + tolerance.atol_scale * scale
    out = ~(dev <= band)  # NaN on either side counts as out of band
    n = int(common.size)
    if n:
        dev_for_max = np.where(np.isnan(dev), np.inf, dev)
        j = int(np.argmax(dev_for_max))
        max_abs, t_max = float(dev_for_max[j]), float(common[j]) / 1e9
    else:
        max_abs, t_max = math.nan, math.nan
    n_out = int(np.count_nonzero(out))
    total = n + missing
    passed = n > 0 and (n_out + missing) <= tolerance.max_share * total
    return SignalComparison(
        tool=tool,
        reference=reference,
        signal=signal,
        samples=n,
        missing=missing,
        out_of_band=n_out,
        max_abs=max_abs,
        max_rel=max_abs / scale if n else math.nan,
        t_max=t_max,
        passed=bool(passed),
    )


def read_trajectories(path: Path) -> dict[str, np.ndarray]:
    """Read a ``time,<signal>,...`` CSV into ``{column: array}``.

    Raises
    ------
    ConfigError
        The file has no ``time`` column or ragged rows.
    """
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:1] != ["time"]:
        raise ConfigError(f"{path}: not a trajectory file (no 'time' column)")
    header, body = rows[0], rows[1:]
    if any(len(r) != len(header) for r in body):
        raise ConfigError(f"{path}: rows of different lengths")
    data = np.array(body, dtype=float).reshape(len(body), len(header))
    return {name: data[:, j] for j, name in enumerate(header)}


def compare_runs(
    reference: Mapping[str, np.ndarray],
    run: Mapping[str, np.ndarray],
    signals: Sequence[str],
    tolerance: Tolerance = DEFAULT_TOLERANCE,
    *,
    tool: str = "",
    reference_name: str = "ours",
    optional_times: Sequence[float] = (),
) -> list[SignalComparison]:
    """Compare every signal of ``run`` with ``reference`` (see :func:`compare_signal`).

    A signal absent from ``run`` is a failure with all its samples missing.
    """
    out = []
    for s in signals:
        if s not in run:
            n = int(reference["time"].size)
            out.append(
                SignalComparison(
                    tool, reference_name, s, 0, n, 0, math.nan, math.nan, math.nan, False
                )
            )
            continue
        out.append(
            compare_signal(
                reference["time"],
                reference[s],
                run["time"],
                run[s],
                tolerance,
                signal=s,
                tool=tool,
                reference=reference_name,
                optional_times=optional_times,
            )
        )
    return out


@dataclass
class CrosscheckReport:
    """Result of :func:`crosscheck`.

    Attributes
    ----------
    scenario : str
    out_dir : Path
    tools : list of str
        The tools compared (the reference first).
    comparisons : list of SignalComparison
        Those that decide the verdict.
    informational : list of SignalComparison
        Printed but not judged (Ecos against plain ``ours`` on a multi-rate system).
    failures : list of str
        One line per failed run or signal.
    runs : dict
        ``{tool: {"csv", "ok", "error", "wall_time_s", "meta"}}``.
    interval : float
        Recording interval [s].
    step_factors : dict
        From :func:`crane_cosim.master.ssp.step_factors`.
    tolerance : Tolerance
    """

    scenario: str
    out_dir: Path
    tools: list[str]
    comparisons: list[SignalComparison] = field(default_factory=list)
    informational: list[SignalComparison] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    interval: float = math.nan
    step_factors: dict[str, dict[str, int | None]] = field(default_factory=dict)
    tolerance: Tolerance = DEFAULT_TOLERANCE
    notes: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True if every run succeeded and every judged signal passed."""
        return not self.failures


def _outputs(spec: Any) -> tuple[list[str], dict[str, str]]:
    from fmpy import read_model_description

    kinds = {"Real": "real", "Integer": "integer", "Boolean": "boolean", "Enumeration": "integer"}
    kinds.update(Float64="real", Int32="integer")  # FMI 3.0
    names: list[str] = []
    types: dict[str, str] = {}
    for c in spec.components:
        md = read_model_description(str(c.fmu))
        for v in md.modelVariables:
            if v.causality == "output" and v.type in kinds:
                full = f"{c.name}.{v.name}"
                names.append(full)
                types[full] = kinds[v.type]
    return names, types


def _interval_ticks(spec: Any, interval: float | None) -> tuple[int, int]:
    from crane_cosim.master.engine.schedule import Clock

    clock = Clock(spec.start_time, spec.base_step)
    ks = [1 if c.step_size is None else clock.ticks(c.step_size, c.name) for c in spec.components]
    lcm = math.lcm(*ks) if ks else 1
    n_end = clock.ticks(spec.stop_time - spec.start_time, "interval")
    every = lcm if interval is None else clock.ticks(interval, "interval")
    if every % lcm:
        raise ConfigError(
            f"interval {clock.duration(every)!r} s must be a multiple of every component step "
            f"({clock.duration(lcm)!r} s), so that each tool samples every component at a "
            "communication point"
        )
    if n_end % every:
        raise ConfigError(
            f"the run ({clock.duration(n_end)!r} s) is not a whole number of recording "
            f"intervals ({clock.duration(every)!r} s)"
        )
    return every, max(ks) if ks else 1


def crosscheck(
    scenario: str | Path | None = None,
    *,
    tools: Sequence[str] = ("ours", "libcosim", "ecos"),
    swaps: Sequence[str] = (),
    stop_time: float | None = None,
    out_dir: str | Path | None = None,
    interval: float | None = None,
    tolerance: Tolerance = DEFAULT_TOLERANCE,
    jobs: int | None = None,
) -> CrosscheckReport:
    """Run one scenario in several masters and compare their trajectories with ours.

    Parameters
    ----------
    scenario : str or Path, optional
        An ``.ssp``, ``.ssd`` or folder; default the paper's 2-DOF experiment.
    tools : sequence of str
        Among ``ours``, ``libcosim``, ``ecos``; ``ours`` (the reference) is
        always run.
    swaps : sequence of str
        ``"INSTANCE=FILE.fmu"``, applied before packing, hence in every tool.
    stop_time : float, optional
        Overrides the scenario's stop time [s].
    out_dir : str or Path, optional
        Where the trajectories go (default ``results/crosscheck/<scenario>``).
    interval : float, optional
        Recording interval [s]; default the least common multiple of the
        component steps.
    tolerance : Tolerance
    jobs : int, optional
        Tools run at the same time (default 1: one after the other; on a busy
        2-core machine running them side by side was slower).

    Returns
    -------
    CrosscheckReport

    Raises
    ------
    MasterError
        The scenario is invalid, a tool is unknown or not installed, or the
        steps are not portable to libcosim/Ecos.
    """
    from concurrent.futures import ThreadPoolExecutor

    from crane_cosim.fmus.contracts import CONTRACT_DIR
    from crane_cosim.master.othertools import run_tool, tool_missing
    from crane_cosim.master.run import peek_spec, swap_contracts
    from crane_cosim.master.ssp import open_system, step_factors, write_ssp

    from .resources import find_scenario
    from .run import ensure_our_fmus

    path = find_scenario(scenario)
    name = path.stem if path.suffix in (".ssp", ".ssd") else path.name
    if path.name == "SystemStructure.ssd":
        name = path.parent.name
    wanted = ["ours"]
    for t in tools:
        t = t.strip()
        if t and t not in wanted:
            wanted.append(t)
    for t in wanted:
        if t not in ("ours", "libcosim", "ecos"):
            raise ConfigError(f"--tools: unknown tool {t!r} (known: ours, libcosim, ecos)")
        why = tool_missing(t)
        if why:
            raise ConfigError(why)
    out = Path(out_dir) if out_dir is not None else Path("results") / "crosscheck" / name
    out.mkdir(parents=True, exist_ok=True)

    peek = peek_spec(path)
    if peek is not None:
        ensure_our_fmus(peek)
    report = CrosscheckReport(scenario=name, out_dir=out, tools=wanted, tolerance=tolerance)
    report.notes.extend(swap_contracts(peek, tuple(swaps), CONTRACT_DIR))
    with tempfile.TemporaryDirectory(prefix="crane-xcheck-") as tmp:
        with open_system(
            path, stop_time=stop_time, algorithm="jacobi", swaps=list(swaps) or None
        ) as loaded:
            spec = loaded.spec
            if peek is not None and peek.algorithm != "jacobi":
                report.notes.append(
                    f"the scenario asks for {peek.algorithm}; libcosim and Ecos are Jacobi "
                    "masters, so every tool runs Jacobi"
                )
            report.step_factors = step_factors(spec)
            skip = fmi2_only_skips(spec, wanted)
            report.skipped.update(skip)
            wanted = report.tools = [t for t in wanted if t not in skip]
            signals, kinds = _outputs(spec)
            every, kmax = _interval_ticks(spec, interval)
            ssp = write_ssp(spec, Path(tmp) / "system.ssp")
        shutil.copyfile(ssp, out / "system.ssp")
        report.interval = every * spec.base_step
        runs_wanted = list(wanted)
        if "ecos" in wanted and kmax > 1:
            runs_wanted.insert(1, "ours-early")
            report.notes.append(
                "multi-rate system: Ecos 0.7.2 publishes a slow component's outputs right "
                "after its step (k-1 base ticks early); Ecos is judged against ours with that "
                "rule (ours-early) and shown against plain ours for information"
            )
        n_jobs = max(1, min(len(runs_wanted), jobs or 1, _cpus()))

        def one(tool: str) -> Any:
            return run_tool(
                tool, ssp, out / f"{tool}.csv", signals, interval_ticks=every, kinds=kinds
            )

        with ThreadPoolExecutor(max_workers=n_jobs) as pool:
            results = dict(zip(runs_wanted, pool.map(one, runs_wanted), strict=True))

    for tool, r in results.items():
        report.runs[tool] = {
            "csv": str(r.csv),
            "ok": r.ok,
            "error": r.error,
            "wall_time_s": r.wall_time,
            "meta": r.meta,
        }
        if not r.ok:
            report.failures.append(r.error)
    data = {t: read_trajectories(r.csv) for t, r in results.items() if r.ok}
    start = spec.start_time
    if "ours" in data:
        for tool in wanted[1:]:
            if tool not in data:
                continue
            optional = (start,) if tool == "libcosim" else ()
            ref = "ours-early" if tool == "ecos" and "ours-early" in results else "ours"
            if ref not in data:
                continue
            judged = compare_runs(
                data[ref], data[tool], signals, tolerance,
                tool=tool, reference_name=ref, optional_times=optional,
            )  # fmt: skip
            report.comparisons += judged
            if ref != "ours":
                report.informational += compare_runs(
                    data["ours"], data[tool], signals, tolerance, tool=tool, reference_name="ours"
                )
    for c in report.comparisons:
        if not c.passed:
            report.failures.append(
                f"{c.tool} vs {c.reference}: {c.signal}: {c.out_of_band + c.missing} of "
                f"{c.samples + c.missing} samples out of band (max |dev| {c.max_abs:.3g} at "
                f"t = {c.t_max:.3f} s)"
            )
    write_report(report)
    return report


#: Tools that load FMI 2.0 FMUs only (libcosimpy 0.0.6 segfaults on an FMI 3.0 FMU).
FMI2_ONLY_TOOLS = ("libcosim",)


def fmi2_only_skips(spec: Any, tools: Sequence[str]) -> dict[str, str]:
    """``{tool: why}`` for the FMI 2.0-only tools among ``tools`` when a component is FMI 3.0.

    The FMI version is read from each archive's ``modelDescription.xml``
    without loading it: an FMI 3.0 FMU must never reach libcosim in-process.
    """
    from crane_cosim.master.engine.fmpy_slave3 import fmi_version

    fmi3 = [c.name for c in spec.components if fmi_version(c.fmu) == "3.0"]
    if not fmi3:
        return {}
    why = f"FMI 3.0 component(s) {', '.join(fmi3)}; libcosim (libcosimpy) runs FMI 2.0 FMUs only"
    return {t: why for t in tools if t in FMI2_ONLY_TOOLS}


def _cpus() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
