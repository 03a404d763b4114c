"""Occupancy recognition (crane_cosim.crane_components.occupancy) on crafted echoes and drives."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.geometry import Box
from crane_cosim.crane_components.occupancy import OccupancyRecognizer
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.planner import PlannerConfig
from crane_cosim.crane_components.route import RouteSearch
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray

MARGIN = PlannerConfig().margin(P)
REACH = P.load_radius + MARGIN  # the load axis must keep this from every column


def sweep(boxes, cfg, xs, y, headings=(0.0, 0.35, -0.35)):
    """Readings of the simulated array along a straight pass, fused into a recognizer."""
    arr = UltrasonicArray(boxes, config=cfg)
    rec = OccupancyRecognizer(config=cfg)
    for x in xs:
        for h in headings:
            rec.update(arr.measure(x, y, h), x, y, h)
    return rec


def test_free_cone_matches_a_direct_angle_test() -> None:
    """The closed-form carve equals the lowest point of each centre's vertical line
    that is within the half angle of the axis (arccos test) and the range."""
    cfg = SensorConfig(resolution=0.0, count=1)
    rec = OccupancyRecognizer(config=cfg, free_margin=0.0)
    r, o = 0.6, np.array([0.3, 0.4, rec.H])
    rec.update(np.array([r]), o[0], o[1], 0.0)
    dep, half = math.radians(55.0), math.radians(7.5)
    axis = np.array([math.cos(dep), 0.0, -math.sin(dep)])
    z = np.arange(0.0, rec.Z + 1e-9, 0.0005)
    ii, jj = np.nonzero(np.ones(rec.ceiling.shape, dtype=bool))
    sel = (np.abs(rec.xc[ii] - 0.6) < 0.35) & (np.abs(rec.yc[jj] - 0.4) < 0.15)
    ii, jj = ii[sel], jj[sel]
    v = np.stack(
        [
            np.broadcast_to((rec.xc[ii] - o[0])[:, None], (ii.size, z.size)),
            np.broadcast_to((rec.yc[jj] - o[1])[:, None], (ii.size, z.size)),
            np.broadcast_to(z[None, :] - o[2], (ii.size, z.size)),
        ],
        axis=-1,
    )
    n = np.linalg.norm(v, axis=-1)
    ang = np.arccos(np.clip(v @ axis / n, -1.0, 1.0))
    inside = (ang <= half) & (n <= r)
    ref = np.where(inside.any(axis=1), np.where(inside, z[None, :], np.inf).min(axis=1), np.inf)
    got = rec.ceiling[ii, jj]
    assert np.isfinite(ref).sum() > 100
    # equal up to the 0.5 mm height step (cells whose line only grazes the cone may
    # fall between the steps: there the reference sees nothing)
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], atol=0.0006)
    assert np.all(np.isinf(got[~fin]) | (got[~fin] > 0.0))


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_a_box_is_recognised(noise: float) -> None:
    box = Box(0.55, 0.67, 0.25, 0.45, 0.12)
    rec = sweep([box], SensorConfig(noise_std=noise, seed=4), np.arange(0.05, 0.5, 0.01), 0.35)
    occ = rec.occupied
    h = rec.heights()
    xs, ys = np.meshgrid(rec.xc, rec.yc, indexing="ij")
    top = (xs > 0.56) & (xs < 0.66) & (ys > 0.26) & (ys < 0.44)
    assert occ[top].mean() > 0.5  # much of the top, seen from the approach ...
    # ... and, grown by the load's reach, all of it: no lattice node over the top
    # lets the load pass below the box's height plus the margin
    rs = RouteSearch(
        rec.workspace,
        rec.fine,
        np.array([1.0, 0.35, 0.2]),
        P.load_radius,
        P.load_height,
        MARGIN,
        0.03,
        0.01,
    )
    z_req = rs.required_height(rec.heights())
    assert np.all(z_req[top] >= box.height + MARGIN - 0.005)
    # heights: upper bounds of the true top, within a few centimetres
    assert np.all(h[top & occ] >= box.height - 0.005)
    assert np.median(h[top & occ]) < box.height + 0.035
    # on floor seen down to floor_tol (before the box) no column rises above the
    # noise band: a hypothesis survives only within refute_tol of a free cone
    floor = (xs < 0.45) & (rec.ceiling <= rec.floor_tol)
    assert np.any(floor)
    assert np.all(h[floor] <= rec.floor_tol + 2.0 * rec.refute_tol + 1e-12)
    if noise == 0.0:
        assert not np.any(occ[floor])


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_a_gap_10_mm_wider_than_needed_stays_open(noise: float) -> None:
    """Two tall walls across x = 0.60 .. 0.66 leave a gap of 2 (R + margin) + 10 mm;
    the trolley drives toward the gap's centre with the fan aimed through it.
    The recognised map must still hold a route through the gap."""
    gap = 2.0 * REACH + 0.010
    yc = 0.375
    lo_w = Box(0.60, 0.66, 0.0, yc - gap / 2, 0.33)
    hi_w = Box(0.60, 0.66, yc + gap / 2, 0.75, 0.33)
    cfg = SensorConfig(noise_std=noise, seed=7)
    rec = sweep([lo_w, hi_w], cfg, np.arange(0.15, 0.42, 0.005), yc, (0.0, 0.12, -0.12))
    assert np.any(rec.occupied)  # the walls are seen
    rs = RouteSearch(
        rec.workspace,
        rec.fine,
        np.array([1.0, yc, 0.2]),
        P.load_radius,
        P.load_height,
        MARGIN,
        0.03,
        0.01,
    )
    rs.update(rec.heights())
    route = rs.route(np.array([0.40, yc, 0.2]))
    assert route.found, route.reason
    # it goes through the gap (not around: the walls span the workspace)
    at = np.abs(route.xy[:, 0] - 0.63) < 0.01
    assert np.all(np.abs(route.xy[at, 1] - yc) < 0.01)


def test_floor_and_dropouts_mark_nothing() -> None:
    cfg = SensorConfig(noise_std=0.003, dropout_prob=0.3, seed=2)
    rec = sweep([], cfg, np.arange(0.1, 0.6, 0.01), 0.35)
    assert not np.any(rec.occupied)
    assert np.any(rec.bound() == 0.0)  # floor seen free


def _tall_top_rec(route_hits):
    """A tall box whose top (0.345 m) lies within the free margin of the workspace
    top: its echoes name the top cells, but no free cone inside the workspace can
    come down onto them, so they stay unconfirmed."""
    box = Box(0.55, 0.75, 0.25, 0.50, 0.345)
    cfg = SensorConfig(seed=5)
    arr = UltrasonicArray([box], config=cfg)
    rec = OccupancyRecognizer(config=cfg, route_hits=route_hits)
    for x in np.arange(0.20, 0.45, 0.01):
        for h in (0.0, 0.3, -0.3):
            rec.update(arr.measure(x, 0.375, h), x, 0.375, h)
    xs, ys = np.meshgrid(rec.xc, rec.yc, indexing="ij")
    top = (xs > box.x_min) & (xs < box.x_max) & (ys > box.y_min) & (ys < box.y_max)
    return rec, top


def test_route_map_keeps_well_named_unconfirmed_hypotheses() -> None:
    """Default ``route_hits`` (2): every occupied cell is in the route map, so a
    route is not planned through a tall top that no cone could come down to;
    ``route_hits=None`` (confirmed only) leaves those cells out. The guard map
    blocks them either way (the rule only changes which route is tried)."""
    rec, top = _tall_top_rec(2)
    unconf = rec.occupied & ~rec.confirmed & top
    assert np.count_nonzero(unconf) >= 20  # the crafted situation arises
    assert np.all(np.isinf(rec.ceiling[unconf]))  # never carved: no free cone came down
    rh = rec.route_heights()
    np.testing.assert_array_equal(rh > 0.0, rec.occupied)
    assert np.all(rh[unconf] >= 0.345 - 1e-9)  # at least the hypothesis
    rec0, _ = _tall_top_rec(None)
    np.testing.assert_array_equal(rec0.occupied, rec.occupied)  # same evidence
    rh0 = rec0.route_heights()
    assert np.all(rh0[unconf] == 0.0)
    np.testing.assert_array_equal(rh0 > 0.0, rec0.confirmed)
    for r in (rec, rec0):
        assert np.all(r.bound()[unconf] >= 0.345 - 1e-9)


def test_route_hits_counts_echoes() -> None:
    """``route_hits = k`` keeps only the unconfirmed cells named by at least k echoes."""
    rec, _ = _tall_top_rec(2)
    k = int(np.median(rec.hits[rec.occupied & ~rec.confirmed]))
    rec_k, _ = _tall_top_rec(k)
    keep = rec_k.route_heights() > 0.0
    want = rec_k.confirmed | (rec_k.occupied & (rec_k.hits >= k))
    np.testing.assert_array_equal(keep, want)
    assert np.any(rec_k.occupied & ~keep)  # some hypotheses have fewer echoes
    with pytest.raises(ParameterError):
        OccupancyRecognizer(route_hits=0)
