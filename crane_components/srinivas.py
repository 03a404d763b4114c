"""Geometry of the Srinivas step (paper §3): the known-map grid, the load clearance, eqs. (1)-(9).

Free functions of :mod:`crane_components.planner` (also importable from there):
the load column's gap to each obstacle column (the feasible sphere's radius
before the margin), the objective of eq. (1) and the direction of
eqs. (5)-(8). ``docs/model/planner.md`` documents them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import InputError, ParameterError
from .geometry import Box, Workspace
from .grid import FREE, OCCUPIED, HeightGrid

__all__ = [
    "grid_from_boxes",
    "load_clearance",
    "load_gaps",
    "srinivas_direction",
    "srinivas_objective",
]


def grid_from_boxes(
    boxes: Sequence[Box], workspace: Workspace | None = None, cell: float = 0.05
) -> HeightGrid:
    """Rasterise box obstacles into a fully known :class:`HeightGrid`.

    A cell is ``OCCUPIED`` when a box overlaps its footprint with positive area
    (conservative: the columns contain the boxes); its height is the highest
    such box. Every other cell is ``FREE``. This is the "fully known map" mode.

    Parameters
    ----------
    boxes : sequence of Box
        The obstacles [m]; each must lie inside the workspace.
    workspace : Workspace, optional
        Defaults to the paper's 1.2 x 0.75 x 0.35 m.
    cell : float, optional
        Cell edge [m].
    """
    grid = HeightGrid(workspace, cell)
    grid.state[:] = FREE
    for k, b in enumerate(boxes):
        if not isinstance(b, Box):
            raise ParameterError(f"boxes[{k}]", b, "must be a Box")
        b.check_inside(grid.workspace)
        i0 = max(0, math.floor(b.x_min / grid.cell + 1e-9))
        i1 = min(grid.nx, math.ceil(b.x_max / grid.cell - 1e-9))
        j0 = max(0, math.floor(b.y_min / grid.cell + 1e-9))
        j1 = min(grid.ny, math.ceil(b.y_max / grid.cell - 1e-9))
        if i1 <= i0 or j1 <= j0:
            continue
        sub_h = grid.height[i0:i1, j0:j1]
        grid.height[i0:i1, j0:j1] = np.maximum(sub_h, b.height)
        grid.state[i0:i1, j0:j1] = OCCUPIED
    return grid


def load_clearance(
    T: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gap between the load column and each box [m], and the separation directions.

    The load is the vertical cylinder of ``radius`` and ``height`` whose bottom
    face is centred at ``T``. Where the two are apart the gap is their exact
    Euclidean distance (disc-to-rectangle distance combined with the vertical
    gap) and the direction is the unit vector from the box's nearest point to
    the load's nearest point; moving the load by ``s`` keeps its gap to that
    box at least ``gap + s . n`` (supporting half-space of a convex set). Where
    they overlap the gap is some value <= 0 (not a penetration depth).

    Parameters
    ----------
    T : ndarray, shape (3,)
        Centre of the load's bottom face [m].
    lower, upper : ndarray, shape (n, 3)
        Box corners [m].
    radius, height : float
        Load radius and height [m].

    Returns
    -------
    gap : ndarray, shape (n,)
        [m]
    normal : ndarray, shape (n, 3)
        Unit separation directions, obstacle -> load.
    """
    ex, ey, rho, horiz, above, below, vert, gap = _gap_terms(T, lower, upper, radius, height)
    # separation vector: horizontal part along (ex, ey), vertical part up or down
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(rho > 0.0, ex / rho, 0.0)
        uy = np.where(rho > 0.0, ey / rho, 0.0)
    h_part = np.where(horiz > 0.0, horiz, 0.0)
    v_sign = np.where(above >= below, 1.0, -1.0)
    v_part = np.where(vert > 0.0, vert, 0.0) * v_sign
    # overlapping pairs: push sideways if the axis is off the footprint, else up
    overlap = (horiz <= 0.0) & (vert <= 0.0)
    h_part = np.where(overlap & (rho > 0.0), 1.0, h_part)
    v_part = np.where(overlap & (rho == 0.0), 1.0, v_part)
    n = np.column_stack([h_part * ux, h_part * uy, v_part])
    nn = np.hypot(np.hypot(n[:, 0], n[:, 1]), n[:, 2])  # no underflow for tiny gaps
    n = n / np.where(nn > 0.0, nn, 1.0)[:, None]
    return gap, n


