"""Height-grid obstacle recognition from the ultrasonic readings (paper §2).

The paper turns the readings of its 7 ultrasonic sensors into the heights of
the transfer space on a grid of 0.05 m cells. :class:`ObstacleRecognizer` is
the reconstruction documented in ``docs/model/uss.md`` (the sensor model is
:mod:`crane_components.uss`).
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import nonnegative
from .errors import ParameterError
from .geometry import Workspace
from .grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from .params import DEFAULT_PARAMETERS, CraneParameters
from .uss import DENSE_RINGS, FREE_RINGS, SensorConfig, _cached_directions, _check_reading, _origin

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
        self._free_cache: dict[tuple, tuple] = {}
        self._cap_cache: dict[tuple, tuple] = {}
        self._free_ref: dict[tuple, tuple] = {}
        self._caps_cache: dict[tuple, tuple] = {}
        self._fan_cache: dict[tuple, tuple] = {}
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
        self._free_ref = {}  # the references of the creeping shortcut (_free_points)
        self._refresh()

    def silent_mask(self, readings: int = 20) -> int:
        """Bitmask of the sensors that have read "no echo" ``readings`` times in a row.

        With the floor in range (:attr:`floor_in_range`) a working sensor always
        has an echo, so such a sensor is dead or blinded (bit k: sensor k + 1).
        Without the floor in range "no echo" is normal and the mask is 0.
        """
        if not self.floor_in_range:
            return 0
        return sum(1 << k for k, n in enumerate(self.silent.tolist()) if n >= readings)

    def _directions(self, heading: float, rings: tuple[tuple[float, int], ...]) -> np.ndarray:
        return _cached_directions(self._dirs_cache, self.config, heading, rings)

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

    def refresh(self) -> None:
        """Derive :attr:`grid` anew from the fine evidence arrays, e.g. after editing them.

        :meth:`update` summarises only the cells a reading changed; evidence
        written into the ``fine_*`` arrays from outside takes effect here.
        """
        self._free_ref = {}
        self._drop_refuted()
        self._refresh()

    def _refresh(self) -> None:
        """Summarise every fine cell into :attr:`grid` (after :meth:`reset`)."""
        self._refresh_cells(np.arange(self.grid.nx * self.grid.ny))

    def _refresh_cells(self, cells: np.ndarray) -> None:
        """Summarise the fine cells of the grid cells ``cells`` (flat indices) into :attr:`grid`.

        The same operations per cell as the whole-grid :attr:`lower` and
        :attr:`ceiling` (minima and maxima are exact in any order), applied to the
        cells whose fine evidence may have changed.
        """
        if cells.size == 0:
            return
        g, k = self.grid, self._k
        ci, cj = np.divmod(cells, g.ny)

        def blocks(a: np.ndarray) -> np.ndarray:  # (len(cells), k * k) fine values per cell
            return a.reshape(g.nx, k, g.ny, k)[ci, :, cj, :].reshape(cells.size, k * k)

        # the cells' fine evidence is already cleared of refuted hypotheses (update)
        ceil_f = blocks(self.fine_ceiling)
        hard = blocks(self.fine_hard)
        occ_h = np.minimum(blocks(self.fine_occ), ceil_f + self.refute_tol)
        occ = ((occ_h > self.floor_tol) | (hard > self.floor_tol)).any(axis=1)
        height = np.maximum(np.maximum(blocks(self.fine_soft), occ_h), hard).max(axis=1)
        lower = np.where(occ, height, -np.inf)
        ceiling = ceil_f.min(axis=1)
        occ = lower > self.floor_tol
        free = ~occ & (ceiling <= self.floor_tol)
        g.state.ravel()[cells] = np.where(occ, OCCUPIED, np.where(free, FREE, UNKNOWN))
        g.height.ravel()[cells] = np.where(occ, lower, 0.0)
        # tallest unseen obstacle per cell: the lowest free ray over it, plus the
        # error of a ray height (an obstacle reaching that ray would have echoed)
        g.bound.ravel()[cells] = ceiling + self.refute_tol

    def _drop_refuted_at(self, f: np.ndarray) -> None:
        """:meth:`_drop_refuted` at the fine cells ``f`` (flat indices) only."""
        top = self.fine_ceiling.ravel()[f] + self.refute_tol
        soft, need = self.fine_soft.ravel(), self.fine_need.ravel()
        soft[f[soft[f] > top]] = -np.inf
        gone = f[need[f] > top]  # every reflector hypothesis here is refuted
        need[gone] = np.inf
        self.fine_occ.ravel()[gone] = -np.inf

    def _free_rays(self, heading: float, b: int, fe: float) -> tuple:
        """Cached free-ray samples of sensor ``b`` with free length ``fe`` [m].

        The points ``min(t0 + j * step, fe) * d`` of every ray (offsets from the
        sensors' origin, the same products the whole-fan computation forms), one
        per ray and ``j`` up to the first that reaches ``fe``; each with the
        smallest fan-wide ray count ``nj`` that includes it (``j + 1``), its
        height ``max(z, 0)`` and whether it lies below the workspace top.
        """
        key = (heading, b, fe)
        hit = self._free_cache.get(key)
        if hit is not None:
            return hit
        d = self._directions(heading, FREE_RINGS)[b]  # (n, 3)
        zmax = self.workspace.z_size + 1e-9
        t0 = np.zeros(d.shape[0])
        if self.H > zmax:  # skip the part of each ray above the workspace top
            down = d[:, 2] < 0.0
            t0[down] = (zmax - self.H) / d[:, 2][down]
            t0[~down] = np.inf
        t0 = np.minimum(t0, fe)
        span = float(np.max(fe - t0))
        step = self._fine
        nj = int(np.ceil(span / step)) + 2
        while True:
            t = np.minimum(t0[:, None] + step * np.arange(nj), fe)  # (n, J)
            if np.all(t[:, -1] == fe):
                break
            nj *= 2
        reach = np.argmax(t == fe, axis=1)  # first j at fe: later ones repeat it
        jj = np.broadcast_to(np.arange(nj), t.shape)
        sel = jj <= reach[:, None]
        td = t[..., None] * d[:, None, :]  # (n, J, 3), as in o + t d
        z = self.H + td[..., 2]
        sel &= z <= zmax
        out = (
            td[..., 0][sel],
            td[..., 1][sel],
            np.maximum(z[sel], 0.0),
            jj[sel] + 1,
            span,
            int(jj[sel].max()) + 1 if np.any(sel) else 0,
        )
        if len(self._free_cache) > 4096:
            self._free_cache.clear()
        self._free_cache[key] = out
        return out

    #: Largest shift of the sensors [m] since a reading's free rays were applied in
    #: full for which only the samples near a cell boundary are applied again.
    CREEP = 1e-4

    def _fan_rays(
        self, key: tuple, heading: float, beams: np.ndarray, free_end: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The free-ray samples of the sensors ``beams`` with free lengths ``free_end`` [m].

        Offsets x, y from the sensors' origin and heights ``max(z, 0)``, those of
        :meth:`_free_rays` for each sensor, less the samples beyond the fan's ray
        count (the count one array over all the fan's rays would take).
        """
        fan = self._fan_cache.get(key)
        if fan is None:
            parts = [self._free_rays(heading, int(b), float(free_end[b])) for b in beams]
            nj = int(np.ceil(max(p[4] for p in parts) / self._fine)) + 1
            cols = [np.concatenate([p[k] for p in parts]) for k in range(4)]
            if any(p[5] > nj for p in parts):
                keep = cols[3] <= nj
                cols = [c[keep] for c in cols]
            fan = (cols[0], cols[1], cols[2])
            if len(self._fan_cache) > 1024:
                self._fan_cache.clear()
            self._fan_cache[key] = fan
        return fan

    def _free_points(self, key: tuple, fan: tuple, o0: float, o1: float) -> np.ndarray | None:
        """The samples of ``fan`` (:meth:`_fan_rays`) that can lower a ceiling at (o0, o1).

        A sample whose fine cell (and in-workspace flag) is the one it had when
        the same samples were last applied in full cannot lower that cell's
        ceiling again (ceilings only go down): while the sensors creep by less
        than :attr:`CREEP`, only the samples within the shift (plus 1e-12 m for
        rounding) of a cell boundary or the workspace edge are taken. Returns
        their indices, or None for all.
        """
        ref = self._free_ref.get(key)
        if ref is not None:
            r0, r1, m = ref
            shift = max(abs(o0 - r0), abs(o1 - r1))
            if shift < self.CREEP:
                if m is None:  # creeping: measure each sample's margin once
                    m = self._margins(r0 + fan[0], r1 + fan[1])
                    self._free_ref[key] = (r0, r1, m)
                return np.flatnonzero(m <= shift + 1e-12)
        if len(self._free_ref) > 1024:
            self._free_ref.clear()
        self._free_ref[key] = (o0, o1, None)
        return None

    def _margins(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance of each point to the nearest fine-cell boundary or workspace edge [m]."""
        c, ws = self._fine, self.workspace
        qx, qy = x / c, y / c
        return np.minimum.reduce(
            [
                np.abs(qx - np.round(qx)) * c,
                np.abs(qy - np.round(qy)) * c,
                np.abs(x),
                np.abs(x - ws.x_size),
                np.abs(y),
                np.abs(y - ws.y_size),
            ]
        )

    def __getstate__(self) -> dict:
        # the caches are pure functions of their keys: not part of the state
        st = self.__dict__.copy()
        for name in (
            "_free_cache",
            "_cap_cache",
            "_caps_cache",
            "_fan_cache",
            "_free_ref",
            "_dirs_cache",
        ):
            st[name] = {}
        return st

    def _cap(self, heading: float, b: int, r: float) -> tuple:
        """Cached cap of sensor ``b``'s echo at range ``r`` [m]: offsets, z_e, need, in-top mask."""
        key = (heading, b, r)
        hit = self._cap_cache.get(key)
        if hit is not None:
            return hit
        off = r * self._directions(heading, DENSE_RINGS)[b]  # (n, 3)
        z_e = max(self.H - r * self._sin_steep, 0.0)
        cz = self.H + off[:, 2]
        out = (off[:, 0], off[:, 1], z_e, np.maximum(cz, z_e), cz <= self.workspace.z_size + 1e-9)
        if len(self._cap_cache) > 4096:
            self._cap_cache.clear()
        self._cap_cache[key] = out
        return out

    def _inside_index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fine-cell flat indices of the points inside the workspace, and the inside mask.

        The indices :meth:`_flat_index` gives those points (``floor`` is the
        truncation for coordinates >= 0; only the far edge needs clipping).
        """
        ws, cell = self.workspace, self._fine
        inside = (x >= 0.0) & (x <= ws.x_size) & (y >= 0.0) & (y <= ws.y_size)
        i = (x[inside] / cell).astype(np.intp)
        j = (y[inside] / cell).astype(np.intp)
        np.minimum(i, self._nxf - 1, out=i)
        np.minimum(j, self._nyf - 1, out=j)
        i *= self._nyf
        i += j
        return i, inside

    def _caps(self, heading: float, hits: np.ndarray, r: np.ndarray) -> tuple:
        """The caps of the echoing sensors ``hits`` at ranges ``r[hits]``, as one array each."""
        key = (heading, hits.tobytes(), r[hits].tobytes())
        out = self._caps_cache.get(key)
        if out is None:
            caps = [self._cap(heading, int(b), float(r[b])) for b in hits]
            n = caps[0][0].size
            out = (
                np.concatenate([p[0] for p in caps]),
                np.concatenate([p[1] for p in caps]),
                np.repeat([p[2] for p in caps], n),
                np.concatenate([p[3] for p in caps]),
                np.concatenate([p[4] for p in caps]),
                n,
            )
            if len(self._caps_cache) > 1024:
                self._caps_cache.clear()
            self._caps_cache[key] = out
        return out

    def _flat_index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_index` of the fine grid for coordinates ``x``, ``y`` [m]."""
        ws, cell, nx, ny = self.workspace, self._fine, self._nxf, self._nyf
        inside = (x >= 0.0) & (x <= ws.x_size) & (y >= 0.0) & (y <= ws.y_size)
        i = np.clip(np.floor(x / cell), 0, nx - 1).astype(np.intp)
        j = np.clip(np.floor(y / cell), 0, ny - 1).astype(np.intp)
        return i * ny + j, inside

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
            :attr:`grid`, updated in place (only the cells whose evidence changed
            are rewritten; the grid belongs to the recognizer).

        Notes
        -----
        The samples of each sensor's free rays and echo cap are cached per
        bearing and range, as offsets from the sensors' origin; only the cells a
        reading changed are cleared of refuted hypotheses and summarised again.
        The result is bit for bit that of the whole-grid rule
        (``tests/test_recognition.py`` keeps it as the reference).
        """
        c = self.config
        r, x_t, y_t, h = _check_reading(c, ranges, x_t, y_t, heading)
        o = _origin(c, self.params, x_t, y_t, h)
        o0, o1 = float(o[0]), float(o[1])

        echo = r < c.r_max
        self.silent = np.where(echo, 0, self.silent + 1)
        free_end = np.where(echo, r, c.r_max) - self.free_margin
        use_free = (echo | (not self.floor_in_range)) & (free_end > 0.0)
        ceil = self.fine_ceiling.ravel()
        changed = []

        # --- free volume: lowest height of the free rays over each fine cell
        beams = np.flatnonzero(use_free)
        if beams.size:
            key = (h, use_free.tobytes(), free_end.tobytes())
            px, py, val = fan = self._fan_rays(key, h, beams, free_end)
            sel = self._free_points(key, fan, o0, o1)
            if sel is not None:
                px, py, val = px[sel], py[sel], val[sel]
            x, y = o0 + px, o1 + py
            f, inside = self._inside_index(x, y)
            v = val[inside]
            low = v < ceil[f]  # only these samples can lower a ceiling
            f, v = f[low], v[low]
            if f.size:  # the cells whose ceiling goes down
                np.minimum.at(ceil, f, v)
                self._drop_refuted_at(f)
                changed.append(f)

        # --- echoes: the lowest possible reflector height on the cap at r, attributed
        #     to every cap point that free evidence does not rule out. A reflector at
        #     cap point p needs a column reaching p's own height at p (its "need"):
        #     a free ray that passed over p lower than that rules p out.
        hits = np.flatnonzero(echo)
        if hits.size:
            cx, cy, z_rep, need, top, n = self._caps(h, hits, r)
            fidx, keep = self._flat_index(o0 + cx, o1 + cy)
            keep &= top
            ce = ceil[fidx]
            tol = self.refute_tol
            soft, fneed = self.fine_soft.ravel(), self.fine_need.ravel()
            occ, fhard = self.fine_occ.ravel(), self.fine_hard.ravel()
            # height layer: a column of height z_e is consistent here
            fits = keep & (ce >= z_rep - tol)
            # occupancy layer: the reflector itself may be here
            cand = keep & (ce >= need - tol)
            # the map contradicts the whole cap: trust the echo for good (hard)
            k2 = keep.reshape(-1, n)
            hard = (k2 & (k2.any(axis=1) & ~cand.reshape(-1, n).any(axis=1))[:, None]).ravel()
            # only the samples that raise (lower) a layer's value change anything
            up_soft = fits & (z_rep > soft[fidx])
            down_need = cand & (need < fneed[fidx])
            up_occ = cand & (z_rep > occ[fidx])
            up_hard = hard & (z_rep > fhard[fidx])
            moved = up_soft | down_need | up_occ | up_hard
            if np.any(moved):
                np.maximum.at(soft, fidx[up_soft], z_rep[up_soft])
                np.minimum.at(fneed, fidx[down_need], need[down_need])
                np.maximum.at(occ, fidx[up_occ], z_rep[up_occ])
                np.maximum.at(fhard, fidx[up_hard], z_rep[up_hard])
                f = fidx[moved]
                self._drop_refuted_at(f)
                changed.append(f)

        self.updates += 1
        if changed:
            g, k = self.grid, self._k
            f = np.concatenate(changed)
            fi, fj = np.divmod(f, self._nyf)
            mark = np.zeros(g.nx * g.ny, dtype=bool)
            mark[(fi // k) * g.ny + fj // k] = True
            self._refresh_cells(np.flatnonzero(mark))
        return self.grid
