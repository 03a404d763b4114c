"""UltrasonicArray.true_ranges (floor cached per bearing, far boxes skipped) against the plain
cast of every ray against every box, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray, first_hits


def _plain(arr: UltrasonicArray, x: float, y: float, h: float | None) -> np.ndarray:
    d = arr.directions(h)
    n, m, _ = d.shape
    t = first_hits(arr.origin(x, y, h), d.reshape(n * m, 3), arr._lo, arr._hi)
    return t.reshape(n, m).min(axis=1)


def _random_boxes(rng: np.random.Generator, k: int) -> list[Box]:
    out = []
    for _ in range(k):
        x0, y0 = rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.6)
        out.append(
            Box(
                x0,
                x0 + rng.uniform(0.01, 0.2),
                y0,
                y0 + rng.uniform(0.01, 0.15),
                rng.uniform(0.01, 0.35),
            )
        )
    return out


@pytest.mark.parametrize("seed", range(4))
def test_true_ranges_equal_the_plain_cast(seed):
    rng = np.random.default_rng(seed)
    cfg = SensorConfig(heading=float(rng.uniform(-math.pi, math.pi)))
    arr = UltrasonicArray(_random_boxes(rng, int(rng.integers(0, 6))), config=cfg)
    skipped = hit = 0
    for _ in range(60):
        x, y = float(rng.uniform(0.0, 1.2)), float(rng.uniform(0.0, 0.75))
        h = None if rng.random() < 0.5 else float(rng.uniform(-math.pi, math.pi))
        fast, plain = arr.true_ranges(x, y, h), _plain(arr, x, y, h)
        assert fast.tobytes() == plain.tobytes(), (x, y, h)
        floor = arr._fan(h)[1]
        skipped += bool(np.all(fast == floor))
        hit += bool(np.any(fast < floor))
    assert skipped and (hit or not arr.obstacles)  # both paths were taken


def test_a_box_at_the_edge_of_the_fans_reach():
    """A box just inside and just outside the farthest floor point of the fan ahead."""
    cfg = SensorConfig()
    base = UltrasonicArray([], config=cfg)
    hull = base._fan(None)[2]
    o = base.origin(0.2, 0.375)
    for dx in (-1e-6, 0.0, 1e-6, 1e-3):
        x0 = float(o[0] + hull[1][:, 0].max() + dx)
        arr = UltrasonicArray([Box(x0, min(x0 + 0.1, 1.2), 0.3, 0.45, 0.3)], config=cfg)
        assert arr.true_ranges(0.2, 0.375).tobytes() == _plain(arr, 0.2, 0.375, None).tobytes()


def test_rays_that_miss_the_floor_never_skip_boxes():
    cfg = SensorConfig(depression_deg=0.0)  # half the cone points up: no floor reach
    arr = UltrasonicArray([Box(1.0, 1.1, 0.3, 0.45, 0.34)], config=cfg)
    assert arr._fan(None)[2] is None
    r = arr.true_ranges(0.2, 0.375)
    assert r.tobytes() == _plain(arr, 0.2, 0.375, None).tobytes()
    assert np.isfinite(r).any()
