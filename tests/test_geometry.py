"""Property tests of the geometry and the height grid against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import (
    Box,
    Workspace,
    boxes_array,
    cylinder_box_clearance,
    point_box_distance,
    ray_cast,
)
from crane_cosim.crane_components.grid import FREE, OCCUPIED, UNKNOWN, HeightGrid
from crane_cosim.crane_components.uss import first_hits
from hypothesis import assume, given, settings
from hypothesis import strategies as st


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats on a 1e-6 lattice (no subnormals whose squares underflow)."""
    return st.floats(lo, hi, allow_nan=False).map(lambda v: round(v, 6))


coord = fl(-0.2, 1.4)
# directions with some exactly zero components (axis-parallel rays are the tricky case)
comp = st.one_of(st.just(0.0), fl(-1.0, 1.0))


@st.composite
def boxes(draw, n_max: int = 4) -> list[Box]:
    out = []
    for _ in range(draw(st.integers(0, n_max))):
        x0 = draw(fl(0.0, 1.0))
        y0 = draw(fl(0.0, 0.6))
        out.append(
            Box(
                x0,
                x0 + draw(fl(0.01, 0.3)),
                y0,
                y0 + draw(fl(0.01, 0.3)),
                draw(fl(0.0, 0.35)),
            )
        )
    return out


