"""The results of a sweep: its journal, its table (CSV, Parquet) and its plots.

- **Journal** ``runs.jsonl``: one JSON line per finished run (any status),
  appended and flushed to disk as it arrives; a restarted sweep reads it
  (:func:`read_journal`) and skips the finished runs. A torn last line (an
  interruption mid-write) is dropped.
- **Table** ``sweep.csv`` (and ``sweep.parquet`` with pyarrow): one flat row
  per run (:func:`flat_row`), written atomically.
- **Plots**: a figure against a varied parameter, one PNG each (:func:`plots`).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .sweep_app import get_app
from .sweep_spec import SweepSpec, canonical

__all__ = [
    "STATUSES",
    "WALL_COLUMNS",
    "append_row",
    "flat_row",
    "plots",
    "read_journal",
    "rewrite_journal",
    "write_csv",
    "write_parquet",
]

#: Columns that differ between identical runs (everything else is reproducible).
WALL_COLUMNS = ("wall_time_s", "run_wall_time_s")
STATUSES = ("ok", "failed", "timeout")


def read_journal(path: Path) -> dict[str, dict[str, Any]]:
    """Finished rows by run id; the last line of a run wins; a torn last line is ignored."""
    rows: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by an interruption
        if isinstance(row, dict) and row.get("status") in STATUSES and "run" in row:
            rows[row["run"]] = row
    return rows


def rewrite_journal(path: Path, rows: Mapping[str, Mapping[str, Any]]) -> None:
    """Rewrite the journal with one complete line per finished run (atomic)."""
    if not path.exists():
        return
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(r, default=str) + "\n" for r in rows.values()))
    tmp.replace(path)


def append_row(path: Path, row: Mapping[str, Any]) -> None:
    """Append one row to the journal and flush it to disk."""
    with open(path, "a") as fh:
        fh.write(json.dumps(row, default=str) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _cell(v: Any) -> Any:
    if isinstance(v, list | tuple | dict):
        return canonical(v)
    return v


def flat_row(
    row: Mapping[str, Any], varied: Sequence[str], figures: Sequence[str]
) -> dict[str, Any]:
    """A journal row as a table row: ids, varied values, status, ``figures``, wall times."""
    out = {"run": row["run"], "index": row["index"], "sample": row.get("sample", 0)}
    out.update({k: _cell(row.get("varied", {}).get(k)) for k in varied})
    out["status"] = row["status"]
    out["error"] = row.get("error", "")
    out.update({k: row.get(k) for k in figures})
    out.update({k: row.get(k) for k in WALL_COLUMNS})
    return out


def write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    """The table as CSV (floats as ``repr``, None and NaN empty), written atomically."""
    import csv

    def fmt(v: Any) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return ""
        if isinstance(v, float):
            return repr(v)
        return str(v)

    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([fmt(r.get(c)) for c in columns])
    tmp.replace(path)


def write_parquet(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> Path | None:
    """The table as Parquet; None (nothing written) without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    data = {}
    for c in columns:
        vals = [r.get(c) for r in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {int, float} and float in kinds:
            vals = [None if v is None else float(v) for v in vals]
        elif len(kinds) > 1:
            vals = [None if v is None else str(v) for v in vals]
        data[c] = vals
    pq.write_table(pa.table(data), path)
    return path


def _numeric(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(float(v)):
        return float(v)
    return None


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def plots(spec: SweepSpec, rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """Figure ``y`` against varied parameter ``x`` for each requested (or default) plot.

    Without ``[[plot]]`` tables the application's default plots
    (:attr:`~crane_cosim.app.sweep_app.SweepApp.default_plots`). ``y = "success_rate"``
    is the mean of the ``success`` column.
    """
    triples = list(spec.plots) or get_app(spec.app).default_plots(spec.varied, rows)
    if not triples:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    ok = [r for r in rows if r["status"] == "ok"]
    excluded = len(rows) - len(ok)
    for x, y, by in triples:
        lines: dict[str, dict[float, list[float]]] = {}
        for r in ok:
            xv = _numeric(r.get(x))
            yv = _numeric(r.get("success") if y == "success_rate" else r.get(y))
            if xv is None or yv is None:
                continue
            label = "" if by is None else f"{by} = {r.get(by)}"
            lines.setdefault(label, {}).setdefault(xv, []).append(yv)
        if not lines:
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        all_x: list[float] = []
        for label, groups in sorted(lines.items()):
            keys = sorted(groups)
            all_x += keys
            means = [sum(groups[k]) / len(groups[k]) for k in keys]
            if y != "success_rate":
                for k in keys:
                    ax.plot([k] * len(groups[k]), groups[k], ".", color="0.6")
            ax.plot(keys, means, "o-", label=label or "mean")
            if y == "success_rate":
                for k, m in zip(keys, means, strict=True):
                    ax.annotate(
                        f"n={len(groups[k])}", (k, m), textcoords="offset points", xytext=(0, 6)
                    )
        if y == "success_rate":
            ax.set_ylim(-0.05, 1.1)
            ax.set_ylabel("success rate (reached goal, no collision)")
        else:
            ax.set_ylabel(y)
        lo, hi = min(all_x), max(all_x)
        if len(set(all_x)) > 2 and lo > 0 and hi / lo > 100:
            ax.set_xscale("log")
        ax.legend(fontsize=8)
        ax.set_xlabel(x)
        note = f" ({excluded} failed/timed-out runs excluded)" if excluded else ""
        ax.set_title(f"{spec.name}: {y} vs {x}{note}", fontsize=9)
        ax.grid(True, alpha=0.3)
        suffix = f"_by_{_slug(by)}" if by else ""
        path = folder / f"{_slug(y)}_vs_{_slug(x)}{suffix}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        files.append(path)
    return files
