"""Ultrasonic array and obstacle recognition against hand-computed geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.grid import FREE, OCCUPIED, UNKNOWN
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.uss import (
    DENSE_RINGS,
    FREE_RINGS,
    SENSOR_RINGS,
    SensorConfig,
    UltrasonicArray,
    cone_directions,
)

H = DEFAULT_PARAMETERS.suspension_height  # default mounting height, 0.665 m
D55 = math.radians(55.0)
STEEP = math.radians(55.0 + 7.5)
SHALLOW = math.radians(55.0 - 7.5)


def exact(**kw) -> SensorConfig:
    """Noise-free, unquantised configuration."""
    return SensorConfig(resolution=0.0, **kw)


# --------------------------------------------------------------------------- sensor geometry


def test_default_mounting_is_the_suspension_point() -> None:
    assert SensorConfig().height() == pytest.approx(0.665)
    assert SensorConfig(mount_height=0.5).height() == 0.5


def test_bearings_every_20_degrees_around_heading() -> None:
    b = SensorConfig(heading=0.3).bearings()
    np.testing.assert_allclose(b, 0.3 + np.radians(20.0) * np.arange(-3, 4))


def test_cone_rays_lie_within_the_beam_and_include_its_edges() -> None:
    bearing, dep, half = 0.7, math.radians(40.0), math.radians(7.5)
    d = cone_directions(np.array([bearing]), dep, half)[0]
    axis = np.array(
        [math.cos(dep) * math.cos(bearing), math.cos(dep) * math.sin(bearing), -math.sin(dep)]
    )
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    ang = np.arccos(np.clip(d @ axis, -1, 1))
    assert ang.max() == pytest.approx(half)
    assert ang.min() == pytest.approx(0.0, abs=1e-7)
    # steepest and shallowest rays of the cone are sampled
    depression = np.arcsin(-d[:, 2])
    assert depression.max() == pytest.approx(dep + half)
    assert depression.min() == pytest.approx(dep - half)


def test_narrow_cone_axis_on_floor() -> None:
    cfg = exact(beam_deg=1e-4)
    a = UltrasonicArray([], config=cfg)
    np.testing.assert_allclose(a.true_ranges(0.3, 0.4), H / math.sin(D55), rtol=1e-6)


def test_flat_floor_first_echo_comes_from_the_steepest_ray() -> None:
    a = UltrasonicArray([], config=exact())
    r = a.measure(0.3, 0.4)
    np.testing.assert_allclose(r, H / math.sin(STEEP), rtol=1e-12)
    assert a.valid.all()


def test_box_top_in_the_axis() -> None:
    h = 0.2
    x_t, y_t = 0.1, 0.375
    x_axis = x_t + (H - h) / math.tan(D55)  # where the axis meets the top plane
    box = Box(x_axis - 0.05, x_axis + 0.05, y_t - 0.05, y_t + 0.05, h)
    a = UltrasonicArray([box], config=exact(beam_deg=1e-4, count=1))
    assert a.measure(x_t, y_t)[0] == pytest.approx((H - h) / math.sin(D55), rel=1e-6)
    # full beam over a large top: the steepest ray reaches it first
    big = Box(0.3, 1.2, 0.0, 0.75, h)
    a = UltrasonicArray([big], config=exact(count=1))
    assert a.measure(x_t, y_t)[0] == pytest.approx((H - h) / math.sin(STEEP), rel=1e-12)


def test_off_axis_face_gives_the_first_echo() -> None:
    # A tall wall whose front face (plane x = x_t + X) only the upper half of the
    # cone reaches before the floor: the shallowest ray (depression 47.5 deg)
    # hits it first, at X / cos(47.5 deg), below the wall's top.
    x_t, y_t, X, h = 0.1, 0.375, 0.48, 0.2
    assert 0.0 < H - X * math.tan(SHALLOW) < h  # hit point is on the face
    assert X / math.cos(SHALLOW) < H / math.sin(STEEP)  # before the floor echo
    assert (H - h) / math.tan(SHALLOW) < X  # shallowest ray passes below the top edge
    wall = Box(x_t + X, 1.0, 0.0, 0.75, h)
    a = UltrasonicArray([wall], config=exact(count=1))
    assert a.measure(x_t, y_t)[0] == pytest.approx(X / math.cos(SHALLOW), rel=1e-12)
    # the axis alone would have seen the floor
    assert H / math.sin(D55) > X / math.cos(SHALLOW)


def test_side_sensor_sees_a_box_the_middle_one_misses() -> None:
    # a box at bearing -40 deg (sensor k = 1) at the floor footprint of that sensor
    x_t, y_t = 0.2, 0.6
    rho = H / math.tan(STEEP)
    b = -math.radians(40.0)
    cx, cy = x_t + rho * math.cos(b), y_t + rho * math.sin(b)
    box = Box(cx - 0.03, cx + 0.03, cy - 0.03, cy + 0.03, 0.1)
    a = UltrasonicArray([box], config=exact())
    r = a.measure(x_t, y_t)
    floor = H / math.sin(STEEP)
    assert r[1] < floor - 0.05
    np.testing.assert_allclose(r[[0, 3, 5, 6]], floor)


def test_mount_offset_and_heading() -> None:
    cfg = exact(count=1, heading=math.pi / 2, mount_offset=0.1, beam_deg=1e-4)
    a = UltrasonicArray([Box(0.2, 0.4, 0.3, 0.75, 0.1)], config=cfg)
    # facing +y from (0.3, 0.1) with 0.1 m offset: axis meets z = 0.1 at y = 0.2 + 0.565/tan55
    y_hit = 0.2 + (H - 0.1) / math.tan(D55)
    assert 0.3 < y_hit < 0.75
    assert a.measure(0.3, 0.1)[0] == pytest.approx((H - 0.1) / math.sin(D55), rel=1e-6)
    np.testing.assert_allclose(a.origin(0.3, 0.1), [0.3, 0.2, H], atol=1e-12)


# --------------------------------------------------------------------------- limits, noise


def test_no_echo_reads_r_max() -> None:
    a = UltrasonicArray([], config=exact(r_max=0.5))
    r = a.measure(0.3, 0.3)
    np.testing.assert_array_equal(r, 0.5)
    assert not a.valid.any()


def test_too_close_reads_r_min() -> None:
    # sensors 10 mm above a box top: true range 0.01 / sin(62.5 deg) < r_min
    cfg = exact(mount_height=0.345)
    a = UltrasonicArray([Box(0.0, 1.2, 0.0, 0.75, 0.335)], config=cfg)
    assert a.true_ranges(0.5, 0.4)[0] == pytest.approx(0.01 / math.sin(STEEP))
    r = a.measure(0.5, 0.4)
    np.testing.assert_array_equal(r, 0.02)
    assert a.valid.all()


def test_quantisation() -> None:
    res = 0.01
    a = UltrasonicArray([], config=SensorConfig(resolution=res))
    r = a.measure(0.3, 0.3)
    true = H / math.sin(STEEP)  # 0.7497...
    np.testing.assert_allclose(r, round(true / res) * res, atol=1e-12)
    np.testing.assert_allclose(r, 0.75, atol=1e-12)


def test_noise_is_seeded_and_reproducible() -> None:
    cfg = SensorConfig(noise_std=0.01, dropout_prob=0.1, seed=7)
    box = [Box(0.5, 0.7, 0.2, 0.5, 0.15)]
    a, b = UltrasonicArray(box, config=cfg), UltrasonicArray(box, config=cfg)
    xs = np.linspace(0.05, 0.4, 50)
    ra = np.array([a.measure(x, 0.35) for x in xs])
    rb = np.array([b.measure(x, 0.35) for x in xs])
    np.testing.assert_array_equal(ra, rb)
    a.reset()
    np.testing.assert_array_equal(np.array([a.measure(x, 0.35) for x in xs]), ra)
    c = UltrasonicArray(box, config=SensorConfig(noise_std=0.01, dropout_prob=0.1, seed=8))
    assert not np.array_equal(np.array([c.measure(x, 0.35) for x in xs]), ra)


def test_noise_statistics() -> None:
    sigma, n = 0.01, 2000
    a = UltrasonicArray([], config=SensorConfig(noise_std=sigma, resolution=0.0, seed=3))
    r = np.array([a.measure(0.3, 0.3) for _ in range(n)]).ravel()
    true = H / math.sin(STEEP)
    e = r - true
    # mean within 5 standard errors, std within 5 %
    assert abs(e.mean()) < 5 * sigma / math.sqrt(e.size)
    assert e.std(ddof=1) == pytest.approx(sigma, rel=0.05)
    # roughly Gaussian: 68 % within one sigma
    assert np.mean(np.abs(e) < sigma) == pytest.approx(0.6827, abs=0.02)


def test_dropouts() -> None:
    p, n = 0.3, 1000
    a = UltrasonicArray([], config=SensorConfig(dropout_prob=p, seed=11))
    r = np.array([a.measure(0.3, 0.3) for _ in range(n)])
    lost = r == 4.0
    k = lost.size
    # binomial: within 5 standard deviations
    assert abs(lost.mean() - p) < 5 * math.sqrt(p * (1 - p) / k)
    np.testing.assert_allclose(r[~lost], 0.75, atol=1e-12)
    a = UltrasonicArray([], config=SensorConfig(dropout_prob=1.0))
    np.testing.assert_array_equal(a.measure(0.3, 0.3), 4.0)
    assert not a.valid.any()


# --------------------------------------------------------------------------- bad arguments


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"beam_deg": -1.0}, "beam_deg"),
        ({"beam_deg": 0.0}, "beam_deg"),
        ({"r_max": 0.01}, "r_max"),
        ({"r_min": -0.1}, "r_min"),
        ({"resolution": -0.001}, "resolution"),
        ({"noise_std": float("nan")}, "noise_std"),
        ({"dropout_prob": 1.5}, "dropout_prob"),
        ({"count": 0}, "count"),
        ({"count": 2.5}, "count"),
        ({"seed": -1}, "seed"),
        ({"depression_deg": 85.0}, "depression_deg"),
        ({"mount_height": 0.0}, "mount_height"),
        ({"heading": float("inf")}, "heading"),
    ],
)
def test_bad_config(kw: dict, name: str) -> None:
    with pytest.raises(ParameterError) as ei:
        SensorConfig(**kw)
    assert ei.value.name == name


def test_bad_inputs() -> None:
    a = UltrasonicArray([])
    with pytest.raises(InputError) as ei:
        a.measure(float("nan"), 0.2)
    assert ei.value.name == "x_t"
    with pytest.raises(InputError) as ei:
        a.measure(0.2, float("inf"))
    assert ei.value.name == "y_t"
    with pytest.raises(ParameterError) as ei:
        UltrasonicArray([Box(1.1, 1.3, 0.1, 0.2, 0.1)])
    assert ei.value.name == "obstacle.x"
    with pytest.raises(ParameterError) as ei:
        UltrasonicArray([Box(0.1, 0.3, 0.1, 0.2, 0.5)])
    assert ei.value.name == "obstacle.height"
    rec = ObstacleRecognizer()
    with pytest.raises(InputError) as ei:
        rec.update(np.ones(6), 0.1, 0.1)
    assert ei.value.name == "ranges"
    with pytest.raises(InputError) as ei:
        rec.update(np.full(7, np.nan), 0.1, 0.1)
    assert ei.value.name == "ranges"
    with pytest.raises(InputError) as ei:
        rec.update(np.ones(7), float("nan"), 0.1)
    assert ei.value.name == "x_t"
    with pytest.raises(ParameterError) as ei:
        ObstacleRecognizer(floor_tol=-1.0)
    assert ei.value.name == "floor_tol"


# --------------------------------------------------------------------------- recognition


def drive(boxes, cfg, xs, y_t, rec=None, check=None):
    """Drive the trolley along x, fusing every reading; returns the recognizer."""
    a = UltrasonicArray(boxes, config=cfg)
    rec = rec or ObstacleRecognizer(config=cfg)
    for x in xs:
        g = rec.update(a.measure(x, y_t), x, y_t)
        if check is not None:
            check(g)
    return rec


def cells_inside(box: Box, cell: float = 0.05) -> list[tuple[int, int]]:
    """Grid cells whose footprint lies entirely inside the box footprint."""
    out = []
    for i in range(int(box.x_min / cell) - 1, int(box.x_max / cell) + 2):
        for j in range(int(box.y_min / cell) - 1, int(box.y_max / cell) + 2):
            if (
                i * cell >= box.x_min - 1e-9
                and (i + 1) * cell <= box.x_max + 1e-9
                and j * cell >= box.y_min - 1e-9
                and (j + 1) * cell <= box.y_max + 1e-9
            ):
                out.append((i, j))
    return out


def test_recognised_height_under_a_narrow_axis_on_a_box_top() -> None:
    h, x_t, y_t = 0.15, 0.2, 0.375
    cfg = exact(count=1, beam_deg=1e-4)
    rec = ObstacleRecognizer(config=cfg)
    g = rec.update(np.array([(H - h) / math.sin(D55)]), x_t, y_t)
    i, j = int((x_t + (H - h) / math.tan(D55)) / 0.05), int(y_t / 0.05)
    assert g.state[i, j] == OCCUPIED
    assert g.height[i, j] == pytest.approx(h, abs=1e-4)
    assert np.count_nonzero(g.state == OCCUPIED) == 1


def test_floor_reading_frees_the_footprint_and_occupies_nothing() -> None:
    cfg = SensorConfig()
    xs = np.arange(0.05, 0.5, 0.002)
    rec = drive([], cfg, xs, 0.375)
    g = rec.grid
    assert not np.any(g.state == OCCUPIED)
    # the middle sensor's steepest ray meets the floor H/tan(62.5 deg) ahead
    rho = H / math.tan(STEEP)
    for x in np.arange(xs[0] + rho + 0.05, xs[-1] + rho - 0.05, 0.05):
        assert g.state[g.cell_of(x, 0.375)] == FREE
    # nothing behind the start was ever seen (all bearings within +-73 deg of +x)
    assert np.all(g.state[: int(0.05 / 0.05), :] == UNKNOWN)
    assert np.all(g.state[g.cell_of(xs[-1] + 0.6, 0.375)[0] :, :] == UNKNOWN)


def test_noisy_floor_creates_no_phantoms() -> None:
    cfg = SensorConfig(noise_std=0.003, dropout_prob=0.1, seed=5)
    rec = drive([], cfg, np.arange(0.05, 0.6, 0.002), 0.375)
    assert not np.any(rec.grid.state == OCCUPIED)
    assert np.count_nonzero(rec.grid.state == FREE) > 30


def test_box_in_the_path_is_recognised() -> None:
    h = 0.2
    box = Box(0.6, 0.8, 0.25, 0.5, h)
    cfg = SensorConfig()
    rec = drive([box], cfg, np.arange(0.05, 0.5, 0.002), 0.375)
    g = rec.grid
    inside = cells_inside(box)
    assert len(inside) == 20
    bound = cfg.resolution  # documented: exact top up to quantisation
    for c in inside:
        assert g.state[c] == OCCUPIED
        assert h - cfg.resolution <= g.height[c] <= h + bound
    # nothing anywhere exceeds the tallest obstacle by more than the bound
    assert g.height.max() <= h + bound
    # cells behind the start stay unknown
    assert np.all(g.state[0, :] == UNKNOWN)


def test_conservative_under_noise_and_dropouts() -> None:
    h = 0.12
    boxes = [Box(0.6, 0.8, 0.25, 0.5, h), Box(0.415, 0.485, 0.62, 0.69, 0.08)]
    cfg = SensorConfig(noise_std=0.003, dropout_prob=0.2, seed=21)
    inside = cells_inside(boxes[0])
    # cells overlapping a box by at least 1 cm in x and y
    overlap = []
    for b in boxes:
        for i in range(24):
            for j in range(15):
                ox = min((i + 1) * 0.05, b.x_max) - max(i * 0.05, b.x_min)
                oy = min((j + 1) * 0.05, b.y_max) - max(j * 0.05, b.y_min)
                if ox >= 0.01 and oy >= 0.01:
                    overlap.append((i, j))
    assert len(overlap) == 20 + 4

    def never_free(g):
        for c in overlap:
            assert g.state[c] != FREE

    rec = drive(boxes, cfg, np.arange(0.05, 0.5, 0.002), 0.375, check=never_free)
    g = rec.grid
    bound = cfg.resolution + 5 * cfg.noise_std
    for c in inside:
        assert g.state[c] == OCCUPIED
        assert h - cfg.resolution <= g.height[c] <= h + bound
    for c in overlap[20:]:
        assert g.state[c] == OCCUPIED


def test_lost_echoes_are_ignored_when_the_floor_is_in_range() -> None:
    rec = ObstacleRecognizer()
    assert rec.floor_in_range
    g = rec.update(np.full(7, 4.0), 0.3, 0.3)
    assert np.all(g.state == UNKNOWN)
    assert np.all(np.isinf(rec.ceiling))


def test_no_echo_frees_the_beam_when_the_floor_is_out_of_range() -> None:
    cfg = SensorConfig(r_max=0.5)
    rec = ObstacleRecognizer(config=cfg)
    assert not rec.floor_in_range
    x_t, y_t = 0.2, 0.375
    g = rec.update(np.full(7, 0.5), x_t, y_t)
    # nothing is occupied; the beams end 0.2 m above the floor, so nothing is FREE either
    assert not np.any(g.state == OCCUPIED)
    assert np.all(g.state == UNKNOWN)
    # the cell under the middle axis 0.45 m out has a ceiling no higher than the axis there
    t = 0.45
    c = g.cell_of(x_t + t * math.cos(D55), y_t)
    assert rec.ceiling[c] <= H - t * math.sin(D55) + 1e-9
    assert rec.ceiling[c] > 0.15


def test_spurious_short_echo_errs_on_occupied() -> None:
    cfg = SensorConfig()
    rec = drive([], cfg, np.arange(0.05, 0.3, 0.002), 0.375)
    assert not np.any(rec.grid.state == OCCUPIED)
    r = np.full(7, round(H / math.sin(STEEP) / 0.003) * 0.003)
    r[3] = 0.6  # a spurious echo on the middle sensor
    g = rec.update(r, 0.3, 0.375)
    z_e = H - 0.6 * math.sin(STEEP)
    occ = g.state == OCCUPIED
    assert np.any(occ)
    assert g.height[occ].max() == pytest.approx(z_e, abs=1e-9)


def test_repeated_readings_are_idempotent() -> None:
    box = [Box(0.6, 0.8, 0.25, 0.5, 0.2)]
    a = UltrasonicArray(box)
    r = a.measure(0.3, 0.375)
    rec = ObstacleRecognizer()
    g1 = rec.update(r, 0.3, 0.375).copy()
    for _ in range(5):
        g2 = rec.update(r, 0.3, 0.375)
    np.testing.assert_array_equal(g1.state, g2.state)
    np.testing.assert_array_equal(g1.height, g2.height)
    rec.reset()
    assert np.all(rec.grid.state == UNKNOWN)


def test_custom_workspace_and_cell() -> None:
    ws = Workspace(0.6, 0.4, 0.3)
    rec = ObstacleRecognizer(workspace=ws, cell=0.1)
    assert rec.grid.state.shape == (6, 4)
    a = UltrasonicArray([Box(0.4, 0.6, 0.0, 0.4, 0.1)], workspace=ws)
    g = rec.update(a.measure(0.05, 0.2), 0.05, 0.2)
    assert g.state.shape == (6, 4)
    assert np.any(g.state == OCCUPIED)


# --------------------------------------------------------------------------- attribution rules


def _cap(x_t: float, y_t: float, r: float) -> np.ndarray:
    """Cap points of a single +x sensor at range r (the recognizer's 61-ray pattern)."""
    d = cone_directions(np.array([0.0]), D55, math.radians(7.5), DENSE_RINGS)[0]
    return np.array([x_t, y_t, H]) + r * d


def test_a_cap_point_above_the_free_rays_is_not_a_reflector() -> None:
    # Free rays have passed everywhere at c. An echo at r has its lowest cap point at
    # z_e < c and its highest above c: only cap points no higher than c (+ tol) can be
    # the reflector (a column reaching them would have blocked those free rays).
    cfg = exact(count=1)
    rec = ObstacleRecognizer(config=cfg, free_margin=10.0)  # no free rays from readings
    c, r, x_t, y_t = 0.26, 0.5, 0.2, 0.375
    rec.fine_ceiling[:] = c
    z_e = H - r * math.sin(STEEP)
    cap = _cap(x_t, y_t, r)
    assert z_e < c < cap[:, 2].max() - 0.02  # the rule matters for this geometry
    g = rec.update(np.array([r]), x_t, y_t)
    cells = {(int(p[0] // 0.05), int(p[1] // 0.05)) for p in cap}
    low = {(int(p[0] // 0.05), int(p[1] // 0.05)) for p in cap if p[2] <= c + rec.refute_tol}
    assert low and cells - low  # some cap cells hold only points above c
    occupied = {tuple(ij) for ij in np.argwhere(g.state == OCCUPIED)}
    assert occupied == low
    for ij in low:
        assert g.height[ij] == pytest.approx(z_e, abs=1e-9)


def test_a_refuted_hypothesis_does_not_hide_a_later_consistent_one() -> None:
    cfg = exact(count=1)
    rec = ObstacleRecognizer(config=cfg, free_margin=10.0)
    y_t = 0.375
    r1, r2 = 0.5, 0.6
    x1 = 0.3
    x2 = x1 - (r2 - r1) * math.cos(STEEP)  # both steepest cap points at the same spot
    z1, z2 = H - r1 * math.sin(STEEP), H - r2 * math.sin(STEEP)
    spot = _cap(x1, y_t, r1)[1 + 6 + 12 + 18]  # first ray of the outer ring: the steepest
    assert spot[2] == pytest.approx(z1)
    assert _cap(x2, y_t, r2)[1 + 6 + 12 + 18][:2] == pytest.approx(spot[:2])
    ij = (int(spot[0] // 0.05), int(spot[1] // 0.05))
    g = rec.update(np.array([r1]), x1, y_t)
    assert g.state[ij] == OCCUPIED and g.height[ij] == pytest.approx(z1)
    # free rays pass everywhere at 0.18 m: the first echo's hypotheses are refuted ...
    c = 0.18
    assert z2 < c < z1 - rec.refute_tol
    rec.fine_ceiling[:] = np.minimum(rec.fine_ceiling, c)
    rec.refresh()  # evidence written from outside
    g = rec.update(np.array([cfg.r_max]), x1, y_t)  # a lost echo: nothing but a refresh
    assert not np.any(g.state == OCCUPIED)
    # ... and a later echo whose lowest point fits under them is kept at that spot
    g = rec.update(np.array([r2]), x2, y_t)
    assert g.state[ij] == OCCUPIED
    assert g.height[ij] == pytest.approx(z2, abs=1e-9)


def test_the_sensor_samples_every_ray_the_recognizer_takes_as_free() -> None:
    # the recognizer assumes the whole cone free up to the echo: a simulated cone with
    # fewer rays could see through a box corner between its rays
    assert set(FREE_RINGS) <= set(SENSOR_RINGS)
    a = UltrasonicArray([], config=exact())
    assert a.directions().shape == (7, sum(n for _, n in FREE_RINGS), 3)


def test_readings_at_a_repeated_pose_reuse_the_casts_and_keep_the_noise_stream() -> None:
    """measure() skips the ray casts at an unchanged pose: same readings, same noise draws.

    Reference: a twin array whose reuse is defeated before every reading (it casts
    every time), fed the same poses (still stretches, moves, a turned fan).
    """
    boxes = [Box(0.40, 0.55, 0.20, 0.35, 0.20), Box(0.75, 0.90, 0.45, 0.60, 0.12)]
    cfg = SensorConfig(noise_std=0.003, dropout_prob=0.1, spurious_prob=0.05, seed=5)
    fast, ref = UltrasonicArray(boxes, config=cfg), UltrasonicArray(boxes, config=cfg)
    poses = [(0.1, 0.1, None)] * 5 + [(0.2, 0.15, None), (0.2, 0.15, None), (0.3, 0.2, 0.4)]
    poses += [(0.3, 0.2, 0.4)] * 3 + [(0.3, 0.2, None), (0.5, 0.1, None)] * 2
    casts = 0
    cast = fast.true_ranges

    def counting(*a: float | None) -> np.ndarray:
        nonlocal casts
        casts += 1
        return cast(*a)

    fast.true_ranges = counting  # type: ignore[method-assign]
    for x, y, h in poses:
        ref._last_pose = None  # defeat the reuse: the reference casts every time
        a, b = fast.measure(x, y, h), ref.measure(x, y, h)
        assert np.array_equal(a, b)
        assert np.array_equal(fast.valid, ref.valid)
    assert casts == 7  # one per change of pose (of 15 readings)
