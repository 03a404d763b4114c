"""Height grid of recognised obstacles: 0.05 m cells over the workspace (paper §2).

Each cell holds a state (``UNKNOWN``, ``FREE`` or ``OCCUPIED``) and a
recognised top height [m]. Obstacles have flat tops, so an occupied cell is a
column ``[cell footprint] x [0, height]``. Unknown cells are kept apart from
free ones; a planner decides how to treat them. Each cell also carries a
``bound``: the lowest height at which the sensor saw free space over it, i.e.
the tallest an obstacle there can be without having been seen (``inf``: no
information). The guarded planner policy (``PlannerConfig.unknown_policy = 1``)
treats an unknown cell as a column of that height.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import positive
from .errors import ParameterError
from .geometry import Workspace

__all__ = ["FREE", "MAX_GRID_CELLS", "OCCUPIED", "UNKNOWN", "HeightGrid", "check_grid_size"]

UNKNOWN: int = 0
FREE: int = 1
OCCUPIED: int = 2


#: Default bound of the number of grid cells (the PathPlanner FMU's ``max_grid_cells``).
MAX_GRID_CELLS = 1_000_000
#: Memory of one cell of a grid and its per-cell geometry [bytes] (state, height, bound, corners).
GRID_BYTES_PER_CELL = 80


def check_grid_size(workspace: Workspace, cell: float, max_cells: float = MAX_GRID_CELLS) -> int:
    """Number of cells of the grid over ``workspace`` with edge ``cell``, if within ``max_cells``.

    Checked before anything is allocated: a cell of 0.1 mm over the paper's
    workspace is 9e7 cells, gigabytes of arrays.

    Parameters
    ----------
    workspace : Workspace
        The transfer space [m].
    cell : float
        Cell edge [m], > 0.
    max_cells : float
        The bound (``inf``: none).

    Returns
    -------
    int
        ``nx * ny``.

    Raises
    ------
    ParameterError
        ``cell`` not finite and > 0, or the grid larger than ``max_cells`` (the
        message names the cells, the memory and the bound).
    """
    c = positive("cell", cell)
    nx, ny = workspace.x_size / c, workspace.y_size / c  # floats: inf rather than overflow
    n = max(1.0, nx) * max(1.0, ny)
    if not n <= max_cells:
        mb = n * GRID_BYTES_PER_CELL / 1e6
        raise ParameterError(
            "cell",
            c,
            f"the grid over the {workspace.x_size:g} x {workspace.y_size:g} m workspace would "
            f"have {n:.3g} cells (about {mb:.3g} MB), more than max_grid_cells = {max_cells:.0f}",
        )
    return max(1, math.ceil(nx - 1e-9)) * max(1, math.ceil(ny - 1e-9))


class HeightGrid:
    """Occupancy and height of the workspace in square cells.

    Parameters
    ----------
    workspace : Workspace, optional
        The transfer space; defaults to the paper's 1.2 x 0.75 x 0.35 m.
    cell : float, optional
        Cell edge [m] (paper: 0.05 m, giving 24 x 15 cells).

    Attributes
    ----------
    state : ndarray of int8, shape (nx, ny)
        ``UNKNOWN``, ``FREE`` or ``OCCUPIED`` per cell.
    height : ndarray of float, shape (nx, ny)
        Recognised top height per cell [m]; 0 for free and unknown cells.
    bound : ndarray of float, shape (nx, ny)
        Upper bound of an unseen obstacle's top per cell [m]: the lowest free
        sensor ray recorded over the cell (``inf``: none; the obstacle recognizer
        fills it in). Meaningful for unknown cells.
    """

    def __init__(self, workspace: Workspace | None = None, cell: float = 0.05) -> None:
        self.workspace = workspace or Workspace()
        self.cell = positive("cell", cell)
        self.nx = max(1, math.ceil(self.workspace.x_size / self.cell - 1e-9))
        self.ny = max(1, math.ceil(self.workspace.y_size / self.cell - 1e-9))
        self.state = np.zeros((self.nx, self.ny), dtype=np.int8)
        self.height = np.zeros((self.nx, self.ny), dtype=float)
        self.bound = np.full((self.nx, self.ny), np.inf)
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        self._lo = np.stack(
            [ix.ravel() * self.cell, iy.ravel() * self.cell, np.zeros(ix.size)], axis=1
        )
        self._hi_xy = np.stack(
            [
                np.minimum((ix.ravel() + 1) * self.cell, self.workspace.x_size),
                np.minimum((iy.ravel() + 1) * self.cell, self.workspace.y_size),
            ],
            axis=1,
        )

    def copy(self) -> HeightGrid:
        """Return an independent copy."""
        g = HeightGrid(self.workspace, self.cell)
        g.state[:] = self.state
        g.height[:] = self.height
        g.bound[:] = self.bound
        return g

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """Indices ``(i, j)`` of the cell holding ``(x, y)`` [m], or None outside."""
        if not (0.0 <= x <= self.workspace.x_size and 0.0 <= y <= self.workspace.y_size):
            return None
        i = min(int(x / self.cell), self.nx - 1)
        j = min(int(y / self.cell), self.ny - 1)
        return i, j

    def cell_centre(self, i: int, j: int) -> tuple[float, float]:
        """Centre ``(x, y)`` of cell ``(i, j)`` [m]."""
        return (i + 0.5) * self.cell, (j + 0.5) * self.cell

    def occupied_columns(
        self, unknown_as_height: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Occupied cells as boxes ``(lower, upper)``, arrays of shape (n, 3) [m].

        Parameters
        ----------
        unknown_as_height : float, optional
            If given, unknown cells are included as columns of this height [m]
            (a pessimistic planner treats the unknown as obstacle).
        """
        h = self.height.ravel()
        st = self.state.ravel()
        mask = st == OCCUPIED
        heights = h.copy()
        if unknown_as_height is not None:
            unk = st == UNKNOWN
            heights = np.where(unk, unknown_as_height, heights)
            mask = mask | unk
        lo = self._lo[mask]
        hi = np.column_stack([self._hi_xy[mask], heights[mask]])
        return lo, hi

    def nearest_obstacle(
        self, p: np.ndarray, unknown_as_height: float | None = None
    ) -> tuple[np.ndarray | None, float]:
        """Nearest point of the recognised obstacle volume to ``p``, and its distance [m].

        Returns ``(None, inf)`` when no cell is occupied.
        """
        lo, hi = self.occupied_columns(unknown_as_height)
        if lo.shape[0] == 0:
            return None, math.inf
        p = np.asarray(p, dtype=float)
        q = np.clip(p, lo, hi)
        d2 = np.einsum("ij,ij->i", q - p, q - p)
        k = int(np.argmin(d2))
        return q[k].copy(), math.sqrt(float(d2[k]))

    def max_height(self) -> float:
        """Highest recognised top [m] (0 if nothing is occupied)."""
        occ = self.state == OCCUPIED
        return float(self.height[occ].max()) if np.any(occ) else 0.0

    def known_fraction(self) -> float:
        """Share of cells that are no longer unknown (0..1)."""
        return float(np.count_nonzero(self.state != UNKNOWN)) / self.state.size
