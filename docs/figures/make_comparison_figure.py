"""Draw the beyond-the-paper figures: our best combination beside the paper's controllers.

Runs the committed scenarios ``paper_feedforward``, ``paper_2dof_case2`` and
``beyond_paper`` with ``crane-cosim run`` (FMUs from ``fmus/build``, built
first if missing) and writes ``beyond_path_xy.png``, ``beyond_path_xz.png``
and ``beyond_swing.png`` next to this script.

Run: ``.venv/bin/python docs/figures/make_comparison_figure.py``.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

from crane_cosim.app.scenario import PAPER_GOAL, PAPER_LAYOUT, PAPER_START  # noqa: E402

MM = 1e3
RUNS = (
    ("paper_feedforward", "paper: feed-forward", "tab:orange"),
    ("paper_2dof_case2", "paper: 2-DOF Case 2", "tab:blue"),
    ("beyond_paper", "ours: beyond_paper", "tab:green"),
)


def _run(name: str, out: Path) -> tuple[dict[str, np.ndarray], dict]:
    exe = Path(sys.executable).with_name("crane-cosim")
    cmd = [str(exe), "run", str(ROOT / "scenarios" / name), "--out", str(out)]
    # exit 3 = completed without success (the paper's feed-forward run crosses a
    # workspace bound): its results are what the figure compares
    done = subprocess.run([*cmd, "--quiet", "--no-plots"], cwd=ROOT)
    if done.returncode not in (0, 3):
        raise SystemExit(f"{name}: crane-cosim run exited {done.returncode}")
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    cols = {h: data[:, i] for i, h in enumerate(head)}
    return cols, json.loads((out / "summary.json").read_text())


def _boxes(ax: plt.Axes, plane: str) -> None:
    """Draw the paper layout's boxes in the ``"xy"`` plane (with heights) or ``"xz"``."""
    for b in PAPER_LAYOUT:
        w = (b.x_max - b.x_min) * MM
        if plane == "xy":
            corner, h = (b.x_min * MM, b.y_min * MM), (b.y_max - b.y_min) * MM
            ax.add_patch(Rectangle(corner, w, h, color="0.6", alpha=0.7))
            ax.text(corner[0] + 5, corner[1] + 8, f"{b.height * MM:.0f} mm", fontsize=8)
        else:
            ax.add_patch(Rectangle((b.x_min * MM, 0), w, b.height * MM, color="0.6"))


def _finish(fig: plt.Figure, ax: plt.Axes, title: str, name: str, **legend: object) -> None:
    """Title, legend, layout; save as ``name`` next to this script and close."""
    ax.set_title(title)
    ax.legend(fontsize=8, **legend)
    fig.tight_layout()
    fig.savefig(HERE / name, dpi=110)
    plt.close(fig)


def main() -> None:
    """Write the three PNG files."""
    if not (ROOT / "fmus" / "build" / "PathPlanner.fmu").exists():
        subprocess.run([sys.executable, "-m", "crane_cosim.fmus.build"], check=True, cwd=ROOT)
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(_run(n, Path(tmp) / n), label, c) for n, label, c in RUNS]
    S, G = np.array(PAPER_START) * MM, np.array(PAPER_GOAL) * MM

    fig, ax = plt.subplots(figsize=(7, 4.8))
    _boxes(ax, "xy")
    for (cols, summ), label, c in runs:
        t_arr = summ.get("transport_time_s")
        lab = f"{label} ({t_arr:.1f} s)" if t_arr else label
        ax.plot(cols["plant.x_load"] * MM, cols["plant.y_load"] * MM, color=c, label=lab)
    ax.plot(*S[:2], "ko")
    ax.plot(*G[:2], "k*", ms=12)
    ax.set(xlim=(0, 1200), ylim=(0, 750), aspect="equal", xlabel="x [mm]", ylabel="y [mm]")
    _finish(
        fig,
        ax,
        "Load path, X-Y (paper layout, nonlinear plant)",
        "beyond_path_xy.png",
        loc="lower right",
    )

    fig, ax = plt.subplots(figsize=(7, 3.2))
    for (cols, _s), label, c in runs:
        ax.plot(cols["plant.x_load"] * MM, cols["plant.z_load"] * MM, color=c, label=label)
    _boxes(ax, "xz")
    ax.plot(G[0], G[2], "k*", ms=12)
    ax.set(xlim=(0, 1200), ylim=(0, 350), xlabel="x [mm]", ylabel="z (load bottom) [mm]")
    _finish(fig, ax, "Load path, X-Z", "beyond_path_xz.png", loc="lower right")

    fig, ax = plt.subplots(figsize=(7, 3.4))
    for (cols, summ), label, c in runs:
        swing = np.degrees(np.hypot(cols["plant.alpha"], cols["plant.beta"]))
        ax.plot(cols["time"], swing, color=c, lw=0.9, label=label)
        if summ.get("transport_time_s"):
            ax.axvline(summ["transport_time_s"], color=c, ls="--", lw=0.8)
    ax.set(xlim=(0, 45), xlabel="time [s]", ylabel="swing |(alpha, beta)| [deg]")
    _finish(fig, ax, "Swing (dashed: arrival)", "beyond_swing.png")
    for (_c, summ), label, _col in runs:
        print(
            label,
            {
                k: summ.get(k)
                for k in ("transport_time_s", "max_swing_deg", "residual_swing_deg", "collisions")
            },
        )


if __name__ == "__main__":
    main()
