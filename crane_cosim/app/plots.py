"""Figures of a crane run in the manner of the paper's Figs. 8-14.

X-Y and X-Z paths with the obstacles, the planned reference and the next
positions; swing angles alpha (X) and beta (Y) over time. Axes in mm and
degrees, as the paper draws them (the data stay SI until here).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from crane_cosim.master.outdir import atomic_target

from .summary import TransportLayout

__all__ = ["PLOT_FILES", "plot_run", "save_figure"]

#: The files :func:`plot_run` writes.
PLOT_FILES = ("path_xy.png", "path_xz.png", "swing.png")


def save_figure(fig: object, path: Path, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG atomically (temporary file, then rename).

    Raises
    ------
    OutputError
        The file could not be written (disk full, permission, read-only).
    """
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")  # type: ignore[attr-defined]
    return Path(path)


def _series(cols: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    return np.asarray(cols[name]) if name in cols else None


def plot_run(
    cols: Mapping[str, np.ndarray],
    layout: TransportLayout,
    out_dir: Path,
    title: str = "",
    plant: str = "plant",
    controller: str = "controller",
    planner: str = "planner",
) -> list[Path]:
    """Write ``path_xy.png``, ``path_xz.png`` and ``swing.png`` into ``out_dir``.

    Parameters
    ----------
    cols : mapping
        Recorded signals (``time`` and ``<instance>.<variable>``), SI units.
    layout : TransportLayout
        Goal and obstacles to draw.
    out_dir : Path
        Folder for the PNG files.
    title : str
        Figure title prefix (e.g. the scenario name).

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    out_dir = Path(out_dir)
    mm = 1e3
    t = np.asarray(cols["time"])
    xl, yl, zl = (_series(cols, f"{plant}.{v}") for v in ("x_load", "y_load", "z_load"))
    xr, yr, zr = (_series(cols, f"{controller}.{v}") for v in ("x_r", "y_r", "z_r"))
    xn, yn, zn = (_series(cols, f"{planner}.{v}") for v in ("x_n", "y_n", "z_n"))
    written: list[Path] = []

    for plane, (a_l, b_l, a_r, b_r, a_n, b_n, blabel) in {
        "xy": (xl, yl, xr, yr, xn, yn, "Y [mm]"),
        "xz": (xl, zl, xr, zr, xn, zn, "Z [mm]"),
    }.items():
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for i, box in enumerate(layout.boxes):
            if plane == "xy":
                rect = (
                    box.x_min * mm,
                    box.y_min * mm,
                    (box.x_max - box.x_min) * mm,
                    (box.y_max - box.y_min) * mm,
                )
            else:
                rect = (box.x_min * mm, 0.0, (box.x_max - box.x_min) * mm, box.height * mm)
            ax.add_patch(
                Rectangle(
                    rect[:2],
                    rect[2],
                    rect[3],
                    color="0.6",
                    alpha=0.6,
                    label="obstacle" if i == 0 else None,
                )
            )
        if a_r is not None and b_r is not None:
            ax.plot(a_r * mm, b_r * mm, "--", color="tab:orange", lw=1.2, label="reference")
        if a_n is not None and b_n is not None:
            pts = np.unique(np.column_stack([a_n, b_n]), axis=0)
            ax.plot(
                pts[:, 0] * mm, pts[:, 1] * mm, ".", color="tab:green", ms=4, label="next positions"
            )
        if a_l is not None and b_l is not None:
            ax.plot(a_l * mm, b_l * mm, color="tab:blue", lw=1.5, label="load")
            ax.plot(a_l[0] * mm, b_l[0] * mm, "ko", ms=5)
            ax.annotate("S", (a_l[0] * mm, b_l[0] * mm), textcoords="offset points", xytext=(4, 4))
        gz = layout.goal[1] if plane == "xy" else layout.goal[2]
        ax.plot(layout.goal[0] * mm, gz * mm, "r*", ms=10, label="goal")
        ax.set_xlabel("X [mm]")
        ax.set_ylabel(blabel)
        ax.set_xlim(0, 1200)
        ax.set_ylim(0, 750 if plane == "xy" else 350)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{title} path ({plane.upper()} surface)".strip())
        path = out_dir / f"path_{plane}.png"
        fig.tight_layout()
        save_figure(fig, path)
        plt.close(fig)
        written.append(path)

    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ax, var, label in ((axes[0], "alpha", "X swing α"), (axes[1], "beta", "Y swing β")):
        s = _series(cols, f"{plant}.{var}")
        if s is not None:
            ax.plot(t, np.degrees(s), lw=1.0)
        ax.set_ylabel(f"{label} [deg]")
        ax.grid(True, alpha=0.3)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{title} object swing".strip())
    fig.tight_layout()
    path = out_dir / "swing.png"
    save_figure(fig, path)
    plt.close(fig)
    written.append(path)
    return written