def inside_any(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """For points p (m, 3): strictly inside (by tol) any box."""
    if lo.shape[0] == 0:
        return np.zeros(p.shape[0], dtype=bool)
    q = p[:, None, :]
    return np.any(np.all((q > lo + tol) & (q < hi - tol), axis=2), axis=1)


def on_surface(p: np.ndarray, box: Box, tol: float) -> bool:
    lo, hi = box.lower, box.upper
    if np.any(p < lo - tol) or np.any(p > hi + tol):
        return False
    return bool(np.any(np.abs(p - lo) <= tol) or np.any(np.abs(p - hi) <= tol))


# --------------------------------------------------------------------------- ray_cast


@settings(max_examples=300, deadline=None)
@given(
    bs=boxes(),
    o=st.tuples(coord, coord, fl(0.0, 0.7)),
    d=st.tuples(comp, comp, comp),
)
def test_ray_cast_hit_is_on_a_surface_and_nothing_before(bs, o, d) -> None:
    d = np.array(d)
    assume(np.linalg.norm(d) > 1e-3)
    o = np.array(o)
    lo, hi = boxes_array(bs)
    assume(not inside_any(o[None], lo, hi, tol=-1e-12)[0])  # origin outside (closed) boxes
    t = ray_cast(o, d, lo, hi)
    u = d / np.linalg.norm(d)
    # agrees with the vectorised version used by the sensor model
    t2 = first_hits(o, u[None], lo, hi)[0]
    assert t == pytest.approx(t2, rel=1e-12, abs=1e-12) or (math.isinf(t) and math.isinf(t2))
    # no box holds a point strictly before the hit (dense sampling along the ray)
    t_end = t if math.isfinite(t) else 3.0
    s = np.linspace(0.0, t_end, 400)[:-1]
    pts = o + s[:, None] * u
    assert not np.any(inside_any(pts, lo, hi, tol=1e-9))
    if math.isfinite(t):
        p = o + t * u
        tol = 1e-9 * max(1.0, t)
        assert abs(p[2]) <= tol or any(on_surface(p, b, tol) for b in bs)
    else:
        # no hit: the ray never goes below the floor and misses every box
        assert not (u[2] < 0.0)
        far = o + np.linspace(0.0, 5.0, 2000)[:, None] * u
        assert not np.any(inside_any(far, lo, hi, tol=1e-9))


@settings(max_examples=100, deadline=None)
@given(
    bs=boxes(n_max=3).filter(bool),
    f=st.tuples(*[fl(0.05, 0.95)] * 3),
    d=st.tuples(comp, comp, comp),
)
def test_ray_starting_inside_returns_zero(bs, f, d) -> None:
    d = np.array(d)
    assume(np.linalg.norm(d) > 1e-3)
    b = bs[0]
    assume(b.height > 0.0)
    o = b.lower + np.array(f) * (b.upper - b.lower)
    lo, hi = boxes_array(bs)
    assert ray_cast(o, d, lo, hi) == 0.0


def test_ray_cast_hand_cases() -> None:
    lo, hi = boxes_array([Box(0.5, 0.7, 0.2, 0.4, 0.1)])
    # straight down onto the top
    assert ray_cast(np.array([0.6, 0.3, 0.5]), np.array([0, 0, -1.0]), lo, hi) == pytest.approx(0.4)
    # straight down beside the box: floor
    assert ray_cast(np.array([0.6, 0.5, 0.5]), np.array([0, 0, -2.0]), lo, hi) == pytest.approx(0.5)
    # horizontal at y outside the box's y-range: regression for the zero-component bug
    assert math.isinf(ray_cast(np.array([0.0, 0.6, 0.05]), np.array([1.0, 0, 0]), lo, hi))
    # horizontal into the face
    assert ray_cast(np.array([0.0, 0.3, 0.05]), np.array([1.0, 0, 0]), lo, hi) == pytest.approx(0.5)
    with pytest.raises(ParameterError):
        ray_cast(np.zeros(3), np.zeros(3), lo, hi)


# --------------------------------------------------------------------------- point_box_distance


@settings(max_examples=200, deadline=None)
@given(bs=boxes(n_max=3).filter(bool), p=st.tuples(coord, coord, fl(-0.2, 0.6)))
def test_point_box_distance_matches_sampling(bs, p) -> None:
    p = np.array(p)
    lo, hi = boxes_array(bs)
    d = point_box_distance(p, lo, hi)
    rng = np.random.default_rng(0)
    for k in range(len(bs)):
        # brute force: distance to a dense sample of the box (grid incl. faces)
        g = [np.linspace(lo[k, i], hi[k, i], 25) for i in range(3)]
        pts = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
        brute = np.min(np.linalg.norm(pts - p, axis=1))
        spacing = np.linalg.norm((hi[k] - lo[k]) / 24)
        assert d[k] <= brute + 1e-12
        assert d[k] >= brute - spacing
        # no point of the box is nearer than d (random interior points)
        r = lo[k] + rng.random((500, 3)) * (hi[k] - lo[k])
        assert np.min(np.linalg.norm(r - p, axis=1)) >= d[k] - 1e-12
        # independent clamp formula, per axis
        q = np.array([min(max(p[i], lo[k, i]), hi[k, i]) for i in range(3)])
        assert d[k] == pytest.approx(math.dist(p, q), abs=1e-12)
        assert (d[k] == 0.0) == bool(np.all((p >= lo[k]) & (p <= hi[k])))


# --------------------------------------------------------------------------- cylinder clearance


def _overlap_by_sampling(c: np.ndarray, radius: float, height: float, b: Box, n: int = 120):
    """Whether cylinder and box interiors share a sampled point (deep inside both)."""
    # sample the box interior on a grid and test membership in the cylinder interior
    xs = np.linspace(b.x_min, b.x_max, n)[1:-1]
    ys = np.linspace(b.y_min, b.y_max, n)[1:-1]
    # z spacing below the 0.01 m decision band of the test (0.35 / 59 < 0.006 m)
    zs = np.linspace(0.0, b.height, 60)[1:-1]
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    r2 = (X - c[0]) ** 2 + (Y - c[1]) ** 2
    return bool(np.any((r2 < radius**2) & (Z > c[2]) & (Z < c[2] + height)))


#: One box and a load cylinder (bottom-face centre c, radius, height) [m].
_ONE_BOX_AND_CYLINDER = {
    "b": boxes(n_max=1).filter(bool).map(lambda x: x[0]),
    "c": st.tuples(coord, coord, fl(-0.1, 0.5)),
    "radius": fl(0.01, 0.15),
    "height": fl(0.01, 0.1),
}


@settings(max_examples=200, deadline=None)
@given(**_ONE_BOX_AND_CYLINDER)
def test_cylinder_clearance_sign(b, c, radius, height) -> None:
    assume(b.height > 0.02)
    c = np.array(c)
    g = cylinder_box_clearance(c, radius, height, b)
    # stay away from grazing contact where a finite sample cannot decide
    assume(abs(g) > 0.01)
    assert (g < 0.0) == _overlap_by_sampling(c, radius, height, b)


@settings(max_examples=200, deadline=None)
@given(**_ONE_BOX_AND_CYLINDER)
def test_cylinder_clearance_is_the_distance_when_apart(b, c, radius, height) -> None:
    c = np.array(c)
    g = cylinder_box_clearance(c, radius, height, b)
    assume(g > 0.0)
    # brute force: distance between sampled cylinder surface and the box (clamp)
    th = np.linspace(0.0, 2 * np.pi, 181)
    rr = np.linspace(0.0, radius, 12)
    zz = np.linspace(c[2], c[2] + height, 12)
    R, T, Z = np.meshgrid(rr, th, zz, indexing="ij")
    pts = np.stack([c[0] + R * np.cos(T), c[1] + R * np.sin(T), Z], axis=-1).reshape(-1, 3)
    lo, hi = b.lower, b.upper
    q = np.clip(pts, lo, hi)
    brute = np.min(np.linalg.norm(pts - q, axis=1))
    assert g <= brute + 1e-12
    assert g >= brute - radius * (1 - math.cos(math.pi / 180)) - radius / 11 - 1e-12


def test_cylinder_clearance_simple_configurations() -> None:
    b = Box(0.5, 0.7, 0.2, 0.4, 0.1)
    # beside the box at the same height: gap = horizontal distance - radius
    assert cylinder_box_clearance(np.array([0.3, 0.3, 0.0]), 0.05, 0.03, b) == pytest.approx(0.15)
    # above the box: gap = bottom - top
    assert cylinder_box_clearance(np.array([0.6, 0.3, 0.25]), 0.05, 0.03, b) == pytest.approx(0.15)
    # diagonal off a corner, above: hypot of both gaps
    c = np.array([0.8, 0.5, 0.2])
    expect = math.hypot(math.hypot(0.1, 0.1) - 0.05, 0.1)
    assert cylinder_box_clearance(c, 0.05, 0.03, b) == pytest.approx(expect)
    # resting on the floor in the box's middle: penetration = min(horizontal, vertical)
    g = cylinder_box_clearance(np.array([0.6, 0.3, 0.0]), 0.05, 0.03, b)
    assert g == pytest.approx(-0.03)
    # touching counts as clearance 0, not overlap
    assert cylinder_box_clearance(np.array([0.45, 0.3, 0.0]), 0.05, 0.03, b) == pytest.approx(0.0)


# --------------------------------------------------------------------------- height grid


@st.composite
def grids(draw) -> HeightGrid:
    g = HeightGrid()
    st_arr = draw(
        st.lists(
            st.sampled_from([UNKNOWN, FREE, OCCUPIED]), min_size=g.nx * g.ny, max_size=g.nx * g.ny
        )
    )
    g.state[:] = np.array(st_arr, dtype=np.int8).reshape(g.nx, g.ny)
    hs = draw(st.lists(fl(0.0, 0.35), min_size=g.nx * g.ny, max_size=g.nx * g.ny))
    g.height[:] = np.where(g.state == OCCUPIED, np.array(hs).reshape(g.nx, g.ny), 0.0)
    return g


@settings(max_examples=60, deadline=None)
@given(
    g=grids(),
    p=st.tuples(coord, coord, fl(0.0, 0.5)),
    unk=st.one_of(st.none(), fl(0.0, 0.35)),
)
def test_nearest_obstacle_vs_brute_force(g, p, unk) -> None:
    p = np.array(p)
    best, best_q = math.inf, None
    for i in range(g.nx):
        for j in range(g.ny):
            s = g.state[i, j]
            if s == OCCUPIED:
                h = g.height[i, j]
            elif s == UNKNOWN and unk is not None:
                h = unk
            else:
                continue
            lo = (i * g.cell, j * g.cell, 0.0)
            hi = ((i + 1) * g.cell, (j + 1) * g.cell, h)
            q = [min(max(p[k], lo[k]), hi[k]) for k in range(3)]
            d = math.dist(p, q)
            if d < best:
                best, best_q = d, q
    q, d = g.nearest_obstacle(p, unknown_as_height=unk)
    if best_q is None:
        assert q is None and math.isinf(d)
    else:
        assert d == pytest.approx(best, abs=1e-12)
        assert math.dist(q, p) == pytest.approx(d, abs=1e-12)


def test_grid_shape_and_cells() -> None:
    g = HeightGrid()
    assert (g.nx, g.ny) == (24, 15)
    assert g.cell_of(0.0, 0.0) == (0, 0)
    assert g.cell_of(1.2, 0.75) == (23, 14)
    assert g.cell_of(0.07, 0.12) == (1, 2)
    assert g.cell_of(-0.01, 0.1) is None
    g2 = HeightGrid(Workspace(0.33, 0.21, 0.3), cell=0.1)
    assert (g2.nx, g2.ny) == (4, 3)
    assert g.nearest_obstacle(np.zeros(3)) == (None, math.inf)