def load_gaps(
    T: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, height: float
) -> np.ndarray:
    """The gaps of :func:`load_clearance` alone [m], shape (n,) (no separation directions).

    Parameters
    ----------
    T : ndarray
        The load's reference point (x, y, z) [m].
    lower, upper : ndarray
        The boxes' lower and upper corners, shape (n, 3) [m].
    radius : float
        The load's radius [m].
    height : float
        The load's height [m].
    """
    return _gap_terms(T, lower, upper, radius, height)[-1]


def _gap_terms(
    T: np.ndarray, lower: np.ndarray, upper: np.ndarray, radius: float, height: float
) -> tuple[np.ndarray, ...]:
    cx, cy, cz = float(T[0]), float(T[1]), float(T[2])
    ex = np.where(cx > upper[:, 0], cx - upper[:, 0], np.minimum(cx - lower[:, 0], 0.0))
    ey = np.where(cy > upper[:, 1], cy - upper[:, 1], np.minimum(cy - lower[:, 1], 0.0))
    rho = np.hypot(ex, ey)
    horiz = rho - radius
    above = cz - upper[:, 2]
    below = lower[:, 2] - (cz + height)
    vert = np.maximum(above, below)
    both = (horiz > 0.0) & (vert > 0.0)
    gap = np.where(both, np.hypot(horiz, vert), np.maximum(horiz, vert))
    return ex, ey, rho, horiz, above, below, vert, gap


def srinivas_objective(
    N: np.ndarray,
    G: np.ndarray,
    O: np.ndarray,  # noqa: E741  (paper notation)
    P_o: float,
) -> np.ndarray:
    """Objective of eq. (1), ``F = D_gn^2 - P_o D_on^2`` [m^2], at points N.

    Parameters
    ----------
    N : ndarray, shape (3,) or (n, 3)
        Candidate next positions [m].
    G, O : ndarray, shape (3,)
        Goal and obstacle point [m].
    P_o : float
        Weight of eq. (9) (dimensionless).
    """
    N = np.asarray(N, dtype=float)
    dg = N - G
    do = N - O
    return np.sum(dg * dg, axis=-1) - P_o * np.sum(do * do, axis=-1)


def srinivas_direction(
    T: np.ndarray,
    G: np.ndarray,
    O: np.ndarray | None,  # noqa: E741  (paper notation)
    C_o: float,
) -> tuple[np.ndarray, float]:
    """The vector ``d`` of eqs. (5)-(8) and ``P_o`` of eq. (9).

    ``d = (G - T) - P_o (O - T)`` with ``P_o = C_o / |O - T|``; ``P_o = 0`` and
    ``d = G - T`` when ``O`` is None. ``NP = T + r d/|d|`` minimises eq. (1) on
    the sphere of radius r around T.

    Parameters
    ----------
    T, G : ndarray, shape (3,)
        Reference point of the load and the goal [m].
    O : ndarray, shape (3,), or None
        Obstacle point [m]; must differ from T.
    C_o : float
        Coefficient of eq. (9) [m].

    Returns
    -------
    d : ndarray, shape (3,)
        [m]
    P_o : float
        Dimensionless weight.
    """
    T = np.asarray(T, dtype=float)
    d = np.asarray(G, dtype=float) - T
    if O is None:
        return d, 0.0
    v = np.asarray(O, dtype=float) - T
    D_ot = math.sqrt(float(v @ v))
    if D_ot == 0.0:
        raise InputError("O", O, "obstacle point coincides with the load (D_ot = 0)")
    P_o = C_o / D_ot
    return d - P_o * v, P_o
