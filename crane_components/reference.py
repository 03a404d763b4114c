"""Trapezoidal position/speed references (paper §4.1) and the box targets are clamped into."""

from __future__ import annotations

import math

from ._checks import finite, nonnegative, positive
from .errors import InputError

__all__ = ["TrapezoidalReference", "keep_in_box"]


class TrapezoidalReference:
    """Trapezoidal position/speed reference of one axis toward a target.

    Internally a continuous-time profile ``P(t)`` is planned analytically from
    the current reference state (position and speed) whenever the target
    changes: accelerate (or brake) at ``a_max`` to a peak speed ``<= v_max``,
    cruise, decelerate at ``a_max`` to rest exactly at the target. If the target
    is too close to stop in front of it (a new target while moving), the
    profile brakes through it and comes back (the only way within the limits).
    ``P`` is C¹ with ``|P'| <= v_max`` and ``|P''| <= a_max``.

    Each :meth:`step` returns the speed command for the coming period, the mean
    speed ``v_k = (P(t_k + h) - P(t_k)) / h``: the samples then obey the same
    limits (``|v_k| <= v_max``, ``|v_k - v_(k-1)| <= a_max h``), and the
    held commands integrate exactly to the positions ``P(t_k)``, which end at
    the target exactly (assigned, not accumulated).

    Parameters
    ----------
    v_max : float
        Speed limit [m/s], > 0.
    a_max : float
        Acceleration limit [m/s²], > 0.
    h : float
        Period of :meth:`step` [s], > 0.
    position : float, optional
        Initial position (at rest, target = position) [m].

    Attributes
    ----------
    position : float
        Reference position at the current time [m].
    target : float
        Current target [m].
    done : bool
        True once the reference rests at the target.
    command : float
        The speed command of the last :meth:`step` [m/s].

    Notes
    -----
    The attributes are read-only by contract: they change through :meth:`reset`,
    :meth:`set_target`, :meth:`step` and :meth:`set_state`.
    """

    def __init__(self, v_max: float, a_max: float, h: float, position: float = 0.0) -> None:
        self.v_max = positive("v_max", v_max)
        self.a_max = positive("a_max", a_max)
        self.h = positive("h", h)
        self.reset(position)

    # -- planning
    def _plan(self, p0: float, v0: float, target: float) -> None:
        V, A = self.v_max, self.a_max
        d = target - p0
        ds = v0 * abs(v0) / (2.0 * A)  # signed stopping distance
        if d - ds > 0.0:
            s = 1.0
        elif d - ds < 0.0:
            s = -1.0
        else:
            s = 1.0 if v0 >= 0.0 else -1.0
        D = s * d
        w0 = s * v0
        wp = min(math.sqrt(max(A * D + 0.5 * w0 * w0, 0.0)), V)
        a1 = A if wp >= w0 else -A
        t1 = abs(wp - w0) / A
        d1 = w0 * t1 + 0.5 * a1 * t1 * t1
        t3 = wp / A
        d3 = 0.5 * wp * t3
        d2 = D - d1 - d3
        t2 = d2 / wp if (wp > 0.0 and d2 > 0.0) else 0.0
        self._p0, self._v0, self.target = p0, v0, target
        self._s, self._w0, self._wp, self._a1, self._d1 = s, w0, wp, a1, d1
        self._T1 = t1
        self._T2 = t1 + t2
        self._T3 = t1 + t2 + t3
        self._n = 0
        self.done = self._T3 <= 0.0 and p0 == target
        self.position = p0 if not self.done else target

    def _eval(self, tau: float) -> float:
        """Planned position ``P`` at time ``tau`` [s] after the plan's start."""
        s = self._s
        if tau >= self._T3:
            return self.target
        if tau < self._T1:
            return self._p0 + s * (self._w0 * tau + 0.5 * self._a1 * tau * tau)
        if tau < self._T2:
            p = self._p0 + s * (self._d1 + self._wp * (tau - self._T1))
            # Rounding guard: while cruising, the target is still >= d3 ahead.
            if s * (p - self.target) > 0.0:
                p = self.target
            return p
        r = self._T3 - tau
        return self.target - s * 0.5 * self.a_max * r * r

    def _eval_speed(self, tau: float) -> float:
        s = self._s
        if tau >= self._T3:
            return 0.0
        if tau < self._T1:
            return s * (self._w0 + self._a1 * tau)
        if tau < self._T2:
            return s * self._wp
        return s * self.a_max * (self._T3 - tau)

    # -- public
    def reset(self, position: float = 0.0) -> None:
        """Put the reference at rest at ``position`` [m] with the target there."""
        position = finite("position", position)
        self._plan(position, 0.0, position)
        self.command = 0.0

    def set_target(self, target: float) -> None:
        """Aim at ``target`` [m]; replans from the current state if it changed."""
        if target != self.target:
            if not math.isfinite(target):
                raise InputError("target", target, "must be finite")
            self._plan(self.position, self.velocity, float(target))

    def step(self) -> float:
        """Advance one period ``h``; return the mean speed command over it [m/s]."""
        if self.done:
            self.command = 0.0
            return 0.0
        self._n += 1
        tau = self._n * self.h
        p = self._eval(tau)
        v = (p - self.position) / self.h
        self.position = p
        if tau >= self._T3:
            self.done = True
        self.command = v
        return v

    @property
    def velocity(self) -> float:
        """Reference speed ``P'`` at the current time [m/s] (continuous profile)."""
        if self.done:
            return 0.0
        return self._eval_speed(self._n * self.h)

    @property
    def remaining_time(self) -> float:
        """Time until the reference reaches the target [s] (0 when done)."""
        return 0.0 if self.done else max(self._T3 - self._n * self.h, 0.0)

    def get_state(self) -> tuple[float, float, float, float]:
        """Return ``(p0, v0, target, n)``: the plan's start and the ticks since."""
        return (self._p0, self._v0, self.target, float(self._n))

    def set_state(self, state: object) -> None:
        """Restore a state returned by :meth:`get_state` (the plan is recomputed)."""
        p0, v0, target, n = (float(v) for v in state)  # type: ignore[union-attr]
        self._plan(p0, v0, target)
        self._n = int(n)
        tau = self._n * self.h
        self.position = p0 if self._n == 0 else self._eval(tau)
        self.done = tau >= self._T3 or (self._T3 <= 0.0 and p0 == target)
        if self.done:
            self.position = target
        self.command = 0.0


