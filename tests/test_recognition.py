"""The fast ObstacleRecognizer.update against the whole-grid rule it replaces, bit for bit.

``WholeGrid`` keeps the former implementation (one array over every ray sample
of the fan, refutation and summary over the whole fine grid); the cached,
incremental :meth:`ObstacleRecognizer.update` must leave every evidence array
and the grid identical to it after every reading.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from crane_cosim.crane_components._checks import finite_input
from crane_cosim.crane_components.errors import InputError
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.grid import FREE, OCCUPIED, UNKNOWN
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.uss import (
    DENSE_RINGS,
    FREE_RINGS,
    SensorConfig,
    UltrasonicArray,
    _origin,
)

_ARRAYS = ("fine_ceiling", "fine_soft", "fine_need", "fine_occ", "fine_hard")


class WholeGrid(ObstacleRecognizer):
    """The reference: the former whole-fan, whole-grid update."""

    def _refresh(self) -> None:
        lower = self.lower
        occ = lower > self.floor_tol
        free = ~occ & (self.ceiling <= self.floor_tol)
        self.grid.state[:] = np.where(occ, OCCUPIED, np.where(free, FREE, UNKNOWN))
        self.grid.height[:] = np.where(occ, lower, 0.0)
        self.grid.bound[:] = self.ceiling + self.refute_tol

    def update(self, ranges, x_t, y_t, heading=None):
        c = self.config
        r = np.asarray(ranges, dtype=float)
        if r.shape != (c.count,) or not np.all(np.isfinite(r)) or np.any(r < 0.0):
            raise InputError("ranges", ranges, "bad")
        x_t = finite_input("x_t", x_t)
        y_t = finite_input("y_t", y_t)
        h = c.heading if heading is None else finite_input("heading", heading)
        o = _origin(c, self.params, x_t, y_t, h)
        zmax = self.workspace.z_size + 1e-9
        echo = r < c.r_max
        self.silent = np.where(echo, 0, self.silent + 1)
        free_end = np.where(echo, r, c.r_max) - self.free_margin
        use_free = (echo | (not self.floor_in_range)) & (free_end > 0.0)
        if np.any(use_free):
            d = self._directions(float(h), FREE_RINGS)[use_free]
            fe = free_end[use_free][:, None]
            t0 = np.zeros(d.shape[:2])
            if o[2] > zmax:
                down = d[..., 2] < 0.0
                t0[down] = (zmax - o[2]) / d[..., 2][down]
                t0[~down] = np.inf
            t0 = np.minimum(t0, fe)
            step = self._fine
            nj = int(np.ceil(float(np.max(fe - t0)) / step)) + 1
            t = np.minimum(t0[..., None] + step * np.arange(nj), fe[..., None])
            pts = o + t[..., None] * d[:, :, None, :]
            z = pts[..., 2]
            fidx, inside = self._index(pts, self._fine, self._nxf, self._nyf)
            keep = inside & (z <= zmax)
            np.minimum.at(self.fine_ceiling.reshape(-1), fidx[keep], np.maximum(z[keep], 0.0))
        self._drop_refuted()
        if np.any(echo):
            re = r[echo]
            z_e = np.maximum(self.H - re * self._sin_steep, 0.0)
            cap = o + re[:, None, None] * self._directions(float(h), DENSE_RINGS)[echo]
            z_rep = np.broadcast_to(z_e[:, None], cap.shape[:2])
            need = np.maximum(cap[..., 2], z_rep)
            fidx, inside = self._index(cap, self._fine, self._nxf, self._nyf)
            keep = inside & (cap[..., 2] <= zmax)
            ceil = self.fine_ceiling.reshape(-1)[fidx]
            fits = keep & (ceil >= z_rep - self.refute_tol)
            np.maximum.at(self.fine_soft.reshape(-1), fidx[fits], z_rep[fits])
            cand = keep & (ceil >= need - self.refute_tol)
            np.minimum.at(self.fine_need.reshape(-1), fidx[cand], need[cand])
            np.maximum.at(self.fine_occ.reshape(-1), fidx[cand], z_rep[cand])
            hard = keep & (keep.any(axis=1) & ~cand.any(axis=1))[:, None]
            if np.any(hard):
                np.maximum.at(self.fine_hard.reshape(-1), fidx[hard], z_rep[hard])
        self.updates += 1
        self._refresh()
        return self.grid


def _same(fast: ObstacleRecognizer, ref: ObstacleRecognizer, where: str) -> None:
    for name in _ARRAYS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.tobytes() == b.tobytes(), f"{name} differs {where}"
    for name in ("state", "height", "bound"):
        a, b = getattr(fast.grid, name), getattr(ref.grid, name)
        assert a.tobytes() == b.tobytes(), f"grid.{name} differs {where}"
    assert np.array_equal(fast.silent, ref.silent)


def _drive(poses, boxes, config, steps_per_pose=1, heading=None, **kw):
    """Feed the same readings to both; compare after each."""
    arr = UltrasonicArray(boxes, config=config)
    fast, ref = ObstacleRecognizer(config=config, **kw), WholeGrid(config=config, **kw)
    for k, (x, y, *hd) in enumerate(poses):
        h = hd[0] if hd else heading
        r = arr.measure(x, y, h)
        for _ in range(steps_per_pose):
            fast.update(r, x, y, h)
            ref.update(r, x, y, h)
        _same(fast, ref, f"after reading {k} at ({x!r}, {y!r}, {h!r})")
    return fast, ref


BOXES = [Box(0.55, 0.75, 0.25, 0.5, 0.2), Box(0.2, 0.3, 0.55, 0.7, 0.12)]


def test_drive_by_then_creep_is_bit_identical():
    """A drive past two boxes, then the servo's sub-micrometre creep (the paper run's shape)."""
    xs = list(np.linspace(0.1, 0.45, 25))
    poses = [(x, 0.1 + 0.4 * x) for x in xs]
    x, y = poses[-1]
    for k in range(40):  # exponentially decaying creep
        x += 3e-4 * 0.7**k
        y += 1e-4 * 0.7**k
        poses.append((x, y))
    poses += [(x, y)] * 3  # standing still
    fast, _ = _drive(poses, BOXES, SensorConfig())
    assert np.any(fast.grid.state == OCCUPIED)  # the case exercises echoes off a box
    assert any(m is not None for *_, m in fast._free_ref.values())  # and the creep shortcut


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_poses_noise_dropouts_headings(seed):
    rng = np.random.default_rng(seed)
    cfg = SensorConfig(noise_std=0.002, dropout_prob=0.1, spurious_prob=0.05, seed=seed)
    poses = []
    x, y = 0.3, 0.3
    for _ in range(40):
        if rng.random() < 0.5:  # a jump, or a creep below and across the shortcut's limit
            x, y = rng.uniform(0.0, 1.2), rng.uniform(0.0, 0.75)
        else:
            s = 10.0 ** rng.uniform(-9, -2.5)
            x, y = x + s * rng.standard_normal(), y + s * rng.standard_normal()
        poses.append((x, y, float(rng.uniform(-math.pi, math.pi))))
    boxes = [Box(0.4, 0.6, 0.1, 0.3, 0.25), Box(0.8, 0.9, 0.4, 0.7, 0.05)]
    _drive(poses, boxes, cfg)


def test_no_floor_in_range_and_cell_edges():
    """A short range (no echo is normal: free rays to r_max) and points on cell edges."""
    cfg = SensorConfig(r_max=0.5, resolution=0.0)
    poses = [(0.2 + 0.01 * k, 0.3) for k in range(6)]  # trolley on exact fine-cell edges
    poses += [(0.25 + 1e-13 * k, 0.3 - 1e-13 * k) for k in range(5)]
    fast, _ = _drive(poses, [Box(0.5, 0.7, 0.2, 0.4, 0.3)], cfg, steps_per_pose=2)
    assert not fast.floor_in_range


def test_pickled_state_continues_identically():
    """The caches are not part of a saved state; a restored recognizer goes on the same."""
    cfg = SensorConfig()
    arr = UltrasonicArray(BOXES, config=cfg)
    fast, ref = ObstacleRecognizer(config=cfg), WholeGrid(config=cfg)
    poses = [(0.3 + 1e-6 * k, 0.2) for k in range(10)]
    for k, (x, y) in enumerate(poses):
        r = arr.measure(x, y)
        if k == 5:
            blob = pickle.dumps(fast)
            assert len(blob) < 1_000_000  # no caches in it
            fast = pickle.loads(blob)
        fast.update(r, x, y)
        ref.update(r, x, y)
        _same(fast, ref, f"after reading {k}")


def test_reset_forgets_the_shortcut():
    cfg = SensorConfig()
    arr = UltrasonicArray(BOXES, config=cfg)
    fast = ObstacleRecognizer(config=cfg)
    r = arr.measure(0.3, 0.2)
    fast.update(r, 0.3, 0.2)
    fast.reset()
    ref = WholeGrid(config=cfg)
    fast.update(r, 0.3 + 1e-7, 0.2)  # within the creep limit of the forgotten reference
    ref.update(r, 0.3 + 1e-7, 0.2)
    _same(fast, ref, "after reset")


def test_small_workspace_and_coarse_cells():
    ws = Workspace(0.9, 0.6, 0.3)
    cfg = SensorConfig(heading=0.3)
    arr = UltrasonicArray([Box(0.5, 0.6, 0.2, 0.3, 0.15)], ws, cfg)
    fast = ObstacleRecognizer(ws, 0.1, cfg, fine_factor=4)
    ref = WholeGrid(ws, 0.1, cfg, fine_factor=4)
    for k in range(12):
        x, y = 0.2 + 0.02 * k + 1e-8 * k, 0.25
        r = arr.measure(x, y)
        fast.update(r, x, y)
        ref.update(r, x, y)
        _same(fast, ref, f"after reading {k}")
