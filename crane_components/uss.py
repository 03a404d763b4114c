"""Ultrasonic sensor array and height-grid obstacle recognition (paper §2).

The paper puts 7 ultrasonic sensors (USS) every 20 degrees in front of the
cart and turns their readings into the heights of the transfer space on a grid
of 0.05 m cells. Everything else is a reconstruction, documented in
``docs/model/uss.md``:

* **Sensor** (HC-SR04 class): a cone of full angle ``beam_deg`` (15°),
  first-echo semantics (the reported range is the nearest surface inside the
  cone), range limits ``r_min`` .. ``r_max`` (0.02 .. 4 m), quantisation,
  optional seeded Gaussian noise and dropouts. The cone is sampled by a fixed
  set of rays: the axis plus four rings (6, 12, 18 and 24 rays at a quarter,
  a half, three quarters and all of the half-angle off axis), 61 rays per
  sensor, the same pattern the recognizer takes to be free up to the echo.
* **Mounting**: a downward-forward fan on the trolley at the suspension-point
  height (``params.suspension_height`` = 0.665 m by default); sensor ``k``
  points at bearing ``heading + (k - (count - 1) / 2) * spacing`` and is
  depressed by ``depression_deg`` (55°) below the horizontal, so its cone
  meets the floor 0.35 .. 0.51 m ahead of the trolley.
* **Recognition**: see :class:`crane_cosim.crane_components.recognition.ObstacleRecognizer`.

The floor is the infinite plane z = 0 (the lab floor continues beyond the
workspace); the rope, the load and the crane frame are not reflectors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._checks import finite, finite_input, nonnegative, positive
from .errors import InputError, ParameterError
from .geometry import Box, Workspace, boxes_array
from .params import DEFAULT_PARAMETERS, CraneParameters

__all__ = [
    "DENSE_RINGS",
    "FREE_RINGS",
    "SENSOR_RINGS",
    "FanTurret",
    "SensorConfig",
    "UltrasonicArray",
    "cone_directions",
    "first_hits",
    "turn_toward",
    "wrap_angle",
]

#: Pattern the recognizer uses to cover the cone's cross-section at the echo (61 rays):
#: ``(fraction of the cone half-angle, rays)``.
DENSE_RINGS: tuple[tuple[float, int], ...] = (
    (0.0, 1),
    (0.25, 6),
    (0.5, 12),
    (0.75, 18),
    (1.0, 24),
)
#: Pattern of the free rays the recognizer traces: the cap's pattern, so that every
#: hypothesis an echo makes can be refuted by the free rays of a later reading.
FREE_RINGS: tuple[tuple[float, int], ...] = DENSE_RINGS
#: Ray pattern of the sensor model. The recognizer takes the whole cone to be free up to
#: the echo, so the simulated cone must be sampled at least as densely as the free rays
#: it traces: a box corner between the sensor's rays would otherwise be "seen through".
SENSOR_RINGS: tuple[tuple[float, int], ...] = DENSE_RINGS


@dataclass(frozen=True)
class SensorConfig:
    """Configuration of the ultrasonic array (SI units unless stated).

    Parameters
    ----------
    count : int
        Number of sensors (paper: 7).
    spacing_deg : float
        Bearing step between neighbouring sensors [deg] (paper: 20).
    heading : float
        Bearing of the middle sensor [rad]; 0 faces +x (towards the paper's goal).
    beam_deg : float
        Full opening angle of each sensor's cone [deg] (HC-SR04: 15).
    r_min, r_max : float
        Range limits [m] (HC-SR04: 0.02 and 4). A nearer echo reads ``r_min``; no
        echo within ``r_max`` (or a dropout) reads exactly ``r_max``.
    resolution : float
        Range quantisation step [m] (HC-SR04: about 3 mm); 0 switches it off.
    noise_std : float
        Standard deviation of additive Gaussian range noise [m].
    dropout_prob : float
        Probability that a reading is lost (reads ``r_max``), 0..1.
    seed : int
        Seed of the ``numpy.random.Generator`` of noise and dropouts.
    depression_deg : float
        Angle of each cone axis below the horizontal [deg]; at most
        ``90 - beam_deg / 2``.
    mount_height : float or None
        Height of the sensors above the floor [m]; None mounts them at the rope's
        suspension point, ``params.suspension_height``.
    mount_offset : float
        Horizontal offset of the array ahead of the trolley axis along ``heading`` [m].
    spurious_prob : float
        Probability that a working sensor reports a spurious early echo (crosstalk,
        a reflection off the rope or the frame), 0..1: the range is drawn uniformly
        on ``[r_min, true range]`` (``r_max`` when there is no echo) and reported as
        a valid echo. Spurious echoes are on the unsafe side of nothing: they make
        the recognizer see obstacles that are not there, never hide real ones.
    dead_mask : int
        Bit k set (k = 0 .. count - 1): sensor k + 1 is dead and always reads
        ``r_max`` (``valid`` False), whatever is in front of it.
    """

    count: int = 7
    spacing_deg: float = 20.0
    heading: float = 0.0
    beam_deg: float = 15.0
    r_min: float = 0.02
    r_max: float = 4.0
    resolution: float = 0.003
    noise_std: float = 0.0
    dropout_prob: float = 0.0
    seed: int = 0
    depression_deg: float = 55.0
    mount_height: float | None = None
    mount_offset: float = 0.0
    spurious_prob: float = 0.0
    dead_mask: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or int(self.count) != self.count or self.count < 1:
            raise ParameterError("count", self.count, "must be an integer >= 1")
        finite("spacing_deg", self.spacing_deg)
        finite("heading", self.heading)
        positive("beam_deg", self.beam_deg)
        if self.beam_deg >= 180.0:
            raise ParameterError("beam_deg", self.beam_deg, "must be < 180")
        nonnegative("r_min", self.r_min)
        positive("r_max", self.r_max)
        if self.r_max <= self.r_min:
            raise ParameterError("r_max", self.r_max, f"must be > r_min = {self.r_min}")
        nonnegative("resolution", self.resolution)
        nonnegative("noise_std", self.noise_std)
        p = finite("dropout_prob", self.dropout_prob)
        if not 0.0 <= p <= 1.0:
            raise ParameterError("dropout_prob", self.dropout_prob, "must be in [0, 1]")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ParameterError("seed", self.seed, "must be an integer >= 0")
        d = finite("depression_deg", self.depression_deg)
        if not -90.0 < d <= 90.0 - 0.5 * self.beam_deg:
            raise ParameterError(
                "depression_deg", self.depression_deg, "must be in (-90, 90 - beam_deg/2]"
            )
        if self.mount_height is not None:
            positive("mount_height", self.mount_height)
        finite("mount_offset", self.mount_offset)
        q = finite("spurious_prob", self.spurious_prob)
        if not 0.0 <= q <= 1.0:
            raise ParameterError("spurious_prob", self.spurious_prob, "must be in [0, 1]")
        m = self.dead_mask
        if isinstance(m, bool) or int(m) != m or not 0 <= m < 2**self.count:
            raise ParameterError(
                "dead_mask", m, f"must be an integer bitmask in [0, 2**{self.count})"
            )

    @property
    def dead(self) -> np.ndarray:
        """True for each dead sensor (bit k of ``dead_mask``), shape (count,)."""
        return (int(self.dead_mask) >> np.arange(self.count)) & 1 == 1

    @property
    def half_angle(self) -> float:
        """Half opening angle of the cone [rad]."""
        return math.radians(0.5 * self.beam_deg)

    @property
    def steepest(self) -> float:
        """Depression of the steepest ray of the cone [rad]."""
        return math.radians(self.depression_deg) + self.half_angle

    def bearings(self, heading: float | None = None) -> np.ndarray:
        """Bearings of the sensor axes [rad], shape (count,)."""
        h = self.heading if heading is None else heading
        k = np.arange(self.count) - 0.5 * (self.count - 1)
        return h + np.radians(self.spacing_deg) * k

    def height(self, params: CraneParameters = DEFAULT_PARAMETERS) -> float:
        """Mounting height of the sensors above the floor [m]."""
        return params.suspension_height if self.mount_height is None else self.mount_height


def wrap_angle(a: float) -> float:
    """The angle ``a`` [rad] wrapped into (-pi, pi]."""
    w = math.remainder(float(a), 2.0 * math.pi)
    return math.pi if w == -math.pi else w


class FanTurret:
    """A servo that turns the sensor fan about the vertical axis (beyond the paper).

    The paper's fan faces a fixed direction. A steered fan looks where the
    load will go: its bearing follows a commanded bearing at a limited turn
    rate, along the shorter way round.

    Parameters
    ----------
    heading : float
        Initial bearing of the middle sensor [rad].
    rate : float
        Largest turn rate [rad/s] (> 0).
    """

    def __init__(self, heading: float, rate: float) -> None:
        self.heading = wrap_angle(finite("heading", heading))
        self.rate = positive("rate", rate)

    def step(self, command: float, dt: float) -> float:
        """Turn toward ``command`` [rad] for ``dt`` [s]; the new bearing [rad]."""
        self.heading = turn_toward(self.heading, command, self.rate, dt)
        return self.heading


def turn_toward(heading: float, command: float, rate: float, dt: float) -> float:
    """The bearing after turning from ``heading`` toward ``command`` for ``dt``.

    Parameters
    ----------
    heading, command : float
        Present and commanded bearing [rad].
    rate : float
        Largest turn rate [rad/s].
    dt : float
        Duration [s] (>= 0).

    Returns
    -------
    float
        The new bearing, wrapped into (-pi, pi] [rad]; the shorter way round,
        by at most ``rate * dt``.
    """
    c = finite_input("heading_cmd", command)
    dt = float(dt)
    if not math.isfinite(dt) or dt < 0.0:
        raise InputError("dt", dt, "must be finite and >= 0 [s]")
    h = float(heading)
    err = wrap_angle(c - h)
    lim = float(rate) * dt
    return wrap_angle(h + max(-lim, min(lim, err)))


def cone_directions(
    bearings: np.ndarray,
    depression: float,
    half_angle: float,
    rings: Sequence[tuple[float, int]] = SENSOR_RINGS,
) -> np.ndarray:
    """Unit ray directions sampling each sensor's cone.

    Ring ``(f, n)`` holds ``n`` rays at ``f * half_angle`` off the axis, the first
    one in the vertical plane of the axis on its lower side (so the outer ring
    contains the steepest ray of the cone).

    Parameters
    ----------
    bearings : ndarray, shape (count,)
        Axis bearings [rad] (0 = +x, counter-clockwise).
    depression : float
        Axis angle below the horizontal [rad].
    half_angle : float
        Half opening angle of the cone [rad].
    rings : sequence of (float, int)
        The ray pattern.

    Returns
    -------
    ndarray, shape (count, n_rays, 3)
    """
    b = np.asarray(bearings, dtype=float)[:, None]
    cd, sd = math.cos(depression), math.sin(depression)
    cb, sb = np.cos(b), np.sin(b)
    zeros = np.zeros_like(b)
    axis = np.stack([cd * cb, cd * sb, -sd * np.ones_like(b)], axis=-1)
    up = np.stack([sd * cb, sd * sb, cd * np.ones_like(b)], axis=-1)
    lat = np.stack([-sb, cb, zeros], axis=-1)
    gam, psi = [], []
    for frac, n in rings:
        for j in range(n):
            gam.append(frac * half_angle)
            psi.append(2.0 * math.pi * j / n)
    g = np.asarray(gam)[None, :, None]
    p = np.asarray(psi)[None, :, None]
    d = np.cos(g) * axis + np.sin(g) * (-np.cos(p) * up + np.sin(p) * lat)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def first_hits(
    origin: np.ndarray,
    directions: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    floor: bool = True,
) -> np.ndarray:
    """Distance along many rays from one origin to the first box surface or floor [m].

    Vectorised slab method (the same semantics as :func:`geometry.ray_cast`):
    ``inf`` where nothing is hit, 0 for an origin inside a box.

    Parameters
    ----------
    origin : ndarray, shape (3,)
        Common ray origin [m].
    directions : ndarray, shape (m, 3)
        Unit ray directions.
    lower, upper : ndarray, shape (n, 3)
        Box corners [m].
    floor : bool, optional
        Also intersect the floor plane z = 0.

    Returns
    -------
    ndarray, shape (m,)
    """
    o = np.asarray(origin, dtype=float)
    d = np.asarray(directions, dtype=float)
    t = np.full(d.shape[0], np.inf)
    if floor and o[2] >= 0.0:
        down = d[:, 2] < 0.0
        t[down] = -o[2] / d[down, 2]
    if lower.shape[0]:
        zero = (d == 0.0)[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            inv = (1.0 / d)[:, None, :]
            t1 = (lower - o)[None] * inv
            t2 = (upper - o)[None] * inv
        if np.any(zero):
            inside = ((o >= lower) & (o <= upper))[None]
            t1 = np.where(zero, np.where(inside, -np.inf, np.inf), t1)
            t2 = np.where(zero, np.inf, t2)  # outside: entry +inf, i.e. empty
        tmin = np.max(np.minimum(t1, t2), axis=2)
        tmax = np.min(np.maximum(t1, t2), axis=2)
        tmin = np.maximum(tmin, 0.0)
        tb = np.where(tmax >= tmin, tmin, np.inf)
        t = np.minimum(t, tb.min(axis=1))
    return t


def _cached_directions(
    cache: dict[tuple, np.ndarray],
    config: SensorConfig,
    heading: float,
    rings: tuple[tuple[float, int], ...],
    limit: int = 64,
) -> np.ndarray:
    """:func:`cone_directions` of ``config`` at ``heading``, memoised in ``cache``.

    The cache is keyed by ``(heading, rings)`` and cleared once it holds more than
    ``limit`` entries (a steered fan visits many headings).
    """
    key = (heading, rings)
    d = cache.get(key)
    if d is None:
        depression = math.radians(config.depression_deg)
        d = cone_directions(config.bearings(heading), depression, config.half_angle, rings)
        if len(cache) > limit:
            cache.clear()
        cache[key] = d
    return d


def _check_reading(
    config: SensorConfig, ranges: np.ndarray, x_t: float, y_t: float, heading: float | None
) -> tuple[np.ndarray, float, float, float]:
    """A recognizer's reading checked: ``(ranges, x_t, y_t, heading)``, the heading defaulted.

    Raises :class:`InputError` for ranges of the wrong shape, not finite or < 0, and
    for a position or heading that is not finite.
    """
    r = np.asarray(ranges, dtype=float)
    if r.shape != (config.count,):
        raise InputError("ranges", r.shape, f"must have shape ({config.count},)")
    if not np.all(np.isfinite(r)):
        raise InputError("ranges", ranges, "must be finite")
    if np.any(r < 0.0):
        raise InputError("ranges", ranges, "must be >= 0")
    h = float(config.heading if heading is None else finite_input("heading", heading))
    return r, finite_input("x_t", x_t), finite_input("y_t", y_t), h


def _origin(config: SensorConfig, params: CraneParameters, x_t: float, y_t: float, h: float):
    return np.array(
        [
            x_t + config.mount_offset * math.cos(h),
            y_t + config.mount_offset * math.sin(h),
            config.height(params),
        ]
    )


class UltrasonicArray:
    """Simulated array of ultrasonic range sensors on the trolley.

    Parameters
    ----------
    obstacles : sequence of Box
        The true obstacles; each must lie inside the workspace.
    workspace : Workspace, optional
        The transfer space (default: the paper's 1.2 x 0.75 x 0.35 m).
    config : SensorConfig, optional
        Sensor and mounting configuration.
    params : CraneParameters, optional
        Crane parameters (the default mounting height is their suspension height).

    Attributes
    ----------
    valid : ndarray of bool, shape (count,)
        After :meth:`measure`: True where a real echo was reported (not a
        dropout, not "no echo").
    """

    def __init__(
        self,
        obstacles: Sequence[Box],
        workspace: Workspace | None = None,
        config: SensorConfig | None = None,
        params: CraneParameters = DEFAULT_PARAMETERS,
    ) -> None:
        self.workspace = workspace or Workspace()
        self.config = config or SensorConfig()
        self.params = params
        boxes = tuple(obstacles)
        for b in boxes:
            if not isinstance(b, Box):
                raise ParameterError("obstacles", b, "must be Box instances")
            b.check_inside(self.workspace)
        self.obstacles = boxes
        self._lo, self._hi = boxes_array(boxes)
        self._dirs_cache: dict[tuple, np.ndarray] = {}
        self._fan_cache: dict[float, tuple] = {}
        # the last pose cast and its true ranges (read-only): :meth:`measure` reuses
        # them while the trolley stands still; the noise is drawn anew at every reading
        self._last_pose: tuple[float, float, float | None] | None = None
        self._last_ranges = np.empty(0)
        dead = self.config.dead  # the config is frozen: its dead sensors are fixed
        self._dead = dead if np.any(dead) else None
        self.reset()

    def reset(self) -> None:
        """Re-seed the noise generator (the reading sequence starts again)."""
        self._rng = np.random.default_rng(int(self.config.seed))
        self.valid = np.zeros(self.config.count, dtype=bool)

    def directions(self, heading: float | None = None) -> np.ndarray:
        """Sampled ray directions, shape (count, 61, 3) for the default pattern."""
        h = float(self.config.heading if heading is None else heading)
        return _cached_directions(self._dirs_cache, self.config, h, SENSOR_RINGS)

    def origin(self, x_t: float, y_t: float, heading: float | None = None) -> np.ndarray:
        """Position of the sensors [m] for trolley position ``(x_t, y_t)``."""
        h = float(self.config.heading if heading is None else heading)
        return _origin(self.config, self.params, x_t, y_t, h)

    def _fan(self, heading: float | None) -> tuple:
        """Per bearing: the rays (count, m, 3), the fan's per-sensor floor ranges [m], and
        per sensor the box around its rays' segments up to the floor (offsets from the
        sensors' origin [m]; None when some ray does not reach the floor)."""
        h = float(self.config.heading if heading is None else heading)
        fan = self._fan_cache.get(h)
        if fan is None:
            d = self.directions(h)
            n, m, _ = d.shape
            o = self.origin(0.0, 0.0, h)  # the floor term depends on the height only
            empty = np.zeros((0, 3))
            t_floor = first_hits(o, d.reshape(n * m, 3), empty, empty).reshape(n, m)
            hull = None
            if np.all(np.isfinite(t_floor)):
                ends = t_floor[..., None] * d  # (n, m, 3): each ray's floor point
                hull = (np.minimum(ends.min(axis=1), 0.0), np.maximum(ends.max(axis=1), 0.0))
            fan = (d, t_floor.min(axis=1), hull)
            if len(self._fan_cache) > 64:
                self._fan_cache.clear()
            self._fan_cache[h] = fan
        return fan

    def true_ranges(self, x_t: float, y_t: float, heading: float | None = None) -> np.ndarray:
        """Exact first-echo distance of each sampled cone [m] (``inf``: nothing hit).

        No range limits, quantisation, noise or dropouts. A sensor's rays are
        cast only against the boxes that meet the box around its rays' segments
        up to the floor (1e-9 m wider); the others cannot be hit before the
        floor, so the result is the cast against every box, to the last bit.
        """
        x_t = finite_input("x_t", x_t)
        y_t = finite_input("y_t", y_t)
        if heading is not None:
            heading = finite_input("heading", heading)
        d, floor_ranges, hull = self._fan(heading)
        n, m, _ = d.shape
        o = self.origin(x_t, y_t, heading)
        lo, hi = self._lo, self._hi
        if not lo.shape[0]:
            return floor_ranges.copy()
        if hull is None:  # some ray misses the floor: every ray against every box
            return first_hits(o, d.reshape(n * m, 3), lo, hi).reshape(n, m).min(axis=1)
        s_lo, s_hi = o + hull[0] - 1e-9, o + hull[1] + 1e-9  # (n, 3)
        meets = np.all(
            (s_lo[:, None, :] <= hi[None, :, :]) & (s_hi[:, None, :] >= lo[None, :, :]), axis=2
        )  # (n, boxes)
        sensors = meets.any(axis=1)
        out = floor_ranges.copy()
        if np.any(sensors):
            boxes = meets[sensors].any(axis=0)
            rays = d[sensors].reshape(-1, 3)
            t = first_hits(o, rays, lo[boxes], hi[boxes])
            out[sensors] = t.reshape(-1, m).min(axis=1)
        return out

    def measure(self, x_t: float, y_t: float, heading: float | None = None) -> np.ndarray:
        """One reading of every sensor [m], shape (count,).

        Order of effects: first echo -> + noise -> quantisation -> clip to
        ``[r_min, r_max]``; no echo within ``r_max`` and dropouts read ``r_max``;
        then a spurious early echo (probability ``spurious_prob``, uniform on
        ``[r_min, reading]``) replaces the reading; dead sensors (``dead_mask``)
        read ``r_max`` last of all. Every call draws the same number of random
        numbers (7 normals and 7 uniforms, plus 14 uniforms when
        ``spurious_prob > 0``), so the sequence of readings is reproducible for a
        given seed and sequence of poses, and unchanged from the fault-free model
        when ``spurious_prob`` is 0.

        Parameters
        ----------
        x_t, y_t : float
            Trolley position [m].
        heading : float, optional
            Bearing of the middle sensor [rad]; defaults to ``config.heading``.
        """
        c = self.config
        pose = (x_t, y_t, heading)
        if pose == self._last_pose:  # the trolley has not moved: the same cone casts
            t = self._last_ranges
        else:
            t = self.true_ranges(x_t, y_t, heading)
            self._last_pose, self._last_ranges = pose, t
        noise = self._rng.standard_normal(c.count)
        drop = self._rng.random(c.count)
        echo = t <= c.r_max
        r = np.where(echo, t, c.r_max) + c.noise_std * noise
        if c.resolution > 0.0:
            r = np.round(r / c.resolution) * c.resolution
        r = np.clip(r, c.r_min, c.r_max)
        valid = echo & (drop >= c.dropout_prob) & (r < c.r_max)
        out = np.where(valid, r, c.r_max)
        if c.spurious_prob > 0.0:
            hit = self._rng.random(c.count) < c.spurious_prob
            frac = self._rng.random(c.count)
            fake = c.r_min + frac * (out - c.r_min)
            if c.resolution > 0.0:
                fake = np.round(fake / c.resolution) * c.resolution
            fake = np.clip(fake, c.r_min, c.r_max)
            hit &= fake < c.r_max
            out = np.where(hit, fake, out)
            valid = valid | hit
        dead = self._dead
        if dead is not None:
            out = np.where(dead, c.r_max, out)
            valid = valid & ~dead
        self.valid = valid
        return out
