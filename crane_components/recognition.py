"""Height-grid obstacle recognition from the ultrasonic readings (paper §2).

The paper turns the readings of its 7 ultrasonic sensors into the heights of
the transfer space on a grid of 0.05 m cells. :class:`ObstacleRecognizer` is
the reconstruction documented in ``docs/model/uss.md`` (the sensor model is
:mod:`crane_components.uss`).
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import finite_input, nonnegative
from .errors import InputError, ParameterError
from .geometry import Workspace
from .grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from .params import DEFAULT_PARAMETERS, CraneParameters
from .uss import DENSE_RINGS, FREE_RINGS, SensorConfig, _origin, cone_directions

__all__ = ["ObstacleRecognizer"]


class ObstacleRecognizer:
    """Fuses range readings and trolley poses into a :class:`HeightGrid`.

    Fusion rule (conservative; details and numbers in ``docs/model/uss.md``).
    Evidence is kept on a fine grid (``cell / fine_factor``, 1 cm by default)
    and summarised into the 0.05 m cells of :attr:`grid`:

    * **Free volume**: the whole cone is empty up to ``r - free_margin``.
      ``fine_ceiling`` holds the lowest height at which a free ray passed over
      each fine cell: no column there reaches that high.
    * **Echo** (``r < r_max``): a surface lies somewhere on the cone's
      cross-section (the spherical cap) at distance ``r``. Its height is at
      least ``z_e = max(0, H - r sin(depression + beam/2))``, the height of the
      steepest ray at ``r``; this is exact for a flat top or the floor under the
      cone's near edge. A reflector at cap point p needs a column reaching p's
      own height ``p_z`` there (its *need*). Cap points (up to the workspace
      top) whose fine cell a free ray has not passed lower than
      ``p_z - refute_tol`` are reflector candidates: they mark the fine cell
      occupied with height ``z_e`` (``fine_need``, ``fine_occ``). Cap points
      whose fine cell no free ray has passed lower than ``z_e - refute_tol``
      also carry ``z_e`` as a consistent height (``fine_soft``), which sets the
      height of a cell occupied by some candidate. If the free evidence rules
      out the whole cap, the echo is trusted anyway and stored for good
      (``fine_hard``): unexplained echoes err on the side of "occupied".
    * **No echo** (``r >= r_max``): if the cone would meet the floor within
      ``r_max`` the reading contradicts the floor and is a lost echo (dropout):
      ignored. Otherwise the cone is free up to ``r_max - free_margin``.
    * **Refutation**: a fine cell's candidates are dropped for good when a
      later free ray passes over it lower than their smallest need minus
      ``refute_tol`` (then none of them can be the reflector), its consistent
      heights when a free ray passes lower than their largest minus
      ``refute_tol``. Ceilings only go down, so dropped evidence never comes
      back, and hypotheses that arrive later are judged on their own. Hard
      echoes are never dropped.
    * **Cell state**: ``OCCUPIED`` with height ``lower`` (the largest height
      over its fine cells) where some fine cell holds a candidate or a hard
      echo higher than ``floor_tol``; else ``FREE`` where some free ray passed
      over it at ``<= floor_tol`` (seen down to the floor); else ``UNKNOWN``.
      Occupation wins over free evidence.

    Parameters
    ----------
    workspace : Workspace, optional
        The transfer space.
    cell : float, optional
        Grid cell edge [m] (paper: 0.05).
    config : SensorConfig, optional
        The sensors' configuration (must match the array that produced the readings).
    params : CraneParameters, optional
        Crane parameters (mounting height).
    free_margin : float, optional
        Length cut from the end of each free ray [m]; default
        ``resolution + 4 * noise_std``.
    floor_tol : float, optional
        Heights up to this are floor [m]; default ``0.01 + resolution + 5 * noise_std``.
        Obstacles lower than this are not recognised.
    fine_factor : int, optional
        Fine evidence cells per grid cell edge (default 5: 1 cm).
    refute_tol : float, optional
        Height by which a free ray must pass below a hypothesis to refute it [m];
        default ``resolution + 5 * noise_std`` (the error of an echo height).

    Attributes
    ----------
    grid : HeightGrid
        The recognised grid (updated in place; copy it to keep a snapshot).
    fine_ceiling, fine_soft, fine_need, fine_occ, fine_hard : ndarray, shape (nx * k, ny * k)
        Fine evidence [m]: lowest free-beam height (``inf``: none); largest
        consistent echo height (``-inf``: none); smallest need and largest echo
        height of the reflector candidates (``inf`` / ``-inf``: none); hard
        echo heights. :attr:`lower` and :attr:`ceiling` summarise them per grid
        cell.
    """

    def __init__(
        self,
        workspace: Workspace | None = None,
        cell: float = 0.05,
        config: SensorConfig | None = None,
        params: CraneParameters = DEFAULT_PARAMETERS,
        free_margin: float | None = None,
        floor_tol: float | None = None,
        fine_factor: int = 5,
        refute_tol: float | None = None,
    ) -> None:
        self.workspace = workspace or Workspace()
        self.config = c = config or SensorConfig()
        self.params = params
        self.grid = HeightGrid(self.workspace, cell)
        if free_margin is None:
            free_margin = c.resolution + 4.0 * c.noise_std
        if floor_tol is None:
            floor_tol = 0.01 + c.resolution + 5.0 * c.noise_std
        self.free_margin = nonnegative("free_margin", free_margin)
        self.floor_tol = nonnegative("floor_tol", floor_tol)
        if refute_tol is None:
            refute_tol = c.resolution + 5.0 * c.noise_std
        self.refute_tol = nonnegative("refute_tol", refute_tol)
        self.H = c.height(params)
        self._sin_steep = math.sin(c.steepest)
        # the (sampled) cone reaches the floor within r_max: "no echo" is impossible
        self.floor_in_range = self._sin_steep > 0.0 and self.H / self._sin_steep <= c.r_max
        self._k = int(fine_factor)
        if self._k != fine_factor or self._k < 1:
            raise ParameterError("fine_factor", fine_factor, "must be an integer >= 1")
        self._fine = self.grid.cell / self._k
        self._nxf, self._nyf = self.grid.nx * self._k, self.grid.ny * self._k
        self._dirs_cache: dict[tuple, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        """Forget everything: all cells UNKNOWN."""
        shape = (self._nxf, self._nyf)
        self.fine_ceiling = np.full(shape, np.inf)
        self.fine_soft = np.full(shape, -np.inf)
        self.fine_need = np.full(shape, np.inf)
        self.fine_occ = np.full(shape, -np.inf)
        self.fine_hard = np.full(shape, -np.inf)
        self.updates = 0
        self.silent = np.zeros(self.config.count, dtype=int)
        self._refresh()

    def silent_mask(self, readings: int = 20) -> int:
        """Bitmask of the sensors that have read "no echo" ``readings`` times in a row.

        With the floor in range (:attr:`floor_in_range`) a working sensor always
        has an echo, so such a sensor is dead or blinded (bit k: sensor k + 1).
        Without the floor in range "no echo" is normal and the mask is 0.
        """
        if not self.floor_in_range:
            return 0
        bits = np.flatnonzero(self.silent >= readings)
        return int(sum(1 << int(k) for k in bits))

    def _directions(self, heading: float, rings: tuple[tuple[float, int], ...]) -> np.ndarray:
        key = (heading, rings)
        d = self._dirs_cache.get(key)
        if d is None:
            c = self.config
            d = cone_directions(
                c.bearings(heading), math.radians(c.depression_deg), c.half_angle, rings
            )
            if len(self._dirs_cache) > 64:
                self._dirs_cache.clear()
            self._dirs_cache[key] = d
        return d

    def _index(
        self, pts: np.ndarray, cell: float, nx: int, ny: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell index of points (clipped to the grid) and the in-footprint mask."""
        ws = self.workspace
        x, y = pts[..., 0], pts[..., 1]
        inside = (x >= 0.0) & (x <= ws.x_size) & (y >= 0.0) & (y <= ws.y_size)
        i = np.clip(np.floor(x / cell), 0, nx - 1).astype(np.intp)
        j = np.clip(np.floor(y / cell), 0, ny - 1).astype(np.intp)
        return i * ny + j, inside

    @property
    def ceiling(self) -> np.ndarray:
        """Lowest free-beam height over any part of each cell [m], shape (nx, ny)."""
        g, k = self.grid, self._k
        return self.fine_ceiling.reshape(g.nx, k, g.ny, k).min(axis=(1, 3))

    def _drop_refuted(self) -> None:
        """Forget the soft evidence that free rays have refuted (for good: ceilings
        only go down), so that each fine cell aggregates consistent hypotheses only."""
        top = self.fine_ceiling + self.refute_tol
        gone = self.fine_soft > top
        self.fine_soft[gone] = -np.inf
        gone = self.fine_need > top  # every reflector hypothesis here is refuted
        self.fine_need[gone] = np.inf
        self.fine_occ[gone] = -np.inf

    def _fine_evidence(self) -> tuple[np.ndarray, np.ndarray]:
        """Per fine cell: occupied (a reflector hypothesis or hard echo) and height [m]."""
        self._drop_refuted()
        occ_h = np.minimum(self.fine_occ, self.fine_ceiling + self.refute_tol)
        occ = (occ_h > self.floor_tol) | (self.fine_hard > self.floor_tol)
        height = np.maximum(np.maximum(self.fine_soft, occ_h), self.fine_hard)
        return occ, height

    @property
    def lower(self) -> np.ndarray:
        """Recognised height of each cell's top [m] (``-inf``: not occupied).

        The highest echo height consistent with the free evidence over the cell,
        where some echo's reflector may lie in the cell.
        """
        g, k = self.grid, self._k
        occ, height = self._fine_evidence()
        occ = occ.reshape(g.nx, k, g.ny, k).any(axis=(1, 3))
        height = height.reshape(g.nx, k, g.ny, k).max(axis=(1, 3))
        return np.where(occ, height, -np.inf)

    def _refresh(self) -> None:
        lower = self.lower
        occ = lower > self.floor_tol
        free = ~occ & (self.ceiling <= self.floor_tol)
        self.grid.state[:] = np.where(occ, OCCUPIED, np.where(free, FREE, UNKNOWN))
        self.grid.height[:] = np.where(occ, lower, 0.0)
        # tallest unseen obstacle per cell: the lowest free ray over it, plus the
        # error of a ray height (an obstacle reaching that ray would have echoed)
        self.grid.bound[:] = self.ceiling + self.refute_tol

    def update(
        self, ranges: np.ndarray, x_t: float, y_t: float, heading: float | None = None
    ) -> HeightGrid:
        """Fuse one reading of all sensors taken at trolley position ``(x_t, y_t)``.

        Parameters
        ----------
        ranges : ndarray, shape (count,)
            Ranges [m] as produced by :meth:`UltrasonicArray.measure`.
        x_t, y_t : float
            Trolley position at the time of the reading [m].
        heading : float, optional
            Bearing of the middle sensor [rad]; defaults to ``config.heading``.

        Returns
        -------
        HeightGrid
            :attr:`grid`, updated in place.
        """
        c = self.config
        r = np.asarray(ranges, dtype=float)
        if r.shape != (c.count,):
            raise InputError("ranges", r.shape, f"must have shape ({c.count},)")
        if not np.all(np.isfinite(r)):
            raise InputError("ranges", ranges, "must be finite")
        if np.any(r < 0.0):
            raise InputError("ranges", ranges, "must be >= 0")
        x_t = finite_input("x_t", x_t)
        y_t = finite_input("y_t", y_t)
        h = c.heading if heading is None else finite_input("heading", heading)
        o = _origin(c, self.params, x_t, y_t, h)
        zmax = self.workspace.z_size + 1e-9

        echo = r < c.r_max
        self.silent = np.where(echo, 0, self.silent + 1)
        free_end = np.where(echo, r, c.r_max) - self.free_margin
        use_free = (echo | (not self.floor_in_range)) & (free_end > 0.0)

        # --- free volume: lowest height of the free rays over each fine cell
        if np.any(use_free):
            d = self._directions(float(h), FREE_RINGS)[use_free]  # (s, n, 3)
            fe = free_end[use_free][:, None]  # (s, 1)
            t0 = np.zeros(d.shape[:2])
            if o[2] > zmax:  # skip the part of each ray above the workspace top
                down = d[..., 2] < 0.0
                t0[down] = (zmax - o[2]) / d[..., 2][down]
                t0[~down] = np.inf
            t0 = np.minimum(t0, fe)  # (s, n)
            step = self._fine
            nj = int(np.ceil(float(np.max(fe - t0)) / step)) + 1
            t = np.minimum(t0[..., None] + step * np.arange(nj), fe[..., None])  # (s, n, J)
            pts = o + t[..., None] * d[:, :, None, :]
            z = pts[..., 2]
            fidx, inside = self._index(pts, self._fine, self._nxf, self._nyf)
            keep = inside & (z <= zmax)
            np.minimum.at(self.fine_ceiling.reshape(-1), fidx[keep], np.maximum(z[keep], 0.0))

        self._drop_refuted()

        # --- echoes: the lowest possible reflector height on the cap at r, attributed
        #     to every cap point that free evidence does not rule out. A reflector at
        #     cap point p needs a column reaching p's own height at p (its "need"):
        #     a free ray that passed over p lower than that rules p out.
        if np.any(echo):
            re = r[echo]
            z_e = np.maximum(self.H - re * self._sin_steep, 0.0)
            cap = o + re[:, None, None] * self._directions(float(h), DENSE_RINGS)[echo]
            z_rep = np.broadcast_to(z_e[:, None], cap.shape[:2])
            need = np.maximum(cap[..., 2], z_rep)
            fidx, inside = self._index(cap, self._fine, self._nxf, self._nyf)
            keep = inside & (cap[..., 2] <= zmax)
            ceil = self.fine_ceiling.reshape(-1)[fidx]
            # height layer: a column of height z_e is consistent here
            fits = keep & (ceil >= z_rep - self.refute_tol)
            np.maximum.at(self.fine_soft.reshape(-1), fidx[fits], z_rep[fits])
            # occupancy layer: the reflector itself may be here
            cand = keep & (ceil >= need - self.refute_tol)
            np.minimum.at(self.fine_need.reshape(-1), fidx[cand], need[cand])
            np.maximum.at(self.fine_occ.reshape(-1), fidx[cand], z_rep[cand])
            # the map contradicts the whole cap: trust the echo for good (hard)
            hard = keep & (keep.any(axis=1) & ~cand.any(axis=1))[:, None]
            if np.any(hard):
                np.maximum.at(self.fine_hard.reshape(-1), fidx[hard], z_rep[hard])

        self.updates += 1
        self._refresh()
        return self.grid
