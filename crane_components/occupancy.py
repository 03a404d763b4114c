"""Occupancy recognition that keeps gaps open (issue 13, beyond the paper).

The paper's recognizer (:class:`crane_cosim.crane_components.recognition.ObstacleRecognizer`)
marks a whole 0.05 m cell occupied when any part of an echo's cap may lie in
it, and keeps echoes that the free evidence contradicts: gaps between
obstacles close. :class:`OccupancyRecognizer` keeps the evidence on fine cells
(``cell / fine_factor``, 1 cm by default) and treats each fine cell as the
vertical line through its centre:

* **Free volume (the cone, exactly).** By first-echo semantics the whole cone
  of a sensor is empty up to the echo range ``r`` (less ``free_margin``, the
  range error). For every fine cell the lowest point of the vertical line
  through its centre that lies inside the cone, inside the ball of radius
  ``r - free_margin`` around the sensor and inside the workspace is computed in
  closed form (the cone test is a quadratic in the height); ``ceiling`` keeps
  the lowest such height ever seen: no obstacle reaches that high at the
  centre. A reading without echo although the floor is in range is a dropout
  and is ignored (the floor always echoes).
* **Echo (first echo in the cone).** The reflector lies on the cap: the part
  of the sphere of radius ``r`` inside the cone. The cap point above a cell's
  centre has height ``p_z``; the column there reaches ``p_z`` if it is the
  reflector. Cells whose ``ceiling`` is not below ``p_z - refute_tol`` are
  candidates: their ``need`` (the smallest ``p_z`` of the surviving
  hypotheses) and ``hits`` (how many echoes named them) are updated.
* **Explaining away.** An echo whose cap meets an already occupied cell
  whose hypothesis matches the cap point there (within 2 cm plus the range
  error) is taken to come from such cells: only they are named. A surface
  once established stops spreading its echoes over the rest of the caps.
* **Refutation.** When a later free cone passes over a cell's centre lower
  than ``need - refute_tol``, no hypothesis of that cell can be the reflector:
  ``need`` and ``hits`` are cleared. Echoes the free evidence refutes entirely
  are dropped (noise, spurious echoes), never trusted "for good".
* **Occupied** = ``hits >= hits_required`` (k-of-n evidence, robust to single
  spurious echoes) and a surviving hypothesis higher than ``floor_tol``. The
  height of an occupied cell is its ceiling plus ``refute_tol`` (an upper
  bound: the free cone passed above it), at least ``need``, at most the
  workspace height; never passed over: the workspace height.

No dilation happens here: a cell is occupied only where its own centre may
hold the reflector. The configuration-space growth by the load radius and the
margins is the route planner's job (:mod:`crane_cosim.crane_components.route`). A gap
wider than the load plus its margins therefore stays open once the fan has
looked through it (tests/test_occupancy.py).

Each update looks only at the fine cells in the bounding box of each sensor's
cone (inside the workspace), vectorised over the sensors; after the cone test
only the cells whose vertical line meets a cone are carried on (one flat
array for all sensors), and only the cells a beam carves or names are written.

The route map (:meth:`OccupancyRecognizer.route_heights`) holds the confirmed
cells and the occupied cells named by at least ``route_hits`` echoes: the top
of a tall obstacle near the workspace top is never confirmed (no free cone
inside the workspace comes down onto it), and a route planned through it only
holds the load in front of it.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import nonnegative
from .errors import ParameterError
from .geometry import Workspace
from .grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from .params import DEFAULT_PARAMETERS, CraneParameters
from .uss import SensorConfig, _cached_directions, _check_reading

__all__ = ["OccupancyRecognizer"]

#: the rays of a cone's rim test: the axis and the outer ring of 12
_RIM_RINGS = ((0.0, 1), (1.0, 12))


def _clip(a: np.ndarray, hi: int) -> np.ndarray:
    """``a`` clipped to ``[0, hi]`` (cheaper than :func:`numpy.clip` on small arrays)."""
    return np.minimum(np.maximum(a, 0), hi)


class OccupancyRecognizer:
    """Fuses range readings into fine occupancy evidence (see the module docstring).

    Parameters
    ----------
    workspace : Workspace, optional
        The transfer space (default: the paper's).
    cell : float, optional
        Edge of the summary grid's cells [m] (paper: 0.05); :attr:`grid`.
    config : SensorConfig, optional
        The sensors (must match the array that produced the readings).
    params : CraneParameters, optional
        Crane parameters (mounting height).
    fine_factor : int, optional
        Fine cells per summary cell edge (default 5: 1 cm cells).
    free_margin : float, optional
        Length cut from the free part of each cone [m]; default
        ``resolution + 4 noise_std``.
    refute_tol : float, optional
        How far below a hypothesis a free cone must pass to refute it [m];
        default ``resolution + 5 noise_std``.
    floor_tol : float, optional
        Heights up to this are the floor [m]; default ``0.01 + resolution + 5 noise_std``.
    hits_required : int, optional
        Echoes that must name a cell before it counts as occupied (default 2).
    explain : bool, optional
        Explaining away (default True): an echo whose cap meets an occupied
        cell whose hypothesis lies within ``[p_z - 0.02 - 2 refute_tol,
        p_z + refute_tol]`` of the cap point there adds its evidence to such
        cells only, not to the rest of its cap.
    confirm_tol : float, optional
        A hypothesis counts once a free cone came down to within this of it [m];
        default ``0.01 + 2 free_margin + refute_tol``.
    route_hits : int or None, optional
        Unconfirmed occupied cells named by at least this many echoes count in
        the route map (:meth:`route_heights`) as well as the confirmed ones
        (default 2 = ``hits_required``: every occupied cell); None: the
        confirmed cells only.

    Attributes
    ----------
    ceiling, need : ndarray, shape (nxf, nyf)
        Lowest free height over each fine cell's centre (``inf``: none) and the
        smallest height of its surviving reflector hypotheses (``inf``: none) [m].
    hits : ndarray of int, shape (nxf, nyf)
        Echoes that named the cell since its last refutation.
    version : int
        Incremented whenever the occupied set or an occupied height changes.
    """

    def __init__(
        self,
        workspace: Workspace | None = None,
        cell: float = 0.05,
        config: SensorConfig | None = None,
        params: CraneParameters = DEFAULT_PARAMETERS,
        fine_factor: int = 5,
        free_margin: float | None = None,
        refute_tol: float | None = None,
        floor_tol: float | None = None,
        hits_required: int = 2,
        confirm_tol: float | None = None,
        explain: bool = True,
        route_hits: int | None = 2,
    ) -> None:
        self.workspace = ws = workspace or Workspace()
        self.config = c = config or SensorConfig()
        self.params = params
        self.grid = HeightGrid(ws, cell)
        k = int(fine_factor)
        if k != fine_factor or k < 1:
            raise ParameterError("fine_factor", fine_factor, "must be an integer >= 1")
        hr = int(hits_required)
        if hr != hits_required or hr < 1:
            raise ParameterError("hits_required", hits_required, "must be an integer >= 1")
        self.hits_required = hr
        if route_hits is not None:
            rh = int(route_hits)
            if rh != route_hits or rh < 1:
                raise ParameterError("route_hits", route_hits, "must be an integer >= 1 or None")
            route_hits = rh
        self.route_hits = route_hits
        self.explain = bool(explain)
        #: an occupied cell explains a cap point at most this far above its hypothesis [m]
        self.explain_tol = 0.0
        self.fine = self.grid.cell / k
        self.k = k
        self.nxf, self.nyf = self.grid.nx * k, self.grid.ny * k
        self.free_margin = nonnegative(
            "free_margin", c.resolution + 4.0 * c.noise_std if free_margin is None else free_margin
        )
        self.refute_tol = nonnegative(
            "refute_tol", c.resolution + 5.0 * c.noise_std if refute_tol is None else refute_tol
        )
        self.floor_tol = nonnegative(
            "floor_tol",
            0.01 + c.resolution + 5.0 * c.noise_std if floor_tol is None else floor_tol,
        )
        self.confirm_tol = nonnegative(
            "confirm_tol",
            0.01 + 2.0 * self.free_margin + self.refute_tol if confirm_tol is None else confirm_tol,
        )
        self.explain_tol = 0.02 + 2.0 * self.refute_tol
        self.H = c.height(params)
        self.Z = ws.z_size
        self._cos = math.cos(c.half_angle)
        steep = math.sin(c.steepest)
        self.floor_in_range = steep > 0.0 and self.H / steep <= c.r_max
        self._sin_steep = steep
        #: fine-cell centre coordinates [m]
        self.xc = (np.arange(self.nxf) + 0.5) * self.fine
        self.yc = (np.arange(self.nyf) + 0.5) * self.fine
        self._rim: dict[tuple, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        """Forget everything."""
        shape = (self.nxf, self.nyf)
        self.ceiling = np.full(shape, np.inf)
        self.need = np.full(shape, np.inf)
        self.hits = np.zeros(shape, dtype=np.int32)
        self.version = 0
        self.updates = 0
        self.silent = np.zeros(self.config.count, dtype=int)
        self._grid_at = -1

    # ------------------------------------------------------------------ derived maps
    @property
    def occupied(self) -> np.ndarray:
        """True where a fine cell counts as occupied, shape (nxf, nyf): named by
        ``hits_required`` echoes, with a surviving hypothesis above the floor."""
        return (self.hits >= self.hits_required) & (self.need > self.floor_tol)

    @property
    def confirmed(self) -> np.ndarray:
        """Occupied cells a free cone came down to within ``confirm_tol`` of their
        hypothesis: the surface was seen from above (else only the echo names it)."""
        return self.occupied & (self.ceiling <= self.need + self.confirm_tol)

    def heights(self) -> np.ndarray:
        """Recognised top of each fine cell [m]: 0 where not occupied (optimistic map).

        The lowest free cone over the cell plus ``refute_tol`` (an upper bound
        of the top), at least the hypothesis, at most the workspace height.
        """
        occ = self.occupied
        h = np.minimum(np.maximum(self.ceiling + self.refute_tol, self.need), self.Z)
        return np.where(occ, h, 0.0)

    def route_heights(self, lower: bool = False) -> np.ndarray:
        """The route map [m]: :meth:`heights` of the :attr:`confirmed` cells and of the
        occupied cells named by at least ``route_hits`` echoes, 0 elsewhere.

        Optimistic (unknown space is free): a hypothesis left out may lie
        elsewhere on its echo's cap; the guard map, :meth:`bound`, still blocks
        every occupied cell. Hypotheses that many echoes name are kept in: a
        route planned through a tall obstacle's unconfirmed top or face only
        holds the load in front of it (the guard never lets it pass).

        With ``lower=True`` the unconfirmed cells count at their hypothesis
        ``need`` (the lowest height the echoes that named them show), not at
        the upper bound: a cell no free cone came down to stands for a column
        as tall as the workspace in :meth:`heights`, and a few such cells
        (noise, a cap beside the goal) close passages and the goal that the
        readings do not close. The route mode searches this map only when the
        default one holds no route.
        """
        keep = self.confirmed
        if self.route_hits is not None:
            keep = keep | (self.occupied & (self.hits >= self.route_hits))
        h = self.heights()
        if lower:
            h = np.where(self.confirmed, h, np.minimum(self.need, self.Z))
        return np.where(keep, h, 0.0)

    def bound(self) -> np.ndarray:
        """Tallest obstacle each fine cell may hold [m] (the guard map).

        Occupied: its recognised height. Else 0 where a free cone passed at
        most ``floor_tol`` above the floor, the ceiling plus ``refute_tol``
        where one passed higher, ``inf`` where none passed (never looked at).
        """
        occ = self.occupied
        ce = self.ceiling
        b = np.where(ce <= self.floor_tol, 0.0, ce + self.refute_tol)
        return np.where(occ, self.heights(), b)

    def silent_mask(self, readings: int = 20) -> int:
        """Bitmask of the sensors that read "no echo" ``readings`` times in a row
        with the floor in range (dead or blinded; bit k: sensor k + 1)."""
        if not self.floor_in_range:
            return 0
        bits = np.flatnonzero(self.silent >= readings)
        return int(sum(1 << int(b) for b in bits))

    def height_grid(self) -> HeightGrid:
        """The 0.05 m summary :attr:`grid` (refreshed when stale).

        A cell is ``OCCUPIED`` (height: the largest of its fine cells) when one
        of its fine cells is, ``FREE`` when every fine cell was seen down to the
        floor, else ``UNKNOWN``; ``bound`` is the largest fine bound.
        """
        if self._grid_at == self.updates:
            return self.grid
        g, k = self.grid, self.k
        shp = (g.nx, k, g.ny, k)
        occ = self.occupied.reshape(shp).any(axis=(1, 3))
        h = self.heights().reshape(shp).max(axis=(1, 3))
        b = self.bound()
        free = (b <= 0.0).reshape(shp).all(axis=(1, 3))
        g.state[:] = np.where(occ, OCCUPIED, np.where(free, FREE, UNKNOWN))
        g.height[:] = np.where(occ, h, 0.0)
        g.bound[:] = b.reshape(shp).max(axis=(1, 3))
        self._grid_at = self.updates
        return g

    # ------------------------------------------------------------------ update
    def _rim_dirs(self, heading: float) -> np.ndarray:
        """Axis and outer-ring ray directions of every cone, shape (count, 13, 3)."""
        return _cached_directions(self._rim, self.config, heading, _RIM_RINGS, limit=512)

    def update(
        self, ranges: np.ndarray, x_t: float, y_t: float, heading: float | None = None
    ) -> None:
        """Fuse one reading of all sensors taken at trolley position ``(x_t, y_t)``.

        Vectorised over the sensors: each cone's cells are the fine cells in
        the bounding box of its part inside the workspace (up to its range),
        stacked into one array.

        Parameters
        ----------
        ranges, x_t, y_t, heading
            As :meth:`~crane_components.recognition.ObstacleRecognizer.update`: the
            ranges [m], the trolley position [m] and the middle sensor's bearing [rad].
        """
        c = self.config
        r, x_t, y_t, h = _check_reading(c, ranges, x_t, y_t, heading)
        oz = self.H
        ox, oy = x_t + c.mount_offset * math.cos(h), y_t + c.mount_offset * math.sin(h)
        echo = r < c.r_max
        self.silent = np.where(echo, 0, self.silent + 1)
        self.updates += 1
        use = echo | (not self.floor_in_range)  # no echo with the floor in range: a dropout
        if not np.any(use):
            return
        rs = np.where(echo, r, c.r_max)[use]
        d = self._rim_dirs(h)[use]  # (s, 13, 3)
        Z, f, tol = self.Z, self.fine, self.refute_tol
        # --- the window of each cone: its part inside the workspace, up to its range
        dz = -d[..., 2]
        t_end = np.minimum(rs[:, None] + f, oz / dz)
        t_top = np.minimum(np.maximum((oz - Z) / dz, 0.0), t_end)
        px = np.concatenate([ox + t_top * d[..., 0], ox + t_end * d[..., 0]], axis=1)
        py = np.concatenate([oy + t_top * d[..., 1], oy + t_end * d[..., 1]], axis=1)
        i0 = _clip(np.floor(px.min(axis=1) / f).astype(int) - 1, self.nxf)
        i1 = _clip(np.ceil(px.max(axis=1) / f).astype(int) + 1, self.nxf)
        j0 = _clip(np.floor(py.min(axis=1) / f).astype(int) - 1, self.nyf)
        j1 = _clip(np.ceil(py.max(axis=1) / f).astype(int) + 1, self.nyf)
        nw, nh = np.maximum(i1 - i0, 0), np.maximum(j1 - j0, 0)
        size = nw * nh
        total = int(size.sum())
        if total == 0:
            return
        # every sensor's window cells in one flat array (sensor-major, then i, then j)
        sk = np.repeat(np.arange(size.size), size)
        k = np.arange(total) - np.repeat(np.cumsum(size) - size, size)
        hs = nh[sk]
        II = i0[sk] + k // hs
        JJ = j0[sk] + k % hs
        # --- where the vertical line through each centre is inside the cone
        a = d[:, 0, :]  # axis (s, 3)
        dx = self.xc[II] - ox
        dy = self.yc[JJ] - oy
        b = dx * a[sk, 0] + dy * a[sk, 1]
        rho2 = dx * dx + dy * dy
        c2 = self._cos * self._cos
        az_s = a[sk, 2]
        baz = b * az_s
        disc = baz * baz - (az_s * az_s - c2) * (b * b - c2 * rho2)
        # only the cells whose line meets the cone go on
        keep = np.flatnonzero((disc >= 0.0) & (b > 0.0))
        if keep.size == 0:
            return
        sk = sk[keep]
        flat = (II[keep] * self.nyf + JJ[keep]).astype(np.intp)
        b, rho2, disc = b[keep], rho2[keep], disc[keep]
        az = a[sk, 2]
        A = az * az - c2  # < 0: no cone steeper than 90 deg - half angle
        baz = b * az
        sq = np.sqrt(disc)
        w_lo = (sq - baz) / A
        w_hi = np.minimum((-baz - sq) / A, b / -az)  # the forward nappe: v . a >= 0
        ceil_flat = self.ceiling.reshape(-1)
        need_flat = self.need.reshape(-1)
        hits_flat = self.hits.reshape(-1)
        k_req = self.hits_required
        changed = False
        # --- free volume: the cone inside the ball of radius r - free_margin
        fr = (rs - self.free_margin)[sk]
        fr2 = fr * fr
        ball = -np.sqrt(np.maximum(fr2 - rho2, 0.0))
        lo = np.maximum(np.maximum(w_lo, ball), -oz)
        hi = np.minimum(w_hi, Z - oz)
        z_free = np.maximum(oz + lo, 0.0)
        ceil_here = ceil_flat[flat]
        carve = (fr > 0.0) & (rho2 <= fr2) & (lo <= hi) & (z_free < ceil_here)
        if carve.any():
            idx = flat[carve]
            np.minimum.at(ceil_flat, idx, z_free[carve])
            held = np.isfinite(need_flat[idx])
            if held.any():
                idx = idx[held]
                gone = ceil_flat[idx] < need_flat[idx] - tol
                if gone.any():
                    g = idx[gone]
                    changed = bool((hits_flat[g] >= k_req).any())
                    need_flat[g] = np.inf
                    hits_flat[g] = 0
                if not changed:  # the height of an occupied cell went down
                    changed = bool((hits_flat[idx] >= k_req).any())
            ceil_here = ceil_flat[flat]
        # --- echoes nearer than the floor could be: reflector candidates on the cap
        ev = echo[use] & (oz - rs * self._sin_steep > self.floor_tol)
        if ev.any():
            r2 = (rs * rs)[sk]
            wc = -np.sqrt(np.maximum(r2 - rho2, 0.0))
            pz = oz + wc
            cand = ev[sk] & (rho2 <= r2) & (wc >= w_lo) & (wc <= w_hi)
            cand &= (pz <= Z) & (pz >= 0.0)
            cand &= ceil_here >= pz - tol
            if self.explain and cand.any():
                # explaining away: an echo whose cap meets an occupied cell that can
                # reach the cap there (hypothesis not above it) names only those cells
                nd = need_flat[flat]
                occ_now = (
                    (hits_flat[flat] >= k_req) & (nd <= pz + tol) & (nd >= pz - self.explain_tol)
                )
                expl = cand & occ_now
                has = np.zeros(rs.size, dtype=bool)
                has[sk[expl]] = True
                cand = np.where(has[sk], expl, cand)
            if cand.any():
                idx = flat[cand]
                p = pz[cand]
                if idx.size:
                    before = hits_flat[idx] >= k_req
                    old_need = need_flat[idx]
                    np.minimum.at(need_flat, idx, p)
                    np.add.at(hits_flat, idx, 1)
                    after = hits_flat[idx] >= k_req
                    if not changed:
                        changed = bool(
                            (after & ~before).any() or (before & (need_flat[idx] < old_need)).any()
                        )
        if changed:
            self.version += 1
