"""Obstacle layouts and their feasibility on the true map (SI units).

A :class:`Layout` is what a transport run needs to know about its world: the
workspace, the load's start and goal (centre of the load's bottom face) and
the floor-standing boxes. :func:`feasibility` answers whether a collision-free
route exists that keeps the planner's safety margin to every box, and how
narrow its narrowest passage is.

Why the check is two-dimensional
--------------------------------
The planner (:class:`~crane_cosim.crane_components.planner.SrinivasPlanner`, and the
coarse search of :mod:`crane_cosim.crane_components.search`) measures clearance as the
gap between the load column (a vertical cylinder of radius ``R`` and height
``h``) and each box, and moves the load inside its reachable box
``[R, X - R] x [R, Y - R] x [0, z_top]`` (the workspace walls bound the load
column; ``z_top`` is ``Z - h``, the load's top at the ceiling, unless the
hoist's shortest rope ``L_min`` stops it lower; for the paper's crane the rope
would allow 0.55 m). The gap to a box
is the Euclidean distance from the load's bottom-face centre to the convex set
"footprint widened by ``R``, from ``-h`` to the box top", so

* for a fixed ``(x, y)`` it never decreases as the load rises (the boxes stand
  on the floor): the highest point ``z_top = Z - h`` has the largest gap, and
  the vertical segment from any free point up to ``z_top`` stays free;
* hence a route with clearance ``c`` exists between start and goal iff the
  start and the goal have clearance ``c`` and their columns are joined at
  ``z_top`` by a 2-D route with clearance ``c``: hoist up, travel at the top,
  lower onto the goal. Passing *over* a low box is exactly this route.

:func:`feasibility` therefore computes the widest 2-D route (maximin of the
clearance ``C(x, y)`` at ``z_top``) on a lattice of spacing ``step`` over the
reachable box (8-neighbour, :func:`scipy.sparse.csgraph.minimum_spanning_tree`
on reversed weights: the widest route between two nodes runs along the
maximum spanning tree). The lattice value ``c_node`` is exact at the nodes;
the straight edges between nodes can come closer to a box corner, but never
below ``sqrt(c_node^2 - l^2)`` (``l`` = half the longest edge; the distance
to a convex set along a segment), which is what the check certifies. Any
continuous route of clearance ``c`` snaps to a lattice route of node clearance
``c - step / sqrt(2)``, so the reported narrowest passage is within
``step / sqrt(2)`` of the true one (3.5 mm at the default 5 mm step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from .errors import ParameterError
from .geometry import Box, Workspace, boxes_array
from .params import DEFAULT_PARAMETERS, CraneParameters
from .search import load_gap

__all__ = ["Feasibility", "Layout", "feasibility", "planner_clearance", "route_feasibility"]


def _vec3(name: str, v: Sequence[float]) -> tuple[float, float, float]:
    t = tuple(float(c) for c in v)
    if len(t) != 3 or not all(math.isfinite(c) for c in t):
        raise ParameterError(name, v, "must be a finite (x, y, z) [m]")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class Layout:
    """A transport world: workspace, start, goal and floor-standing boxes (SI).

    Parameters
    ----------
    boxes : sequence of Box
        The true obstacles [m]; each lies inside the workspace.
    start, goal : tuple of float
        Start and goal of the load's bottom-face centre ``(x, y, z)`` [m].
    workspace : Workspace
        Default: the paper's 1.2 x 0.75 x 0.35 m.
    name : str
        A label (family and seed, or the file it came from).

    Raises
    ------
    ParameterError
        A box outside the workspace, or the load column at the start or the goal
        overlapping a box (the load column: radius and height of
        :data:`~crane_cosim.crane_components.params.DEFAULT_PARAMETERS`).
    """

    boxes: tuple[Box, ...]
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    workspace: Workspace = field(default_factory=Workspace)
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "boxes", tuple(self.boxes))
        object.__setattr__(self, "start", _vec3("start", self.start))
        object.__setattr__(self, "goal", _vec3("goal", self.goal))
        for k, b in enumerate(self.boxes):
            if not isinstance(b, Box):
                raise ParameterError(f"boxes[{k}]", b, "must be a Box")
            try:
                b.check_inside(self.workspace)
            except ParameterError as e:
                raise ParameterError(f"boxes[{k}].{e.name}", e.value, e.reason) from None
        R, h = DEFAULT_PARAMETERS.load_radius, DEFAULT_PARAMETERS.load_height
        lo, hi = boxes_array(self.boxes)
        for which in ("start", "goal"):
            p = np.asarray(getattr(self, which))
            if not self.workspace.contains(p):
                raise ParameterError(which, tuple(p), "outside the workspace")
            if lo.shape[0]:
                per = np.array(
                    [
                        load_gap(p[None, :], lo[k : k + 1], hi[k : k + 1], R, h)[0]
                        for k in range(lo.shape[0])
                    ]
                )
                if np.min(per) < 0.0:
                    k = int(np.argmin(per))
                    raise ParameterError(
                        which, tuple(p), f"the load column there overlaps boxes[{k}]"
                    )


def planner_clearance(params: CraneParameters = DEFAULT_PARAMETERS) -> float:
    """The safety margin of today's planner (:meth:`PlannerConfig.margin`) [m].

    Swing chord of the longest rope at 2 degrees + tracking + sensor margin:
    42.7 mm for the paper's crane. Every route the planner takes keeps at least
    this gap between the load column and each box.

    Parameters
    ----------
    params : CraneParameters
        The crane whose rope length and load size set the margin.

    Returns
    -------
    float
        The margin beyond the load radius [m].
    """
    from .planner import PlannerConfig

    return PlannerConfig().margin(params)


@dataclass(frozen=True)
class Feasibility:
    """Result of :func:`feasibility` (all lengths in metres).

    Parameters
    ----------
    feasible : bool
        A route exists whose every point keeps ``needed`` to every box
        (certified: ``clearance_certified >= needed``).
    clearance : float
        Narrowest passage: the largest clearance (load column to the nearest
        box, beyond the load's radius) that some route keeps everywhere
        (lattice value, within ``resolution`` of the true one; ``inf`` without
        boxes; 0 when start or goal is inside a box's reach).
    clearance_certified : float
        A lower bound on the clearance of the lattice route's straight edges.
    needed : float
        The clearance asked for (the planner's margin by default).
    resolution : float
        ``step / sqrt(2)``: how far the lattice value may lie below the truth.
    where : tuple of float or None
        ``(x, y, z)`` of the narrowest point of the route (None: no boxes).
    limited_by : str
        ``"start"``, ``"goal"`` or ``"passage"``: what sets ``clearance``.
    wall_margin, top_margin : float
        The clearance of the load's edge to the side walls and the travel height
        below the load's highest position the check was made with.
    """

    feasible: bool
    clearance: float
    clearance_certified: float
    needed: float
    resolution: float
    where: tuple[float, float, float] | None
    limited_by: str
    wall_margin: float = 0.0
    top_margin: float = 0.0

    @property
    def spare(self) -> float:
        """``clearance - needed`` [m] (negative: infeasible)."""
        return self.clearance - self.needed


def _widest_route(c: np.ndarray, s: int, g: int, nx: int, ny: int) -> tuple[float, int]:
    """Maximin node value over 8-connected routes between nodes s and g; its arg node."""
    idx = np.arange(nx * ny).reshape(nx, ny)
    cc = c.reshape(nx, ny)
    rows, cols, w = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
        b = (slice(di, nx), slice(max(0, dj), ny + min(0, dj)))
        rows.append(idx[a].ravel())
        cols.append(idx[b].ravel())
        w.append(np.minimum(cc[a], cc[b]).ravel())
    r = np.concatenate(rows)
    q = np.concatenate(cols)
    ww = np.concatenate(w)
    top = float(np.max(ww)) + 1.0
    graph = scipy.sparse.coo_matrix((top - ww, (r, q)), shape=(nx * ny, nx * ny)).tocsr()
    tree = scipy.sparse.csgraph.minimum_spanning_tree(graph)
    _, pred = scipy.sparse.csgraph.breadth_first_order(
        tree, s, directed=False, return_predecessors=True
    )
    if g != s and pred[g] < 0:
        return -math.inf, g
    k, best, arg = g, float(c[g]), g
    while k != s:
        k = int(pred[k])
        if c[k] < best:
            best, arg = float(c[k]), k
    return best, arg


def feasibility(
    layout: Layout,
    needed: float | None = None,
    params: CraneParameters = DEFAULT_PARAMETERS,
    step: float = 0.005,
    wall_margin: float = 0.0,
    top_margin: float = 0.0,
) -> Feasibility:
    """Narrowest passage of the best route on the true map, against ``needed``.

    Parameters
    ----------
    layout : Layout
        The true world.
    needed : float, optional
        Clearance the route must keep beyond the load's radius [m]; default:
        :func:`planner_clearance` (42.7 mm).
    params : CraneParameters
        Load radius and height [m].
    step : float
        Lattice spacing in X-Y [m] (see the module docstring for its error).
    wall_margin : float
        Clearance the load's edge must keep to the workspace's side walls [m]
        (default 0: the load may touch them). The route mode keeps
        :meth:`RouteConfig.wall_clearance` (32.7 mm for the paper's crane).
    top_margin : float
        How far below its highest position the load travels [m] (default 0; the
        route mode keeps ``RouteConfig.top_margin``, 10 mm).

    Returns
    -------
    Feasibility
    """
    need = planner_clearance(params) if needed is None else float(needed)
    if not (math.isfinite(step) and step > 0.0):
        raise ParameterError("step", step, "must be > 0 [m]")
    for name, v in (("wall_margin", wall_margin), ("top_margin", top_margin)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ParameterError(name, v, "must be >= 0 [m]")
    margins = (float(wall_margin), float(top_margin))
    R, h = params.load_radius, params.load_height
    ws = layout.workspace
    # the load's highest bottom: its top at the ceiling, or the hoist's shortest rope
    # (load centre at suspension height - L_min), whichever is lower
    z_top = min(ws.z_size - h, params.suspension_height - params.L_min - 0.5 * h) - top_margin
    res = step / math.sqrt(2.0)
    lo, hi = boxes_array(layout.boxes)
    start = np.asarray(layout.start, dtype=float)
    goal = np.asarray(layout.goal, dtype=float)
    if lo.shape[0] == 0:
        return Feasibility(True, math.inf, math.inf, need, res, None, "passage", *margins)
    gs = float(load_gap(start[None, :], lo, hi, R, h)[0])
    gg = float(load_gap(goal[None, :], lo, hi, R, h)[0])
    # the load axis keeps R + wall_margin from the side walls
    e = R + margins[0]
    if 2.0 * e >= min(ws.x_size, ws.y_size):
        return Feasibility(False, 0.0, -math.inf, need, res, None, "passage", *margins)
    xs = np.linspace(e, ws.x_size - e, max(2, round((ws.x_size - 2 * e) / step) + 1))
    ys = np.linspace(e, ws.y_size - e, max(2, round((ws.y_size - 2 * e) / step) + 1))
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z_top)])
    c = np.concatenate(
        [load_gap(pts[k : k + 20000], lo, hi, R, h) for k in range(0, len(pts), 20000)]
    )
    nx, ny = xs.size, ys.size

    def node(p: np.ndarray) -> int:
        i = int(np.clip(round((p[0] - e) / (xs[1] - xs[0])), 0, nx - 1))
        j = int(np.clip(round((p[1] - e) / (ys[1] - ys[0])), 0, ny - 1))
        return i * ny + j

    # start and goal join the lattice at their nearest nodes (at z_top); a start or
    # goal off the lattice counts with the smaller of its own and its node's value
    s, g = node(start), node(goal)
    for k, p in ((s, start), (g, goal)):
        c[k] = min(c[k], float(load_gap(np.array([[p[0], p[1], z_top]]), lo, hi, R, h)[0]))
    route, arg = _widest_route(c, s, g, nx, ny)
    half = 0.5 * math.hypot(xs[1] - xs[0], ys[1] - ys[0])
    certified = math.sqrt(route * route - half * half) if route > half else -math.inf
    where = (float(pts[arg, 0]), float(pts[arg, 1]), z_top)
    limited, value = "passage", route
    if gs <= value + 1e-12:
        limited, value, where = "start", gs, layout.start
    if gg <= value + 1e-12 and gg < gs:
        limited, value, where = "goal", gg, layout.goal
    cert = min(certified, gs, gg)
    return Feasibility(
        bool(cert >= need), max(value, 0.0), cert, need, res, tuple(where), limited, *margins
    )


def route_feasibility(
    layout: Layout, needed: float | None = None, params: CraneParameters = DEFAULT_PARAMETERS
) -> Feasibility:
    """:func:`feasibility` with the route mode's margins (``RouteConfig()``): its
    clearance to every box (or ``needed``), its clearance of the load's edge to
    the side walls and its travel ``top_margin`` below the load's highest position.

    Parameters
    ----------
    layout : Layout
        The true world.
    needed : float, optional
        Clearance beyond the load's radius [m]; default ``RouteConfig().margin()``
        (42.7 mm for the paper's crane).
    params : CraneParameters
        The crane.

    Returns
    -------
    Feasibility
    """
    from .route_config import RouteConfig

    cfg = RouteConfig()
    need = cfg.margin(params) if needed is None else float(needed)
    wall = cfg.wall_clearance(params)
    return feasibility(layout, need, params, wall_margin=wall, top_margin=cfg.top_margin)
