"""Workspace, flat-topped box obstacles and the geometry on them (SI units).

World frame: x along the girder travel, y along the cart travel, z up from
the floor; the workspace is the box ``[0, x_size] x [0, y_size] x [0, z_size]``.
Obstacles are axis-aligned boxes standing on the floor (flat tops, paper §2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import finite, nonnegative, positive
from .errors import ParameterError

__all__ = [
    "Box",
    "Workspace",
    "boxes_array",
    "cylinder_box_clearance",
    "point_box_distance",
    "ray_cast",
]


@dataclass(frozen=True)
class Workspace:
    """The transfer space (paper §5.1: 1.2 x 0.75 x 0.35 m).

    Parameters
    ----------
    x_size, y_size, z_size : float
        Extent along x, y and z [m], from the origin.
    """

    x_size: float = 1.2
    y_size: float = 0.75
    z_size: float = 0.35

    def __post_init__(self) -> None:
        for name in ("x_size", "y_size", "z_size"):
            positive(name, getattr(self, name))

    def contains(self, p: np.ndarray, tol: float = 1e-12) -> bool:
        """True if point ``p`` [m] lies inside the workspace (boundary included)."""
        x, y, z = (float(c) for c in p)
        return (
            -tol <= x <= self.x_size + tol
            and -tol <= y <= self.y_size + tol
            and -tol <= z <= self.z_size + tol
        )


@dataclass(frozen=True)
class Box:
    """A flat-topped obstacle: ``[x_min, x_max] x [y_min, y_max] x [0, height]`` [m].

    Parameters
    ----------
    x_min, x_max, y_min, y_max : float
        Footprint on the floor [m].
    height : float
        Height of the flat top above the floor [m].
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    height: float

    def __post_init__(self) -> None:
        for name in ("x_min", "x_max", "y_min", "y_max"):
            finite(name, getattr(self, name))
        nonnegative("height", self.height)
        if self.x_max <= self.x_min:
            raise ParameterError("x_max", self.x_max, f"must be > x_min = {self.x_min}")
        if self.y_max <= self.y_min:
            raise ParameterError("y_max", self.y_max, f"must be > y_min = {self.y_min}")

    def check_inside(self, ws: Workspace) -> None:
        """Raise :class:`ParameterError` unless the box lies inside workspace ``ws``."""
        if self.x_min < 0 or self.x_max > ws.x_size:
            raise ParameterError("obstacle.x", (self.x_min, self.x_max), "outside the workspace")
        if self.y_min < 0 or self.y_max > ws.y_size:
            raise ParameterError("obstacle.y", (self.y_min, self.y_max), "outside the workspace")
        if self.height > ws.z_size:
            raise ParameterError("obstacle.height", self.height, "above the workspace")

    @property
    def lower(self) -> np.ndarray:
        """Lower corner ``(x_min, y_min, 0)`` [m]."""
        return np.array([self.x_min, self.y_min, 0.0])

    @property
    def upper(self) -> np.ndarray:
        """Upper corner ``(x_max, y_max, height)`` [m]."""
        return np.array([self.x_max, self.y_max, self.height])


def boxes_array(boxes: list[Box] | tuple[Box, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Stack boxes into ``(lower, upper)`` arrays of shape (n, 3) [m]."""
    if not boxes:
        return np.zeros((0, 3)), np.zeros((0, 3))
    lo = np.array([b.lower for b in boxes])
    hi = np.array([b.upper for b in boxes])
    return lo, hi


def point_box_distance(p: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Euclidean distance from point ``p`` to each box (0 inside) [m].

    Parameters
    ----------
    p : ndarray, shape (3,)
        The point [m].
    lower, upper : ndarray, shape (n, 3)
        Box corners [m].

    Returns
    -------
    ndarray, shape (n,)
    """
    d = np.maximum(np.maximum(lower - p, p - upper), 0.0)
    return np.sqrt(np.einsum("ij,ij->i", d, d))


def cylinder_box_clearance(
    bottom_centre: np.ndarray, radius: float, height: float, box: Box
) -> float:
    """Gap between a vertical cylinder (the load) and a box [m], negative if they overlap.

    The gap is exact where the cylinder is beside or above the box: the
    horizontal distance from the axis to the footprint minus the radius,
    combined with the vertical gap. Where both overlap, the return value is
    minus the smaller penetration depth (horizontal or vertical).

    Parameters
    ----------
    bottom_centre : ndarray, shape (3,)
        Centre of the cylinder's bottom face [m].
    radius, height : float
        Cylinder radius and height [m].
    box : Box
        The obstacle.
    """
    cx, cy, cz = (float(c) for c in bottom_centre)
    dx = max(box.x_min - cx, cx - box.x_max, 0.0)
    dy = max(box.y_min - cy, cy - box.y_max, 0.0)
    horiz = math.hypot(dx, dy) - radius  # > 0: beside the footprint
    # vertical gap between [cz, cz + height] and [0, box.height]
    vert = max(cz - box.height, 0.0 - (cz + height))
    if horiz > 0.0 and vert > 0.0:
        return math.hypot(horiz, vert)
    if horiz > 0.0 or vert > 0.0:
        return max(horiz, vert)
    # overlap: horizontal penetration depth (distance from axis into footprint)
    if dx == 0.0 and dy == 0.0:
        pen_h = radius + min(cx - box.x_min, box.x_max - cx, cy - box.y_min, box.y_max - cy)
    else:
        pen_h = -horiz
    return -min(pen_h, -vert)


def ray_cast(
    origin: np.ndarray,
    direction: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    floor: bool = True,
) -> float:
    """Distance along a ray to the first box surface or the floor [m] (``inf`` if none).

    Slab method on axis-aligned boxes. A ray that starts inside a box returns 0.

    Parameters
    ----------
    origin : ndarray, shape (3,)
        Ray origin [m].
    direction : ndarray, shape (3,)
        Ray direction (need not be normalised; the distance is along the unit vector).
    lower, upper : ndarray, shape (n, 3)
        Box corners [m].
    floor : bool, optional
        Also intersect the floor plane z = 0.
    """
    d = np.asarray(direction, dtype=float)
    n = float(np.linalg.norm(d))
    if n == 0.0 or not math.isfinite(n):
        raise ParameterError("direction", direction, "must be a finite non-zero vector")
    d = d / n
    o = np.asarray(origin, dtype=float)
    best = math.inf
    if floor and d[2] < 0.0 and o[2] >= 0.0:
        best = -o[2] / d[2]
    if lower.shape[0]:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            inv = 1.0 / d
            t1 = (lower - o) * inv
            t2 = (upper - o) * inv
        # a zero direction component: inside the slab -> (-inf, inf), outside -> empty
        # (entry at +inf: the min/max below must not turn (inf, -inf) into (-inf, inf))
        zero = d == 0.0
        if np.any(zero):
            inside = (o >= lower) & (o <= upper)
            t1 = np.where(zero, np.where(inside, -np.inf, np.inf), t1)
            t2 = np.where(zero, np.inf, t2)
        tmin = np.max(np.minimum(t1, t2), axis=1)
        tmax = np.min(np.maximum(t1, t2), axis=1)
        hit = tmax >= np.maximum(tmin, 0.0)
        if np.any(hit):
            best = min(best, float(np.min(np.maximum(tmin[hit], 0.0))))
    return best