def keep_in_box(
    x_size: float,
    y_size: float,
    z_size: float,
    load_radius: float,
    load_height: float,
    wall_margin: float,
    top_margin: float,
) -> tuple[float, float, float, float, float, float]:
    """Box of load positions whose column keeps a margin to the workspace walls.

    Parameters
    ----------
    x_size, y_size, z_size : float
        Workspace ``[0, x_size] x [0, y_size] x [0, z_size]`` [m].
    load_radius, load_height : float
        The load column [m]; positions are its bottom-face centre.
    wall_margin : float
        Gap kept to the four side walls [m] (for the swing, which carries the
        load past a trolley standing at the target).
    top_margin : float
        Gap kept to the top [m] (keep it below the goal tolerance when the goal
        is on the top: the rest position then misses it by this much).

    Returns
    -------
    tuple of float
        ``(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi)`` [m] for ``ControllerConfig.keep_in``;
        a side narrower than twice its margin collapses to its middle.
    """
    r, m = float(load_radius), nonnegative("wall_margin", wall_margin)
    mz = nonnegative("top_margin", top_margin)

    def side(size: float, lo: float, hi: float) -> tuple[float, float]:
        return (lo, hi) if lo <= hi else (0.5 * size, 0.5 * size)

    xs = side(x_size, r + m, x_size - r - m)
    ys = side(y_size, r + m, y_size - r - m)
    z_hi = max(0.0, z_size - load_height - mz)
    return (*xs, *ys, 0.0, z_hi)


def _clamp_target(
    tx: float, ty: float, tz: float, box: tuple[float, ...]
) -> tuple[float, float, float]:
    """The target clamped into ``box`` = ``(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi)`` [m]."""
    return (
        min(max(tx, box[0]), box[1]),
        min(max(ty, box[2]), box[3]),
        min(max(tz, box[4]), box[5]),
    )
