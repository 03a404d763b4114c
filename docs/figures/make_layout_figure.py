"""Draw docs/figures/layout.png: the transport layout, the line S-G and the fan's footprint.

Run: ``.venv/bin/python docs/figures/make_layout_figure.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.uss import SensorConfig
from matplotlib.patches import Polygon, Rectangle

from crane_cosim.app.scenario import PAPER_GOAL, PAPER_LAYOUT, PAPER_START

HERE = Path(__file__).resolve().parent
OLD_LAYOUT = (Box(0.25, 0.40, 0.05, 0.35, 0.12), Box(0.60, 0.75, 0.30, 0.55, 0.30))
MM = 1e3


def footprint(x_t: float, y_t: float) -> np.ndarray:
    """Outline of the fan's first-echo floor footprint (bare floor) [m], shape (n, 2)."""
    c = SensorConfig()
    H = c.height(DEFAULT_PARAMETERS)
    r0 = H / math.sin(c.steepest)  # first echo of a bare floor (the steepest ray)
    near = r0 * math.cos(c.steepest)  # 0.346 m ahead
    far = r0 * math.cos(math.radians(c.depression_deg) - c.half_angle)  # 0.506 m ahead
    b = c.bearings()
    lo, hi = b[0] - math.radians(13.2), b[-1] + math.radians(13.2)
    a = np.linspace(lo, hi, 60)
    outer = np.column_stack([x_t + far * np.cos(a), y_t + far * np.sin(a)])
    inner = np.column_stack([x_t + near * np.cos(a[::-1]), y_t + near * np.sin(a[::-1])])
    return np.vstack([outer, inner])


def main() -> None:
    """Write layout.png."""
    fig, (ax, az) = plt.subplots(
        2, 1, figsize=(7, 6.4), gridspec_kw={"height_ratios": [0.75, 0.42]}
    )
    S, G = np.array(PAPER_START), np.array(PAPER_GOAL)
    for i, b in enumerate(PAPER_LAYOUT):
        name = "AB"[i]
        ax.add_patch(
            Rectangle(
                (b.x_min * MM, b.y_min * MM),
                (b.x_max - b.x_min) * MM,
                (b.y_max - b.y_min) * MM,
                color="0.55",
                alpha=0.7,
                label="obstacles (this layout)" if i == 0 else None,
            )
        )
        below = i == 0  # A's label under it, B's above it
        ax.annotate(
            f"{name}, h = {b.height * MM:.0f} mm",
            ((b.x_min + b.x_max) / 2 * MM, (b.y_min - 0.01 if below else b.y_max + 0.01) * MM),
            ha="center",
            va="top" if below else "bottom",
            fontsize=8,
        )
        az.add_patch(
            Rectangle(
                (b.x_min * MM, 0.0),
                (b.x_max - b.x_min) * MM,
                b.height * MM,
                color="0.55",
                alpha=0.7,
            )
        )
        az.annotate(name, ((b.x_min + b.x_max) / 2 * MM, b.height * MM + 8), ha="center")
    for i, b in enumerate(OLD_LAYOUT):
        ax.add_patch(
            Rectangle(
                (b.x_min * MM, b.y_min * MM),
                (b.x_max - b.x_min) * MM,
                (b.y_max - b.y_min) * MM,
                fill=False,
                ls="--",
                ec="tab:red",
                label="first layout (A in the blind zone)" if i == 0 else None,
            )
        )
    fp = footprint(S[0], S[1])
    ax.add_patch(
        Polygon(fp * MM, closed=True, color="tab:blue", alpha=0.2, label="fan footprint at S")
    )
    ax.plot([S[0] * MM, G[0] * MM], [S[1] * MM, G[1] * MM], ":", color="k", label="straight S-G")
    az.plot([S[0] * MM, G[0] * MM], [S[2] * MM, G[2] * MM], ":", color="k")
    margin = 0.0427
    for b in PAPER_LAYOUT:
        if b.height + margin < 0.32:
            az.plot(
                [b.x_min * MM, b.x_max * MM],
                [(b.height + margin) * MM] * 2,
                color="tab:green",
                lw=2,
                label="load bottom needed over A (margin 43 mm)",
            )
    az.axhline(320, color="tab:red", lw=0.8, ls="--", label="highest load bottom (320 mm)")
    for a, p in ((ax, (S[0], S[1])), (az, (S[0], S[2]))):
        a.plot(p[0] * MM, p[1] * MM, "ko")
        a.annotate("S", (p[0] * MM, p[1] * MM), textcoords="offset points", xytext=(4, 4))
    ax.plot(G[0] * MM, G[1] * MM, "r*", ms=10, label="goal")
    az.plot(G[0] * MM, G[2] * MM, "r*", ms=10)
    ax.set_xlim(0, 1200)
    ax.set_ylim(0, 750)
    az.set_xlim(0, 1200)
    az.set_ylim(0, 350)
    for a in (ax, az):
        a.set_aspect("equal")
        a.grid(True, alpha=0.3)
        a.set_xlabel("X [mm]")
    ax.set_ylabel("Y [mm]")
    az.set_ylabel("Z [mm]")
    ax.legend(loc="upper left", fontsize=7)
    az.legend(loc="upper left", fontsize=7)
    ax.set_title("Transport layout (X-Y) and the sensor fan's floor footprint at S")
    az.set_title("X-Z: heights, the straight line S-G and what passing over A needs", fontsize=10)
    fig.tight_layout()
    fig.savefig(HERE / "layout.png", dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
