"""Feed-forward swing filters beyond the paper: robust input shapers and a scheduled notch.

Input shapers (Singer & Seering, 1990; Singer, Seering & Pao, 1997) convolve the
reference with a short sequence of impulses ``A_i`` at times ``t_i`` chosen so
that the swing the reference excites at the pendulum frequency cancels. For a
lightly damped mode of natural frequency ``omega`` [rad/s] and damping ratio
``zeta`` (damped frequency ``omega_d = omega sqrt(1 - zeta²)``, damped period
``T_d = 2 pi / omega_d``, ``K = exp(-zeta pi / sqrt(1 - zeta²))``)::

    ZV   A = [1, K] / (1 + K)                       t = [0, T_d/2]
    ZVD  A = [1, 2K, K²] / (1 + K)²                 t = [0, T_d/2, T_d]
    EI   A = [B1, B2 K, B3 K²] / S                  t = [0, T_d/2, T_d]
         B1 = B3 = (1 + V')/4, B2 = (1 - V')/2,
         V' = V (1 + K)² / (4 K² - V (1 - K)²)      (S: the sum, so that sum(A) = 1)

(derivation in ``docs/model/controller.md``). The residual vibration of a
shaped impulse relative to an unshaped one is::

    V(omega, zeta) = exp(-zeta omega t_N) sqrt(C² + S²),
    C = sum A_i exp(zeta omega t_i) cos(omega_d t_i),  S = ... sin(omega_d t_i)

(:func:`residual_vibration`): 0 at the design frequency for ZV and ZVD (ZVD also
has a zero derivative there), exactly ``V`` for EI, whose curve has its hump at
the design frequency and two zeros on either side (for ``zeta = 0`` the hump
is exactly ``V``; the band where ``V(omega) <= V`` is about ±20 % for V = 5 %).

:class:`PositionShaper` applies a sequence to a sampled position reference with
fractional delays (linear interpolation between samples) and accepts new
impulse times at every tick (scheduling on the rope length); because it shapes
positions and writes the output as the newest sample minus weighted
differences, it ends exactly at the target once the history is at rest.
:class:`ScheduledNotch` is the notch filter of paper eq. (11) realised as a
trapezoidal-rule (pre-warped bilinear) state-variable filter whose state keeps
its meaning when ``omega_n`` changes from tick to tick.

The module imports neither pythonfmu nor fmpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import finite, nonnegative, positive
from .errors import InputError, ParameterError

__all__ = [
    "SHAPER_KINDS",
    "Impulses",
    "PositionShaper",
    "ScheduledNotch",
    "ei_shaper",
    "residual_vibration",
    "shaper_impulses",
    "zv_shaper",
    "zvd_shaper",
]

SHAPER_KINDS = ("zv", "zvd", "ei")
"""Impulse shapers provided: zero vibration, ZV + zero derivative, extra insensitive."""


@dataclass(frozen=True)
class Impulses:
    """An impulse sequence: amplitudes (dimensionless, sum 1) at times [s] from 0.

    Parameters
    ----------
    amplitudes : tuple of float
        ``A_i``, each > 0, summing to 1 (the last one is set to ``1 - sum(rest)``).
    times : tuple of float
        ``t_i`` [s], increasing, ``t_0 = 0``.
    """

    amplitudes: tuple[float, ...]
    times: tuple[float, ...]

    @property
    def duration(self) -> float:
        """Time of the last impulse [s] (the delay the shaper adds)."""
        return self.times[-1]


def _check_mode(omega: float, zeta: float) -> tuple[float, float, float]:
    omega = positive("omega", omega)
    zeta = nonnegative("zeta", zeta)
    if zeta >= 1.0:
        raise ParameterError("zeta", zeta, "must be < 1 (an oscillatory mode)")
    s = math.sqrt(1.0 - zeta * zeta)
    K = math.exp(-zeta * math.pi / s)
    Td = 2.0 * math.pi / (omega * s)
    return K, Td, s


def _normalised(a: list[float], t: list[float]) -> Impulses:
    total = sum(a)
    a = [v / total for v in a]
    a[-1] = 1.0 - sum(a[:-1])  # the sum is exactly 1 in floating point too
    return Impulses(tuple(a), tuple(t))


def zv_shaper(omega: float, zeta: float = 0.0) -> Impulses:
    """Zero-vibration shaper: two impulses half a damped period apart.

    Parameters
    ----------
    omega : float
        Natural frequency of the mode [rad/s], > 0.
    zeta : float, optional
        Damping ratio, in [0, 1).

    Returns
    -------
    Impulses
        ``A = [1, K] / (1 + K)``, ``t = [0, T_d / 2]``.
    """
    K, Td, _ = _check_mode(omega, zeta)
    return _normalised([1.0, K], [0.0, 0.5 * Td])


def zvd_shaper(omega: float, zeta: float = 0.0) -> Impulses:
    """Zero-vibration-and-derivative shaper: the ZV sequence convolved with itself.

    Parameters
    ----------
    omega, zeta : float
        Natural frequency [rad/s] and damping ratio, as in :func:`zv_shaper`.

    Returns
    -------
    Impulses
        ``A = [1, 2K, K²] / (1 + K)²``, ``t = [0, T_d / 2, T_d]``.
    """
    K, Td, _ = _check_mode(omega, zeta)
    return _normalised([1.0, 2.0 * K, K * K], [0.0, 0.5 * Td, Td])


def ei_shaper(omega: float, zeta: float = 0.0, vtol: float = 0.05) -> Impulses:
    """Extra-insensitive shaper with the tolerable vibration ``vtol`` at ``omega``.

    Three impulses at ``0, T_d/2, T_d``. For ``zeta = 0`` this is Singer and
    Seering's closed form ``A = [(1 + V)/4, (1 - V)/2, (1 + V)/4]``: the residual
    vibration is exactly ``V`` at ``omega``, where its curve has a (local)
    maximum, with zeros on either side. For ``zeta > 0`` the same amplitudes are
    weighted by ``[1, K, K²]`` (as ZV/ZVD are) and ``V'`` is solved so that the
    residual at ``omega`` is exactly ``vtol`` again.

    Parameters
    ----------
    omega, zeta : float
        Natural frequency [rad/s] and damping ratio, as in :func:`zv_shaper`.
    vtol : float, optional
        Tolerable residual vibration, a fraction in (0, 1) (default 0.05 = 5 %).

    Returns
    -------
    Impulses
    """
    K, Td, _ = _check_mode(omega, zeta)
    vtol = positive("vtol", vtol)
    if vtol >= 1.0:
        raise ParameterError("vtol", vtol, "must be < 1 (a fraction of the unshaped vibration)")
    vp = vtol * (1.0 + K) ** 2 / (4.0 * K * K - vtol * (1.0 - K) ** 2)
    if not 0.0 < vp < 1.0:
        raise ParameterError("zeta", zeta, f"too large for an EI shaper with vtol = {vtol}")
    b1 = 0.25 * (1.0 + vp)
    b2 = 0.5 * (1.0 - vp)
    return _normalised([b1, b2 * K, b1 * K * K], [0.0, 0.5 * Td, Td])


def shaper_impulses(kind: str, omega: float, zeta: float = 0.0, vtol: float = 0.05) -> Impulses:
    """The impulse sequence of a shaper by name.

    Parameters
    ----------
    kind : {"zv", "zvd", "ei"}
        Shaper type.
    omega, zeta : float
        Design frequency [rad/s] and damping ratio.
    vtol : float, optional
        EI's tolerable vibration (ignored by ZV and ZVD).

    Returns
    -------
    Impulses
    """
    if kind == "zv":
        return zv_shaper(omega, zeta)
    if kind == "zvd":
        return zvd_shaper(omega, zeta)
    if kind == "ei":
        return ei_shaper(omega, zeta, vtol)
    raise ParameterError("shaper", kind, f"must be one of {SHAPER_KINDS}")


def residual_vibration(
    amplitudes: object, times: object, omega: object, zeta: float = 0.0
) -> np.ndarray:
    """Residual vibration of a shaped impulse relative to the unshaped one.

    Parameters
    ----------
    amplitudes, times : array_like, shape (n,)
        The impulse sequence (times in s).
    omega : float or array_like
        Actual natural frequency (or frequencies) of the mode [rad/s].
    zeta : float, optional
        Actual damping ratio, in [0, 1).

    Returns
    -------
    ndarray
        ``V(omega)`` (dimensionless; 1 = as much vibration as without shaping),
        same shape as ``omega``.
    """
    a = np.asarray(amplitudes, dtype=float)
    t = np.asarray(times, dtype=float)
    w = np.asarray(omega, dtype=float)[..., None]
    wd = w * math.sqrt(1.0 - zeta * zeta)
    e = np.exp(zeta * w * (t - t[-1]))
    C = np.sum(a * e * np.cos(wd * t), axis=-1)
    S = np.sum(a * e * np.sin(wd * t), axis=-1)
    return np.hypot(C, S)


class PositionShaper:
    """Input shaper on a sampled position reference, fractional delays, schedulable.

    At tick k (period ``h``) it receives the newest reference position ``P_k``
    and returns the shaped position::

        P_s,k = P_k - sum_(i >= 1) A_i (P_k - P(t_k - t_i))

    which equals ``sum A_i P(t_k - t_i)`` because ``sum A_i = 1`` and
    ``t_0 = 0``. ``P(t_k - t_i)`` is interpolated linearly between the two
    neighbouring samples (delay ``t_i / h = n + f``: ``(1 - f) P_(k-n) + f
    P_(k-n-1)``): the delays need not be multiples of ``h``. The impulse times
    may change at every tick (:meth:`set_impulses`, e.g. from the measured rope
    length). Once all samples within the longest delay equal the target, every
    difference is exactly zero and ``P_s`` *is* the target (no accumulated
    rounding), whatever the schedule did on the way.

    Parameters
    ----------
    impulses : Impulses
        The initial sequence.
    h : float
        Sampling period [s], > 0.
    max_delay : float
        Longest impulse time that will ever be set [s] (sizes the history).
    position : float, optional
        Initial position (history at rest there) [m].
    """

    def __init__(
        self, impulses: Impulses, h: float, max_delay: float, position: float = 0.0
    ) -> None:
        self.h = positive("h", h)
        max_delay = positive("max_delay", max_delay)
        self._n = math.ceil(max_delay / self.h) + 3  # history length
        self._max_delay = (self._n - 2) * self.h
        self.set_impulses(impulses)
        self.reset(position)

    @property
    def history_length(self) -> int:
        """Number of stored samples (the state size minus 1)."""
        return self._n

    def set_impulses(self, impulses: Impulses) -> None:
        """Use a new impulse sequence from the next :meth:`step` on."""
        if impulses.duration > self._max_delay:
            raise ParameterError(
                "impulses", impulses.duration, f"longer than max_delay = {self._max_delay:.6g} s"
            )
        taps = []
        for a, t in zip(impulses.amplitudes[1:], impulses.times[1:], strict=True):
            x = t / self.h
            n = math.floor(x)
            taps.append((a, n, x - n))
        self._taps = taps
        self.impulses = impulses

    def reset(self, position: float = 0.0) -> None:
        """Put the whole history at rest at ``position`` [m]."""
        position = finite("position", position)
        self._buf = [position] * self._n
        self._head = self._n - 1
        self.output = position

    def step(self, p: float) -> float:
        """Append the newest reference position ``p`` [m]; return the shaped position [m]."""
        buf, N = self._buf, self._n
        k = self._head + 1
        if k == N:
            k = 0
        buf[k] = p
        self._head = k
        acc = 0.0
        for a, n, f in self._taps:
            p0 = buf[k - n]  # negative indices wrap (n < N)
            p1 = buf[k - n - 1]
            acc += a * ((p - p0) + f * (p0 - p1))
        y = p - acc
        self.output = y
        return y

    def get_state(self) -> list[float]:
        """``[output, oldest sample, ..., newest sample]`` (length ``history_length + 1``)."""
        k = self._head + 1
        return [self.output, *self._buf[k:], *self._buf[:k]]

    def set_state(self, state: object) -> None:
        """Restore a state returned by :meth:`get_state`."""
        s = [float(v) for v in state]  # type: ignore[union-attr]
        if len(s) != self._n + 1:
            raise InputError("state", len(s), f"shaper state must have {self._n + 1} entries")
        self.output = s[0]
        self._buf = s[1:]
        self._head = self._n - 1


class ScheduledNotch:
    """Notch filter eq. (11) whose frequency may change at every sample.

    Realisation: the continuous state-variable filter

    .. code-block:: text

        q' = r,   r' = omega² (u - q) - 2 d omega r,   y = u + 2 (zeta - d) r / omega

    (``q``: the input low-passed with unit DC gain [same unit as u]; ``r`` its
    rate [unit/s]) has the transfer function ``(s² + 2 zeta omega s + omega²) /
    (s² + 2 d omega s + omega²)``. It is integrated with the trapezoidal rule of
    step ``2 / c``, ``c = omega / tan(omega h / 2)``, which *is* the bilinear map
    pre-warped at ``omega``: for a fixed ``omega`` the filter equals
    :class:`crane_cosim.crane_components.controller.NotchFilter` (in real arithmetic). The
    state ``(q, r, u_prev)`` is the same physical quantity for every ``omega``,
    so a new frequency changes only how it evolves: no jump of the state and
    (for small changes of ``omega``) a proportionally small change of the output.

    The controller filters the reference *position* with it (for a fixed
    ``omega`` the same as filtering the speed: both are LTI) and commands the
    differences of the filtered position. A notch on the speed with a varying
    ``omega`` would not preserve the displacement (the sum of ``r / omega``
    need not vanish); on the position, a constant input ``P`` is the filter's
    unique rest state ``q = P, r = 0, y = P`` for every ``omega``, so the
    filtered position converges to the target however ``omega`` varied.

    Parameters
    ----------
    h : float
        Sampling period [s].
    damping : float, optional
        Denominator damping ``d`` (paper: 0.5).
    """

    def __init__(self, h: float, damping: float = 0.5) -> None:
        self.h = positive("h", h)
        self.damping = positive("damping", damping)
        self.reset(0.0)

    def reset(self, u0: float = 0.0) -> None:
        """Steady state of a constant input ``u0`` (output ``u0``)."""
        u0 = finite("u0", u0)
        self._q, self._r, self._u = u0, 0.0, u0

    def step(self, u: float, omega: float, zeta: float = 0.0) -> float:
        """Filter one sample with the notch at ``omega`` [rad/s] and zero damping ``zeta``."""
        if not 0.0 < omega * self.h < math.pi:
            raise InputError("omega", omega, f"must satisfy 0 < omega h < pi (h = {self.h})")
        d = self.damping
        ic = math.tan(0.5 * omega * self.h) / omega  # 1 / c
        w2 = omega * omega
        q, r = self._q, self._r
        m22 = 1.0 + 2.0 * d * omega * ic
        det = m22 + w2 * ic * ic
        n1 = q + r * ic
        n2 = (1.0 - 2.0 * d * omega * ic) * r + w2 * ic * ((self._u + u) - q)
        q = (m22 * n1 + ic * n2) / det
        r = (n2 - w2 * ic * n1) / det
        self._q, self._r, self._u = q, r, u
        return u + 2.0 * (zeta - d) * r / omega

    def get_state(self) -> tuple[float, float, float]:
        """``(q, r, u_prev)``."""
        return (self._q, self._r, self._u)

    def set_state(self, state: object) -> None:
        """Restore a state returned by :meth:`get_state`."""
        self._q, self._r, self._u = (float(v) for v in state)  # type: ignore[union-attr]
