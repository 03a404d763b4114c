"""The cross-check report as a Markdown table and as files (``crosscheck.md``, ``.json``).

Deviations are printed as ``%.2e``; a missing value as ``-``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .crosscheck import CrosscheckReport, SignalComparison

__all__ = ["format_table", "write_report"]


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.2e}"


def format_table(report: CrosscheckReport, *, informational: bool = True) -> str:
    """The report as Markdown: one row per tool and signal, then the verdict."""
    tol = report.tolerance
    head = [
        "| tool | reference | signal | samples | out | max abs dev | max rel dev | verdict |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    lines = [
        f"Cross-check of {report.scenario}: {', '.join(report.tools)}; reference: ours; "
        f"samples every {report.interval:g} s, stamped after the step",
        f"band: |y - y_ref| <= {tol.rtol:g}*|y_ref| + {tol.atol_scale:g}*max|y_ref|; "
        f"a signal fails if more than {100 * tol.max_share:g} % of samples are out of band",
        "",
        *head,
    ]

    def row(c: SignalComparison, verdict: str) -> str:
        return (
            f"| {c.tool} | {c.reference} | {c.signal} | {c.samples} | "
            f"{c.out_of_band + c.missing} | {_fmt(c.max_abs)} | {_fmt(c.max_rel)} | {verdict} |"
        )

    for c in report.comparisons:
        lines.append(row(c, "pass" if c.passed else "FAIL"))
    if informational and report.informational:
        lines += ["", "For information (not judged):", ""]
        lines += head
        for c in report.informational:
            lines.append(row(c, "differs" if not c.passed else "agrees"))
    lines.append("")
    for note in report.notes:
        lines.append(f"note: {note}")
    for tool, why in report.skipped.items():
        lines.append(f"{tool}: skipped: {why}")
    for tool, r in report.runs.items():
        state = "ok" if r["ok"] else f"FAILED ({r['error']})"
        lines.append(f"run {tool}: {state}, {r['wall_time_s']:.1f} s wall")
    judged = [t for t in report.tools if any(c.tool == t for c in report.comparisons)]
    for tool in judged:
        cs = [c for c in report.comparisons if c.tool == tool]
        bad = sum(not c.passed for c in cs)
        worst = max(cs, key=lambda c: -1 if math.isnan(c.max_rel) else c.max_rel)
        lines.append(
            f"{tool} vs {cs[0].reference}: {len(cs) - bad}/{len(cs)} signals pass; largest "
            f"relative deviation {_fmt(worst.max_rel)} ({worst.signal})"
        )
    lines.append("verdict: PASS" if report.passed else f"verdict: FAIL ({len(report.failures)})")
    return "\n".join(lines)


def write_report(report: CrosscheckReport) -> None:
    """Write ``crosscheck.json`` and ``crosscheck.md`` into ``report.out_dir``."""

    def comp(c: SignalComparison) -> dict[str, Any]:
        d = asdict(c)
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
        }

    doc = {
        "scenario": report.scenario,
        "tools": report.tools,
        "passed": report.passed,
        "interval_s": report.interval,
        "tolerance": asdict(report.tolerance),
        "step_factors": report.step_factors,
        "notes": report.notes,
        "skipped": report.skipped,
        "failures": report.failures,
        "runs": report.runs,
        "comparisons": [comp(c) for c in report.comparisons],
        "informational": [comp(c) for c in report.informational],
    }
    (report.out_dir / "crosscheck.json").write_text(json.dumps(doc, indent=1) + "\n")
    (report.out_dir / "crosscheck.md").write_text(format_table(report) + "\n")
