"""Draw docs/figures/frames_and_signs.png: frames of x_t, x_r against x_n, x_load; swing signs.

Left and middle: side views (X-Z and Y-Z) of the trolley, the rope and the load
at a positive swing angle, with the points each variable refers to. Right: the
reference plant core's response to a +1 V step of u_x (alpha > 0 while the
trolley accelerates in +x: the load trails). Run:
``.venv/bin/python docs/figures/make_frames_figure.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.plant import CranePlant
from matplotlib.patches import Arc, Rectangle

HERE = Path(__file__).resolve().parent
P = DEFAULT_PARAMETERS
H = P.z0 + P.load_height / 2 + P.L0  # suspension height [m]


def side_view(ax: plt.Axes, axis: str, angle: float) -> None:
    """One side view: trolley at 0, load swung by ``angle`` [rad] (``axis`` "x" or "y")."""
    name = "alpha" if axis == "x" else "beta"
    greek = r"\alpha" if axis == "x" else r"\beta"
    L = P.L0
    lx = -L * math.sin(angle)  # load centre of mass, relative to the trolley
    lz = H - L * math.cos(angle)
    ax.plot([-0.35, 0.35], [H + 0.02, H + 0.02], color="0.3", lw=3)  # girder / rail
    ax.add_patch(Rectangle((-0.05, H), 0.10, 0.04, color="tab:blue"))
    ax.plot([0, lx], [H, lz], color="k", lw=1.2)  # rope
    ax.plot([0, 0], [H, H - 0.45 * L], color="0.5", ls=":", lw=1)  # vertical
    r, hgt = P.load_radius, P.load_height
    ax.add_patch(Rectangle((lx - r, lz - hgt / 2), 2 * r, hgt, color="tab:orange"))
    ax.add_patch(
        Arc((0, H), 0.5 * L, 0.5 * L, theta1=-90 - math.degrees(angle), theta2=-90, color="k")
    )
    ax.text(-0.07, H - 0.30 * L, f"${greek} > 0$", ha="right")
    ax.plot(0, H, "o", color="tab:blue")
    ax.annotate(
        f"{axis}_t, v{axis}_t; {axis}_r, v{axis}_r: trolley (suspension point)",
        (0, H + 0.04),
        (0.0, H + 0.13),
        ha="center",
        arrowprops={"arrowstyle": "->"},
        fontsize=8,
    )
    ax.plot(lx, lz - hgt / 2, "s", color="tab:red", ms=4)
    ax.annotate(
        f"{axis}_load, z_load; planner NP {axis}_n, z_n:\nload bottom-face centre",
        (lx, lz - hgt / 2),
        (lx + 0.04, lz + 0.16),
        fontsize=8,
        arrowprops={"arrowstyle": "->"},
    )
    ax.annotate("", (0.30, 0.02), (0.12, 0.02), arrowprops={"arrowstyle": "->", "lw": 2})
    ax.text(0.21, 0.035, f"+{axis}, acceleration", ha="center", fontsize=8)
    ax.plot([-0.35, 0.35], [0, 0], color="0.6", lw=1)  # floor, z = 0
    ax.text(-0.34, 0.01, "floor z = 0", fontsize=7, color="0.4")
    ax.set_xlim(-0.36, 0.36)
    ax.set_ylim(-0.05, H + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{axis} - {axis}_t [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"{name} > 0: load behind the trolley ({axis}_load < {axis}_t)", fontsize=9)


def step_response(ax: plt.Axes) -> None:
    """alpha and x_t - x_load of the reference plant for u_x = +1 V from t = 0."""
    plant = CranePlant(P)
    h, n = 1e-3, 3000
    t = np.arange(1, n + 1) * h
    alpha, lag = np.empty(n), np.empty(n)
    for i in range(n):
        plant.step(h, 1.0, 0.0, 0.0)
        o = plant.outputs()
        alpha[i], lag[i] = o.alpha, o.x_t - o.x_load
    ax.plot(t, np.degrees(alpha), label="alpha [deg]")
    ax.plot(t, lag * 1e3, label="x_t - x_load [mm]")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_title("reference plant, u_x = +1 V step", fontsize=9)
    ax.legend(fontsize=8)


def main() -> Path:
    """Write the figure; return its path."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6), gridspec_kw={"width_ratios": [1, 1, 0.9]})
    side_view(axes[0], "x", math.radians(20))
    side_view(axes[1], "y", math.radians(20))
    step_response(axes[2])
    fig.suptitle(
        "Frames and signs: x_load = x_t - L sin(alpha) cos(beta), "
        "y_load = y_t - L sin(beta), z_load = H - L cos(alpha) cos(beta) - load_height/2",
        fontsize=10,
    )
    fig.tight_layout()
    out = HERE / "frames_and_signs.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main())
