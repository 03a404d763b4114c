"""The summary and figures of any system: end state, per-FMU status, step counts, timing.

Nothing here knows what the system models. ``crane-cosim run`` writes these
for every run; the crane application (:mod:`crane_cosim.app.summary`,
:mod:`crane_cosim.app.plots`) adds its transport figures only when it recognises the
system (:func:`crane_cosim.app.summary.is_crane_system`).

Times in seconds [s]; values in the units of the FMUs' variables.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .outdir import atomic_target
from .system import SystemSpec

__all__ = [
    "MAX_PLOTTED_SIGNALS",
    "SIGNAL_FILES",
    "connected_signals",
    "generic_summary",
    "plot_signals",
    "read_results_csv",
]

#: The files :func:`plot_signals` writes.
SIGNAL_FILES = ("signals.png",)
#: Largest number of signals drawn (one panel each; the first connected ones).
MAX_PLOTTED_SIGNALS = 12


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def generic_summary(
    spec: SystemSpec, cols: Mapping[str, np.ndarray] | None, result: Any | None
) -> dict[str, Any]:
    """The system-independent part of ``summary.json``.

    Parameters
    ----------
    spec : SystemSpec
        The system that ran.
    cols : mapping of str to array, optional
        ``results.csv`` as ``{column: values}`` (``time`` included).
    result : crane_cosim.master.engine.RunResult, optional
        The engine's result (None if the run never started).

    Returns
    -------
    dict
        ``end_time_s`` and ``end_state`` (``{"instance.variable": value}`` of the
        last recorded row), ``component_status`` (per component: FMU file,
        step [s], steps, fmi2Warning and tolerated fmi2Discard counts, wall time
        in ``do_step`` [s]) and ``connections`` (their number).
    """
    out: dict[str, Any] = {"connections": len(spec.connections)}
    if cols is not None and "time" in cols and cols["time"].size:
        out["end_time_s"] = float(cols["time"][-1])
        out["end_state"] = {k: _finite(v[-1]) for k, v in cols.items() if k != "time"}
    status: dict[str, Any] = {}
    stats = result.components if result is not None else {}
    for c in spec.components:
        s = stats.get(c.name)
        status[c.name] = {
            "fmu": c.fmu.name,
            "step_size_s": s.step_size if s else (c.step_size or spec.base_step),
            "steps": s.steps if s else 0,
            "warnings": s.warnings if s else 0,
            "discards": s.discards if s else 0,
            "wall_time_s": s.wall_time if s else 0.0,
        }
    out["component_status"] = status
    return out


def read_results_csv(path: Path) -> dict[str, np.ndarray]:
    """Read a ``results.csv`` into ``{column: array}`` (floats).

    A row with another number of cells than the header (an empty line, a row
    cut short) is left out. Rows of plain numbers (what the master and the
    other tools' drivers write) are split on commas and read by ``float``
    (correctly rounded: a value written by ``repr`` comes back exactly), in
    one pass; a file with quoted cells is read by the ``csv`` module.
    """
    with open(path, newline="") as fh:
        header = next(csv.reader([fh.readline()]))
        text = fh.read()
    n = len(header)
    try:
        if '"' in text:
            raise ValueError("quoted cells")
        rows = [line for line in text.splitlines() if line and line.count(",") == n - 1]
        flat = list(map(float, ",".join(rows).split(","))) if rows else []
    except ValueError:  # quoted or other cells: cell by cell, as the csv module splits them
        cells = [r for r in csv.reader(text.splitlines()) if len(r) == n]
        flat = [float(v) for r in cells for v in r]
    return {name: col for name, col in zip(header, np.array(flat).reshape(-1, n).T, strict=True)}


def connected_signals(spec: SystemSpec, columns: Sequence[str]) -> list[str]:
    """The recorded ``instance.variable`` names that feed a connection, in declaration order."""
    present = set(columns)
    names: list[str] = []
    for c in spec.connections:
        name = f"{c.start_component}.{c.start_variable}"
        if name in present and name not in names:
            names.append(name)
    return names


def plot_signals(
    spec: SystemSpec, cols: Mapping[str, np.ndarray], out_dir: Path, title: str = ""
) -> list[Path]:
    """Draw the connected signals over time into ``signals.png`` (one panel each).

    A system without connections gets its first recorded outputs instead. At
    most :data:`MAX_PLOTTED_SIGNALS` panels.

    Returns
    -------
    list of Path
        The file written (empty if there is nothing to draw).

    Raises
    ------
    OutputError
        The file could not be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = [k for k in cols if k != "time"]
    names = connected_signals(spec, columns) or columns
    names = names[:MAX_PLOTTED_SIGNALS]
    if not names or "time" not in cols or cols["time"].size < 2:
        return []
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 1.6 + 1.4 * len(names)))
    axes = np.atleast_1d(axes)
    t = cols["time"]
    for ax, name in zip(axes, names, strict=True):
        ax.plot(t, cols[name], lw=1.0)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    path = Path(out_dir) / SIGNAL_FILES[0]
    try:
        with atomic_target(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return [path]
