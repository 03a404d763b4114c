"""Rate recorded runs by the outcome rules of issue 13: old figures beside new.

Usage::

    python scripts/outcome_table.py VARIANT=RUN_DIR [VARIANT=RUN_DIR ...]

``VARIANT`` is a scenario of ``crane_cosim.app.scenario.VARIANTS`` (its layout, goal and
workspace rate the run); ``RUN_DIR`` holds the run's ``results.csv``. Prints a
Markdown table (docs/results.md, "Honest outcome"): arrival by the latched rule
and the strict one, per-axis swing and the rope angle, workspace-bound
violations, the outcome.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path

from crane_cosim.app.scenario import VARIANTS, crane_system
from crane_cosim.app.summary import layout_from_parameters, read_results_csv, transport_summary

COLUMNS = (
    ("run", None),
    ("reached_goal (latched)", "reached_goal"),
    ("transport time, latched [s]", "transport_time_s"),
    ("transport time, strict [s]", "transport_time_strict_s"),
    ("load settled [s]", "load_settled_time_s"),
    ("peak swing, max per axis [deg]", "max_swing_deg"),
    ("peak rope angle [deg]", "max_rope_angle_deg"),
    ("residual swing, max per axis [deg]", "residual_swing_deg"),
    ("residual rope angle [deg]", "residual_rope_angle_deg"),
    ("collisions", "collisions"),
    ("bound violations", "bound_violations"),
    ("deepest violation [mm]", "bound_violation_max_depth_m"),
    ("success", "success"),
    ("outcome", "outcome"),
)


def rate(variant: str, run_dir: Path) -> dict[str, object]:
    """``transport_summary`` of the ``results.csv`` in ``run_dir`` against ``variant``."""
    spec = crane_system(VARIANTS[variant])
    params = {c.name: dict(c.parameters) for c in spec.components}
    layout = layout_from_parameters(params["sensor"], params["planner"], params["plant"])
    return transport_summary(read_results_csv(run_dir / "results.csv"), layout)


def _cell(key: str, value: object) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if key.endswith("_m"):
            return f"{value * 1e3:.2f}"
        return f"{value:.2f}"
    return str(value)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table of the runs given as ``VARIANT=RUN_DIR``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or any("=" not in a for a in args):
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    print("| " + " | ".join(label for label, _ in COLUMNS) + " |")
    print("|---" * len(COLUMNS) + "|")
    for arg in args:
        variant, _, folder = arg.partition("=")
        s = rate(variant, Path(folder))
        cells = [f"{variant} ({folder})"] + [_cell(k, s.get(k)) for _, k in COLUMNS[1:] if k]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
