"""The 2-DOF anti-sway controller of paper §4: trapezoidal reference, notch filter, LQR.

Per horizontal axis d in {x, y} (independent, paper §4.3), at every controller
tick ``t_k = k h``::

    v_k    = trapezoidal speed command toward NP        (TrapezoidalReference, §4.1)
    u_ref  = v_k / K_d                                  (speed-servo voltage reference)
    u_ff   = G(z) u_ref                                 (notch filter eq. (11), Tustin
                                                         pre-warped at omega_n)
    u      = u_ff - F_d · [p_t - p_r, v_t - v_r, theta, omega]      ("2dof" mode)
    u      = u_ff                                                   ("feedforward" mode)
    u      = clip(u, -u_max, u_max)

where ``(p_r, v_r)`` is the reference state: the design model (eq. (12),
:mod:`crane_cosim.crane_components.model`) driven by the held feed-forward ``u_ff``,
propagated exactly (zero-order hold) from tick to tick. ``F_d`` comes from
``control.lqr`` on that model with ``Q = diag(Q1..Q4)`` and ``R``
(eqs. (13)-(14)). The hoist Z has no swing control (§4.3): a proportional
position servo with velocity feed-forward on its own trapezoidal reference.
The equations, the numbers and the choices the paper leaves open are in
``docs/model/controller.md``.

Beyond the paper (selectable, the paper's behaviour is the default): the notch
may be replaced by a robust input shaper (ZV, ZVD, EI; :mod:`.shapers`) and
the notch or shaper, the LQR gains and the reference model may be scheduled on
the measured rope length ``L`` (``ControllerConfig.shaper``, ``schedule_L``,
``design_L``; the LQR gains then come from a table of ``control.lqr``
solutions interpolated in ``log L``, :class:`GainSchedule`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.interpolate
import scipy.linalg
import scipy.signal

from ._checks import finite, finite_input, nonnegative, positive
from .errors import InputError, ParameterError
from .model import axis_state_space
from .params import DEFAULT_PARAMETERS, CraneParameters
from .shapers import Impulses, PositionShaper, ScheduledNotch, shaper_impulses

__all__ = [
    "CASE1",
    "CASE2",
    "MODES",
    "SHAPERS",
    "AntiSwayController",
    "ControllerConfig",
    "GainSchedule",
    "LqrWeights",
    "NotchFilter",
    "TrapezoidalReference",
    "keep_in_box",
    "lqr_gains",
    "notch_coefficients",
]

MODES = ("feedforward", "2dof")
"""Controller modes compared in paper §5: notch feed-forward only, or notch + LQR."""

SHAPERS = ("notch", "none", "zv", "zvd", "ei")
"""Feed-forward filters: the paper's notch, none, or a ZV, ZVD or EI input shaper
(index = the FMU's ``shaper`` parameter)."""

_STABILITY_MARGIN = 1e-6  # [1/s] closed-loop eigenvalues must satisfy Re(lambda) < -margin


# --------------------------------------------------------------------------- LQR


def _weights_tuple(Q: object) -> tuple[float, float, float, float]:
    try:
        q = tuple(float(v) for v in np.asarray(Q, dtype=float).ravel())
    except (TypeError, ValueError) as exc:
        raise ParameterError("Q", Q, "must be 4 numbers (the diagonal of Q)") from exc
    if len(q) != 4:
        raise ParameterError("Q", Q, "must have exactly 4 entries (the diagonal of Q)")
    for i, v in enumerate(q):
        if not math.isfinite(v):
            raise ParameterError(f"Q[{i}]", v, "must be finite")
        if v < 0.0:
            raise ParameterError(f"Q[{i}]", v, "must be >= 0")
    return q  # type: ignore[return-value]


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights of eq. (13).

    Parameters
    ----------
    Q : tuple of 4 float
        Diagonal of Q for the state ``[p - p_r, v - v_r, theta, omega]``
        (units 1/m², s²/m², 1/rad², s²/rad²; the cost is in V²·s).
    R : float
        Input weight [1/V²], > 0.
    """

    Q: tuple[float, float, float, float]
    R: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "Q", _weights_tuple(self.Q))
        object.__setattr__(self, "R", positive("R", self.R))


CASE1 = LqrWeights(Q=(10.0, 0.01, 200.0, 0.01), R=1.0)
"""Paper §4.4 case 1: weighted toward swing suppression."""

CASE2 = LqrWeights(Q=(500.0, 0.01, 20.0, 0.01), R=1.0)
"""Paper §4.4 case 2: weighted toward tracking the reference (the paper's choice)."""


def lqr_gains(
    params: CraneParameters,
    axis: str,
    Q: object,
    R: float,
    L: float | None = None,
) -> np.ndarray:
    """LQR state-feedback gain of one horizontal axis (eqs. (13)-(14)).

    Solves the continuous-time LQR of the design model eq. (12)
    (:func:`crane_cosim.crane_components.model.axis_state_space`) with ``control.lqr``.

    Parameters
    ----------
    params : CraneParameters
        The crane's parameters.
    axis : {"x", "y"}
        The axis.
    Q : sequence of 4 float
        Diagonal of the state weight, each >= 0.
    R : float
        Input weight [1/V²], > 0.
    L : float, optional
        Rope length of the design model [m]; defaults to ``params.L0``.

    Returns
    -------
    ndarray, shape (4,)
        ``F`` such that ``u = -F · [p - p_r, v - v_r, theta, omega]``
        (units V/m, V·s/m, V/rad, V·s/rad).

    Raises
    ------
    ParameterError
        Bad ``Q``, ``R``, ``axis`` or ``L``, or weights for which the Riccati
        equation has no stabilising solution (named ``"Q"``).
    """
    q = _weights_tuple(Q)
    r = positive("R", R)
    if L is not None:
        positive("L", L)
    A, B = axis_state_space(params, axis, L)
    try:
        K, _, _ = control.lqr(A, B, np.diag(q), np.array([[r]]))
    except Exception as exc:  # python-control / scipy raise several types
        raise ParameterError("Q", q, f"LQR has no solution for R = {r}: {exc}") from exc
    F = np.asarray(K, dtype=float).reshape(4)
    if not np.all(np.isfinite(F)):
        raise ParameterError("Q", q, f"LQR gain is not finite for R = {r}")
    eig = np.linalg.eigvals(A - B @ F.reshape(1, 4))
    if np.max(eig.real) >= -_STABILITY_MARGIN:
        raise ParameterError(
            "Q",
            q,
            f"LQR does not stabilise axis {axis!r} (closed-loop eigenvalue "
            f"{eig[np.argmax(eig.real)]:.3g}); every mode must be weighted "
            "(Q[0] > 0 and the swing weighted)",
        )
    return F


class _CubicTable:
    """Cubic spline (not-a-knot) of several quantities in ``log L``, evaluated in plain floats."""

    def __init__(self, L: np.ndarray, values: np.ndarray) -> None:
        x = np.log(np.asarray(L, dtype=float))
        cs = scipy.interpolate.CubicSpline(x, np.asarray(values, dtype=float), axis=0)
        self.x = [float(v) for v in x]
        self.lo, self.hi = float(L[0]), float(L[-1])
        # per interval j, per quantity: the cubic in (log L - x_j), highest power first
        c = cs.c
        self.c = [
            [tuple(float(c[p, j, q]) for p in range(4)) for q in range(c.shape[2])]
            for j in range(len(x) - 1)
        ]

    def __call__(self, L: float) -> list[float]:
        x = math.log(min(max(L, self.lo), self.hi))
        j = min(max(bisect.bisect_right(self.x, x) - 1, 0), len(self.c) - 1)
        d = x - self.x[j]
        return [((a * d + b) * d + e) * d + f for a, b, e, f in self.c[j]]


class GainSchedule:
    """LQR gains of one axis scheduled on the rope length: a table of ``control.lqr``.

    At construction :func:`lqr_gains` is solved on ``n`` rope lengths spaced
    geometrically over ``[L_min, L_max]``; :meth:`__call__` interpolates the four
    gains with a not-a-knot cubic spline in ``log L`` (lengths outside the range
    are clamped to it). With the default 16 points over 0.1-0.975 m the
    interpolated gains agree with ``control.lqr`` at intermediate lengths to a
    relative 2e-5 of each gain's largest value (tested; linear interpolation
    would give 4e-3).

    Parameters
    ----------
    params : CraneParameters
        The crane's parameters (the design model at each L).
    axis : {"x", "y"}
        The axis.
    weights : LqrWeights
        LQR weights.
    L_min, L_max : float
        Range of the table [m], ``0 < L_min < L_max``.
    n : int, optional
        Number of table points, >= 4 (default 16).

    Attributes
    ----------
    L : ndarray, shape (n,)
        The table's rope lengths [m].
    F : ndarray, shape (n, 4)
        The gains there (V/m, V·s/m, V/rad, V·s/rad).
    """

    def __init__(
        self,
        params: CraneParameters,
        axis: str,
        weights: LqrWeights,
        L_min: float,
        L_max: float,
        n: int = 16,
    ) -> None:
        L_min = positive("L_min", L_min)
        L_max = positive("L_max", L_max)
        if L_max <= L_min:
            raise ParameterError("L_max", L_max, f"must be > L_min = {L_min}")
        if int(n) != n or n < 4:
            raise ParameterError("n", n, "must be an integer >= 4")
        self.L = np.geomspace(L_min, L_max, int(n))
        self.F = np.array([lqr_gains(params, axis, weights.Q, weights.R, float(L)) for L in self.L])
        self._table = _CubicTable(self.L, self.F)

    def __call__(self, L: float) -> np.ndarray:
        """Interpolated gains at rope length ``L`` [m] (clamped to the table's range)."""
        return np.array(self._table(float(L)))


# ------------------------------------------------------------------ notch filter


def notch_coefficients(
    omega_n: float, zeta: float, h: float, damping: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete coefficients of the notch filter eq. (11).

    ``G(s) = (s² + 2 zeta omega_n s + omega_n²) / (s² + 2 damping omega_n s + omega_n²)``
    (the paper's denominator is ``s² + omega_n s + omega_n²``, i.e. damping 0.5),
    discretised by the bilinear (Tustin) transform pre-warped at ``omega_n``:
    ``s = c (z - 1)/(z + 1)`` with ``c = omega_n / tan(omega_n h / 2)``. This is
    :func:`scipy.signal.bilinear` with the sampling rate ``fs = c / 2`` instead
    of ``1/h`` (``scipy.signal.cont2discrete(method="bilinear")`` does not
    pre-warp). The map sends ``s = 0`` to ``z = 1`` (unit DC gain kept) and
    ``s = j omega_n`` to ``z = exp(j omega_n h)`` exactly (the notch stays on
    the sampled pendulum poles).

    Parameters
    ----------
    omega_n : float
        Notch (swing natural) frequency [rad/s], > 0.
    zeta : float
        Damping of the numerator zeros (the swing's damping ratio), in [0, 1).
    h : float
        Sampling period [s], with ``0 < omega_n h < pi``.
    damping : float, optional
        Damping ratio of the denominator poles, > 0 (paper: 0.5).

    Returns
    -------
    b, a : ndarray, shape (3,)
        Numerator and denominator in powers of ``z^-1``, ``a[0] = 1``.
    """
    omega_n = positive("omega_n", omega_n)
    zeta = nonnegative("zeta", zeta)
    if zeta >= 1.0:
        raise ParameterError("zeta", zeta, "must be < 1 (a notch needs complex zeros)")
    h = positive("h", h)
    damping = positive("damping", damping)
    if omega_n * h >= math.pi:
        raise ParameterError(
            "h", h, f"must be < pi/omega_n = {math.pi / omega_n:.4g} s for pre-warping"
        )
    c = omega_n / math.tan(0.5 * omega_n * h)
    num = [1.0, 2.0 * zeta * omega_n, omega_n**2]
    den = [1.0, 2.0 * damping * omega_n, omega_n**2]
    b, a = scipy.signal.bilinear(num, den, fs=0.5 * c)
    b = np.asarray(b, dtype=float) / a[0]
    a = np.asarray(a, dtype=float) / a[0]
    return b, a


class NotchFilter:
    """Stateful discrete notch filter eq. (11) (direct form II transposed).

    Parameters
    ----------
    omega_n : float
        Notch frequency [rad/s] (the swing's natural frequency ``sqrt(g/L)``).
    zeta : float
        Damping ratio of the notch zeros (the swing's own damping; 0 is a
        perfect notch).
    h : float
        Sampling period [s].
    damping : float, optional
        Damping ratio of the denominator (paper: 0.5).

    Attributes
    ----------
    b, a : ndarray, shape (3,)
        The coefficients (see :func:`notch_coefficients`).
    """

    def __init__(self, omega_n: float, zeta: float, h: float, damping: float = 0.5) -> None:
        self.omega_n = float(omega_n)
        self.zeta = float(zeta)
        self.h = float(h)
        self.damping = float(damping)
        self.b, self.a = notch_coefficients(omega_n, zeta, h, damping)
        self._b0, self._b1, self._b2 = (float(v) for v in self.b)
        self._a1, self._a2 = float(self.a[1]), float(self.a[2])
        self._z1 = 0.0
        self._z2 = 0.0

    def reset(self, u0: float = 0.0) -> None:
        """Reset to the steady state of a constant input ``u0`` (output = ``u0``)."""
        u0 = finite("u0", u0)
        # Steady state of DF2T with y = u0 (unit DC gain).
        self._z2 = (self._b2 - self._a2) * u0
        self._z1 = (self._b1 - self._a1) * u0 + self._z2

    def step(self, u: float) -> float:
        """Filter one sample ``u`` and return the output sample (same unit as ``u``)."""
        y = self._b0 * u + self._z1
        self._z1 = self._b1 * u - self._a1 * y + self._z2
        self._z2 = self._b2 * u - self._a2 * y
        return y

    def get_state(self) -> tuple[float, float]:
        """Return the filter's internal state ``(z1, z2)`` (a copy)."""
        return (self._z1, self._z2)

    def set_state(self, state: object) -> None:
        """Restore a state returned by :meth:`get_state`."""
        z1, z2 = (float(v) for v in state)  # type: ignore[union-attr]
        self._z1, self._z2 = z1, z2


# ---------------------------------------------------------- trapezoidal reference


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
        self._p0, self._v0, self._target = p0, v0, target
        self._s, self._w0, self._wp, self._a1, self._d1 = s, w0, wp, a1, d1
        self._T1 = t1
        self._T2 = t1 + t2
        self._T3 = t1 + t2 + t3
        self._n = 0
        self._done = self._T3 <= 0.0 and p0 == target
        self._pos = p0 if not self._done else target

    def _eval(self, tau: float) -> float:
        """Planned position ``P`` at time ``tau`` [s] after the plan's start."""
        s = self._s
        if tau >= self._T3:
            return self._target
        if tau < self._T1:
            return self._p0 + s * (self._w0 * tau + 0.5 * self._a1 * tau * tau)
        if tau < self._T2:
            p = self._p0 + s * (self._d1 + self._wp * (tau - self._T1))
            # Rounding guard: while cruising, the target is still >= d3 ahead.
            if s * (p - self._target) > 0.0:
                p = self._target
            return p
        r = self._T3 - tau
        return self._target - s * 0.5 * self.a_max * r * r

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
        if target != self._target:
            if not math.isfinite(target):
                raise InputError("target", target, "must be finite")
            self._plan(self._pos, self.velocity, float(target))

    def step(self) -> float:
        """Advance one period ``h``; return the mean speed command over it [m/s]."""
        if self._done:
            self.command = 0.0
            return 0.0
        self._n += 1
        tau = self._n * self.h
        p = self._eval(tau)
        v = (p - self._pos) / self.h
        self._pos = p
        if tau >= self._T3:
            self._done = True
        self.command = v
        return v

    @property
    def position(self) -> float:
        """Reference position at the current time [m]."""
        return self._pos

    @property
    def velocity(self) -> float:
        """Reference speed ``P'`` at the current time [m/s] (continuous profile)."""
        if self._done:
            return 0.0
        return self._eval_speed(self._n * self.h)

    @property
    def target(self) -> float:
        """Current target [m]."""
        return self._target

    @property
    def done(self) -> bool:
        """True once the reference rests at the target."""
        return self._done

    @property
    def remaining_time(self) -> float:
        """Time until the reference reaches the target [s] (0 when done)."""
        return 0.0 if self._done else max(self._T3 - self._n * self.h, 0.0)

    def get_state(self) -> tuple[float, float, float, float]:
        """Return ``(p0, v0, target, n)``: the plan's start and the ticks since."""
        return (self._p0, self._v0, self._target, float(self._n))

    def set_state(self, state: object) -> None:
        """Restore a state returned by :meth:`get_state` (the plan is recomputed)."""
        p0, v0, target, n = (float(v) for v in state)  # type: ignore[union-attr]
        self._plan(p0, v0, target)
        self._n = int(n)
        tau = self._n * self.h
        self._pos = p0 if self._n == 0 else self._eval(tau)
        self._done = tau >= self._T3 or (self._T3 <= 0.0 and p0 == target)
        if self._done:
            self._pos = target
        self.command = 0.0


# ------------------------------------------------------------------- controller


@dataclass(frozen=True)
class ControllerConfig:
    """Configuration of :class:`AntiSwayController` (SI units).

    Parameters
    ----------
    mode : {"feedforward", "2dof"}
        ``"feedforward"``: notch-filtered reference only; ``"2dof"``: plus LQR.
    weights : LqrWeights
        LQR weights (:data:`CASE1`, :data:`CASE2` (default) or custom).
    v_max_x, v_max_y, v_max_z : float
        Reference speed limits [m/s] (defaults 0.1, 0.1, 0.05).
    a_max_x, a_max_y, a_max_z : float
        Reference acceleration limits [m/s²] (defaults 0.2, 0.2, 0.1).
    u_max : float
        Output saturation of every servo voltage [V] (default 10).
    notch : bool
        Apply the notch filter (default True; False only for comparisons).
    notch_L : float or None
        Rope length the notch is tuned to [m]; None: ``params.L0``.
    notch_zeta : float or None
        Damping of the notch zeros; None: the swing's own damping
        ``D / (2 m L² omega_n)`` of each axis (about 3e-8).
    notch_damping : float
        Damping ratio of the notch's denominator (paper eq. (11): 0.5).
    z_gain : float or None
        Proportional gain of the hoist position servo [V/m]; None: critical
        damping of the loop with the hoist lag, ``1 / (4 K_z T_z)`` (25 V/m).
    swing_reference : bool
        False (paper): feed back ``theta`` and ``omega`` themselves. True: feed
        back their deviation from the swing the reference model predicts
        (a model-following 2-DOF whose feedback is zero on a perfect model).
    shaper : {"notch", "none", "zv", "zvd", "ei"}
        Feed-forward filter of the speed reference (default ``"notch"``, the
        paper's eq. (11); ``"notch"`` with ``notch=False`` is ``"none"``). ZV,
        ZVD and EI are input shapers (:mod:`crane_cosim.crane_components.shapers`) applied
        to the trapezoidal position with fractional delays.
    schedule_L : bool
        False (paper): notch/shaper, LQR gains and reference model designed once
        for ``design_L``. True: all three follow the measured rope length
        ``meas.L`` (times ``L_scale``) at every tick.
    design_L : float or None
        Rope length of the fixed design [m]; None: ``params.L0`` (the paper).
        ``notch_L``, when given, still overrides it for the notch alone.
    ei_vtol : float
        Tolerable residual vibration of the EI shaper, a fraction in (0, 1)
        (default 0.05 = 5 %).
    L_scale : float
        Factor on the measured rope length used for scheduling (default 1; e.g.
        0.8 or 1.2 to study a mis-estimated rope length).
    schedule_range : tuple of 2 float or None
        Rope lengths covered by the schedule [m] (estimates outside are clamped);
        None: ``(params.L_min, 1.5 params.L0)``.
    schedule_points : int
        Number of ``control.lqr`` solutions in the gain table (default 16).
    keep_in : tuple of 6 float or None
        None (paper): the target NP is followed as given. Else
        ``(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi)`` [m]: the box the target is
        clamped into before it is followed (the workspace shrunk by the load's
        extent and a wall margin, :func:`keep_in_box`), so that a target on a
        workspace wall is not overrun by the swing or the servo.
    hoist_lag_ff : bool
        False (paper): the hoist servo's feed-forward is the reference speed
        alone. True: plus ``T_z`` times the reference acceleration, which
        inverts the hoist's first-order lag, so that the hoist follows its
        trapezoid without the overshoot (about 3 mm) of the lagging servo.
    """

    mode: str = "2dof"
    weights: LqrWeights = CASE2
    v_max_x: float = 0.1
    v_max_y: float = 0.1
    v_max_z: float = 0.05
    a_max_x: float = 0.2
    a_max_y: float = 0.2
    a_max_z: float = 0.1
    u_max: float = 10.0
    notch: bool = True
    notch_L: float | None = None
    notch_zeta: float | None = None
    notch_damping: float = 0.5
    z_gain: float | None = None
    swing_reference: bool = False
    shaper: str = "notch"
    schedule_L: bool = False
    design_L: float | None = None
    ei_vtol: float = 0.05
    L_scale: float = 1.0
    schedule_range: tuple[float, float] | None = None
    schedule_points: int = 16
    keep_in: tuple[float, float, float, float, float, float] | None = None
    hoist_lag_ff: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError("mode", self.mode, f"must be one of {MODES}")
        if not isinstance(self.weights, LqrWeights):
            raise ParameterError("weights", self.weights, "must be an LqrWeights")
        for name in ("v_max_x", "v_max_y", "v_max_z", "a_max_x", "a_max_y", "a_max_z"):
            positive(name, getattr(self, name))
        positive("u_max", self.u_max)
        positive("notch_damping", self.notch_damping)
        if self.notch_L is not None:
            positive("notch_L", self.notch_L)
        if self.notch_zeta is not None:
            z = nonnegative("notch_zeta", self.notch_zeta)
            if z >= 1.0:
                raise ParameterError("notch_zeta", z, "must be < 1")
        if self.z_gain is not None:
            positive("z_gain", self.z_gain)
        if self.shaper not in SHAPERS:
            raise ParameterError("shaper", self.shaper, f"must be one of {SHAPERS}")
        if self.design_L is not None:
            positive("design_L", self.design_L)
        if not 0.0 < positive("ei_vtol", self.ei_vtol) < 1.0:
            raise ParameterError("ei_vtol", self.ei_vtol, "must be < 1")
        positive("L_scale", self.L_scale)
        if self.schedule_range is not None:
            try:
                lo, hi = (float(v) for v in self.schedule_range)
            except (TypeError, ValueError) as exc:
                raise ParameterError(
                    "schedule_range", self.schedule_range, "must be (L_min, L_max) [m]"
                ) from exc
            if not (positive("schedule_range", lo) < positive("schedule_range", hi)):
                raise ParameterError("schedule_range", self.schedule_range, "needs L_min < L_max")
        if int(self.schedule_points) != self.schedule_points or self.schedule_points < 4:
            raise ParameterError("schedule_points", self.schedule_points, "must be an integer >= 4")
        if self.keep_in is not None:
            try:
                box = tuple(finite("keep_in", float(v)) for v in self.keep_in)
            except (TypeError, ValueError) as exc:
                raise ParameterError("keep_in", self.keep_in, "must be 6 numbers [m]") from exc
            if len(box) != 6 or not (box[0] <= box[1] and box[2] <= box[3] and box[4] <= box[5]):
                raise ParameterError(
                    "keep_in", self.keep_in, "must be (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi), lo<=hi"
                )


def _zoh_swing_rows(params: CraneParameters, axis: str, L: float, h: float) -> np.ndarray:
    """Exact ZOH of eq. (12) at rope length L: ``(Ad, Bd)`` as a flat 20-vector."""
    A, B = axis_state_space(params, axis, L)
    M = np.zeros((5, 5))
    M[:4, :4] = A * h
    M[:4, 4:] = B * h
    E = scipy.linalg.expm(M)
    return np.concatenate([E[:4, :4].ravel(), E[:4, 4]])


def _sampled_loop_check(Ad: np.ndarray, Bd: np.ndarray, F: np.ndarray, axis: str, h: float) -> None:
    rho = np.max(np.abs(np.linalg.eigvals(Ad - np.outer(Bd, F))))
    if rho >= 1.0:
        raise ParameterError(
            "h", h, f"sampled LQR loop of axis {axis!r} is unstable (|z| = {rho:.4g})"
        )


class _Axis:
    """One horizontal axis: trapezoid -> notch or shaper -> (LQR) and its reference model."""

    def __init__(
        self,
        params: CraneParameters,
        axis: str,
        config: ControllerConfig,
        h: float,
    ) -> None:
        K, _T, D = params.axis(axis)
        self.K = K
        self.h = h
        self.D_m = D / params.m
        self.g = params.g
        v_max = getattr(config, f"v_max_{axis}")
        a_max = getattr(config, f"a_max_{axis}")
        self.traj = TrapezoidalReference(v_max, a_max, h)
        L_design = params.L0 if config.design_L is None else float(config.design_L)
        L_notch = L_design if config.notch_L is None else config.notch_L
        omega_n = math.sqrt(params.g / L_notch)
        if config.notch_zeta is None:
            zeta = D / (2.0 * params.m * L_notch * L_notch * omega_n)
        else:
            zeta = config.notch_zeta
        self.omega_n = omega_n
        self.notch_zeta = config.notch_zeta
        self.notch = NotchFilter(omega_n, zeta, h, config.notch_damping)
        kind = config.shaper
        if kind == "notch" and not config.notch:
            kind = "none"
        self.kind = kind
        self.use_notch = kind == "notch"
        self.scheduled = bool(config.schedule_L)
        self.feedback = config.mode == "2dof"
        self.swing_reference = bool(config.swing_reference)
        self.vtol = float(config.ei_vtol)
        w = config.weights
        design = None if config.design_L is None else L_design
        self.F = lqr_gains(params, axis, w.Q, w.R, design)
        self.f1, self.f2, self.f3, self.f4 = (float(v) for v in self.F)
        z = _zoh_swing_rows(params, axis, L_design, h)
        self.Ad, self.Bd = z[:16].reshape(4, 4), z[16:]
        if self.feedback:
            _sampled_loop_check(self.Ad, self.Bd, self.F, axis, h)
        Ad, Bd = self.Ad, self.Bd
        # Exact ZOH reference model; p does not feed anything.
        self.a01, self.b0 = float(Ad[0, 1]), float(Bd[0])
        self.a11, self.b1 = float(Ad[1, 1]), float(Bd[1])
        self.a21, self.a22, self.a23, self.b2 = (float(v) for v in (*Ad[2, 1:], Bd[2]))
        self.a31, self.a32, self.a33, self.b3 = (float(v) for v in (*Ad[3, 1:], Bd[3]))
        # -- beyond the paper: scheduling on L and input shapers
        self.schedule: GainSchedule | None = None
        self._model_table: _CubicTable | None = None
        self.snotch: ScheduledNotch | None = None
        self.shaper: PositionShaper | None = None
        if self.scheduled:
            lo, hi = config.schedule_range or (params.L_min, 1.5 * params.L0)
            self.L_lo, self.L_hi = float(lo), float(hi)
            n = int(config.schedule_points)
            if self.feedback:
                self.schedule = GainSchedule(params, axis, w, lo, hi, n)
            grid = np.geomspace(lo, hi, n)
            rows = np.array([_zoh_swing_rows(params, axis, float(L), h) for L in grid])
            if self.schedule is not None:
                for r, F in zip(rows, self.schedule.F, strict=True):
                    _sampled_loop_check(r[:16].reshape(4, 4), r[16:], F, axis, h)
            # the L-dependent coefficients of the reference model (swing rows)
            self._model_table = _CubicTable(grid, rows[:, [9, 10, 11, 18, 13, 14, 15, 19]])
            if kind == "notch":
                self.snotch = ScheduledNotch(h, config.notch_damping)
        if kind in ("zv", "zvd", "ei"):
            L_long = self.L_hi if self.scheduled else L_design
            longest = self._impulses(L_long).duration
            self.shaper = PositionShaper(self._impulses(L_design), h, 1.0001 * longest)
        self.reset(0.0)

    def _impulses(self, L: float) -> Impulses:
        w = math.sqrt(self.g / L)
        return shaper_impulses(self.kind, w, self.D_m / (2.0 * L * L * w), self.vtol)

    def reset(self, p: float) -> None:
        self.traj.reset(p)
        self.notch.reset(0.0)
        if self.snotch is not None:
            self.snotch.reset(p)
            self.ps = p
        if self.shaper is not None:
            self.shaper.reset(p)
        self.pr, self.vr, self.thr, self.omr = p, 0.0, 0.0, 0.0
        self._L_last = math.nan

    def step(self, target: float, p: float, v: float, th: float, om: float, umax: float) -> float:
        """One tick of the paper's fixed design (or a fixed shaper)."""
        traj = self.traj
        if target != traj._target:
            traj.set_target(target)
        if self.shaper is None:
            u_ref = traj.step() / self.K
        else:
            traj.step()
            ps_old = self.shaper.output
            u_ref = (self.shaper.step(traj._pos) - ps_old) / (self.h * self.K)
        u_ff = self.notch.step(u_ref) if self.use_notch else u_ref
        pr, vr, thr, omr = self.pr, self.vr, self.thr, self.omr
        if self.feedback:
            if self.swing_reference:
                th -= thr
                om -= omr
            u = u_ff - (self.f1 * (p - pr) + self.f2 * (v - vr) + self.f3 * th + self.f4 * om)
        else:
            u = u_ff
        if u > umax:
            u = umax
        elif u < -umax:
            u = -umax
        # Reference state at the next tick (exact ZOH of eq. (12) under u_ff).
        self.pr = pr + self.a01 * vr + self.b0 * u_ff
        self.vr = self.a11 * vr + self.b1 * u_ff
        self.thr = self.a21 * vr + self.a22 * thr + self.a23 * omr + self.b2 * u_ff
        self.omr = self.a31 * vr + self.a32 * thr + self.a33 * omr + self.b3 * u_ff
        return u

    def step_scheduled(
        self, target: float, p: float, v: float, th: float, om: float, umax: float, L: float
    ) -> float:
        """One tick with notch/shaper, gains and reference model at rope length ``L``."""
        traj = self.traj
        if target != traj._target:
            traj.set_target(target)
        if L != self._L_last:  # new coefficients only when the rope length changed
            self._L_last = L
            w = self._w = math.sqrt(self.g / L)
            self._zeta = self.D_m / (2.0 * L * L * w)
            if self.shaper is not None:
                self.shaper.set_impulses(shaper_impulses(self.kind, w, self._zeta, self.vtol))
            if self.schedule is not None:
                self._gains = self.schedule._table(L)
            self._model = self._model_table(L)  # type: ignore[misc]
        if self.shaper is not None:
            traj.step()
            sh = self.shaper
            ps_old = sh.output
            u_ff = (sh.step(traj._pos) - ps_old) / (self.h * self.K)
        elif self.snotch is not None:  # on the position: see ScheduledNotch
            traj.step()
            zeta = self._zeta if self.notch_zeta is None else self.notch_zeta
            ps = self.snotch.step(traj._pos, self._w, zeta)
            u_ff = (ps - self.ps) / (self.h * self.K)
            self.ps = ps
        else:
            u_ff = traj.step() / self.K
        pr, vr, thr, omr = self.pr, self.vr, self.thr, self.omr
        if self.schedule is not None:
            if self.swing_reference:
                th -= thr
                om -= omr
            f1, f2, f3, f4 = self._gains
            u = u_ff - (f1 * (p - pr) + f2 * (v - vr) + f3 * th + f4 * om)
        else:
            u = u_ff
        if u > umax:
            u = umax
        elif u < -umax:
            u = -umax
        a21, a22, a23, b2, a31, a32, a33, b3 = self._model
        self.pr = pr + self.a01 * vr + self.b0 * u_ff
        self.vr = self.a11 * vr + self.b1 * u_ff
        self.thr = a21 * vr + a22 * thr + a23 * omr + b2 * u_ff
        self.omr = a31 * vr + a32 * thr + a33 * omr + b3 * u_ff
        return u

    def get_state(self) -> list[float]:
        extra: list[float] = []
        if self.snotch is not None:
            extra = [*self.snotch.get_state(), self.ps]
        elif self.shaper is not None:
            extra = self.shaper.get_state()
        return [
            *self.traj.get_state(),
            *self.notch.get_state(),
            self.pr,
            self.vr,
            self.thr,
            self.omr,
            *extra,
        ]

    @property
    def state_size(self) -> int:
        if self.snotch is not None:
            return _AXIS_STATE + 4
        if self.shaper is not None:
            return _AXIS_STATE + self.shaper.history_length + 1
        return _AXIS_STATE

    def set_state(self, s: list[float]) -> None:
        self._L_last = math.nan
        self.traj.set_state(s[0:4])
        self.notch.set_state(s[4:6])
        self.pr, self.vr, self.thr, self.omr = s[6:10]
        if self.snotch is not None:
            self.snotch.set_state(s[10:13])
            self.ps = s[13]
        elif self.shaper is not None:
            self.shaper.set_state(s[10:])


_MEAS = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "z_load")
_AXIS_STATE = 10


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


class AntiSwayController:
    """The 2-DOF anti-sway controller of paper §4 (X, Y with swing control; Z servo).

    Parameters
    ----------
    params : CraneParameters
        Design-model parameters (motor gains, time constants, rope length, g).
    config : ControllerConfig
        Mode, LQR weights, reference limits, saturation, notch options.
    h : float
        Controller period [s], > 0 (default 1 ms). The sampled LQR loop must be
        stable at this period (checked).

    Attributes
    ----------
    F_x, F_y : ndarray, shape (4,)
        LQR gains of X and Y (from ``control.lqr`` at construction), at the
        design rope length (``config.design_L``, default ``params.L0``).
    omega_n : float
        Notch frequency of the fixed design [rad/s].
    z_gain : float
        Hoist position gain [V/m].
    L_schedule : float
        With ``config.schedule_L``: the rope length used at the last tick [m]
        (``L_scale`` times the measured one, clamped to the schedule's range).

    Notes
    -----
    The reference starts, at the first :meth:`step` after construction or
    :meth:`reset`, at rest at the measured trolley position ``(x_t, y_t)`` and
    load height ``z_load``. ``u_z > 0`` is assumed to raise the load. With
    ``config.schedule_L`` the measurement must also have the rope length ``L``
    [m].
    """

    def __init__(
        self,
        params: CraneParameters = DEFAULT_PARAMETERS,
        config: ControllerConfig | None = None,
        h: float = 1e-3,
    ) -> None:
        if config is None:
            config = ControllerConfig()
        if not isinstance(params, CraneParameters):
            raise ParameterError("params", params, "must be a CraneParameters")
        if not isinstance(config, ControllerConfig):
            raise ParameterError("config", config, "must be a ControllerConfig")
        self.h = positive("h", h)
        self.params = params
        self.config = config
        self._x = _Axis(params, "x", config, self.h)
        self._y = _Axis(params, "y", config, self.h)
        self._z = TrapezoidalReference(config.v_max_z, config.a_max_z, self.h)
        self.F_x = self._x.F.copy()
        self.F_y = self._y.F.copy()
        self._scheduled = bool(config.schedule_L)
        if self._scheduled:
            self._L_lo, self._L_hi = self._x.L_lo, self._x.L_hi
        self._L_scale = float(config.L_scale)
        self.L_schedule = params.L0 if config.design_L is None else float(config.design_L)
        self._state_size = 2 + self._x.state_size + self._y.state_size + 4
        self.omega_n = self._x.omega_n
        self.z_gain = (
            1.0 / (4.0 * params.K_z * params.T_z) if config.z_gain is None else config.z_gain
        )
        self._kz_inv = 1.0 / params.K_z
        self._umax = float(config.u_max)
        self._keep_in = None if config.keep_in is None else tuple(map(float, config.keep_in))
        self._lag_ff = bool(config.hoist_lag_ff)
        self.reset()

    def reset(self) -> None:
        """Forget everything; the next :meth:`step` re-initialises from the measurement."""
        self._initialised = False
        self._ticks = 0
        self._x.reset(0.0)
        self._y.reset(0.0)
        self._z.reset(0.0)

    def _initialise(self, x_t: float, y_t: float, z: float) -> None:
        self._x.reset(x_t)
        self._y.reset(y_t)
        self._z.reset(z)
        self._initialised = True

    def step(self, target: object, meas: object) -> tuple[float, float, float]:
        """Compute the servo voltages for one period and advance by ``h``.

        Parameters
        ----------
        target : array_like, shape (3,)
            Next position NP of the load [m] (bottom-face centre, world frame).
        meas : object
            Measurement with the attributes ``x_t, y_t`` [m], ``vx_t, vy_t`` [m/s],
            ``alpha, beta`` [rad], ``dalpha, dbeta`` [rad/s] and ``z_load`` [m]
            (e.g. :class:`crane_cosim.crane_components.plant.PlantOutputs`).

        Returns
        -------
        tuple of float
            ``(u_x, u_y, u_z)`` [V], each within ``±u_max``.

        Raises
        ------
        InputError
            A non-finite or malformed target or measurement (named).
        """
        try:
            tx, ty, tz = target  # type: ignore[misc]
            tx, ty, tz = float(tx), float(ty), float(tz)
        except (TypeError, ValueError) as exc:
            raise InputError("target", target, "must be 3 numbers (x, y, z) [m]") from exc
        try:
            x = float(meas.x_t)  # type: ignore[attr-defined]
            y = float(meas.y_t)  # type: ignore[attr-defined]
            vx = float(meas.vx_t)  # type: ignore[attr-defined]
            vy = float(meas.vy_t)  # type: ignore[attr-defined]
            al = float(meas.alpha)  # type: ignore[attr-defined]
            be = float(meas.beta)  # type: ignore[attr-defined]
            dal = float(meas.dalpha)  # type: ignore[attr-defined]
            dbe = float(meas.dbeta)  # type: ignore[attr-defined]
            z = float(meas.z_load)  # type: ignore[attr-defined]
        except (AttributeError, TypeError, ValueError) as exc:
            raise InputError("meas", meas, f"needs numeric attributes {_MEAS}") from exc
        # One finiteness test for all (NaN/inf propagate through the sum).
        if not math.isfinite(tx + ty + tz + x + y + vx + vy + al + be + dal + dbe + z):
            for name, val in zip(
                ("target[0]", "target[1]", "target[2]"), (tx, ty, tz), strict=True
            ):
                finite_input(name, val)
            for name in _MEAS:
                finite_input(name, getattr(meas, name))
        if not self._initialised:
            self._initialise(x, y, z)
        if self._keep_in is not None:
            tx, ty, tz = _clamp_target(tx, ty, tz, self._keep_in)
        umax = self._umax
        if self._scheduled:
            try:
                L = float(meas.L)  # type: ignore[attr-defined]
            except (AttributeError, TypeError, ValueError) as exc:
                raise InputError("meas", meas, "needs a numeric rope length L [m]") from exc
            L = finite_input("L", L) * self._L_scale
            L = self._L_lo if L < self._L_lo else (self._L_hi if L > self._L_hi else L)
            self.L_schedule = L
            u_x = self._x.step_scheduled(tx, x, vx, al, dal, umax, L)
            u_y = self._y.step_scheduled(ty, y, vy, be, dbe, umax, L)
        else:
            u_x = self._x.step(tx, x, vx, al, dal, umax)
            u_y = self._y.step(ty, y, vy, be, dbe, umax)
        if self._lag_ff:
            u_z = self._step_hoist(tz, z)
            self._ticks += 1
            return u_x, u_y, u_z
        zt = self._z
        if tz != zt._target:
            zt.set_target(tz)
        zr = zt._pos
        u_z = zt.step() * self._kz_inv + self.z_gain * (zr - z)
        if u_z > umax:
            u_z = umax
        elif u_z < -umax:
            u_z = -umax
        self._ticks += 1
        return u_x, u_y, u_z

    def _step_hoist(self, tz: float, z: float) -> float:
        """Hoist voltage of one period; with ``hoist_lag_ff`` the lag is inverted."""
        zt = self._z
        if tz != zt._target:
            zt.set_target(tz)
        zr = zt._pos
        v0 = zt.velocity
        u_z = zt.step() * self._kz_inv + self.z_gain * (zr - z)
        # P'' over the period times T_z: the speed the lag T_z v' + v = K_z u would lose
        u_z += self.params.T_z * (zt.velocity - v0) / self.h * self._kz_inv
        umax = self._umax
        return umax if u_z > umax else (-umax if u_z < -umax else u_z)

    @property
    def time(self) -> float:
        """Controller time [s]: ticks since the (re)initialisation times ``h``."""
        return self._ticks * self.h

    @property
    def reference(self) -> tuple[float, float, float, float, float]:
        """``(x_r, y_r, z_r, vx_r, vy_r)`` at the current time [m, m/s].

        ``x_r, vx_r, y_r, vy_r`` are the feedback reference (the design model's
        cart states under the notch-filtered feed-forward); ``z_r`` is the hoist's
        trapezoidal reference.
        """
        return (self._x.pr, self._y.pr, self._z.position, self._x.vr, self._y.vr)

    @property
    def profile(self) -> tuple[float, float, float, float, float, float]:
        """Trapezoidal profiles ``(x, y, z, vx, vy, vz)`` at the current time [m, m/s]."""
        X, Y, Z = self._x.traj, self._y.traj, self._z
        return (X.position, Y.position, Z.position, X.velocity, Y.velocity, Z.velocity)

    @property
    def swing_reference(self) -> tuple[float, float, float, float]:
        """Swing the reference model predicts ``(alpha_r, beta_r, dalpha_r, dbeta_r)``."""
        return (self._x.thr, self._y.thr, self._x.omr, self._y.omr)

    @property
    def profile_done(self) -> bool:
        """True once all three trapezoidal references rest at their targets."""
        return self._x.traj.done and self._y.traj.done and self._z.done

    def gains(self, L: float) -> tuple[np.ndarray, np.ndarray]:
        """LQR gains ``(F_x, F_y)`` the controller uses at rope length ``L`` [m].

        Scheduled: the interpolated table (``L`` clamped to its range); else the
        fixed gains. Shapes (4,), units V/m, V·s/m, V/rad, V·s/rad.
        """
        sx, sy = self._x.schedule, self._y.schedule
        if sx is None or sy is None:
            return self.F_x.copy(), self.F_y.copy()
        return sx(L), sy(L)

    @property
    def impulses(self) -> tuple[object, object]:
        """Current impulse sequences ``(x, y)`` of the input shapers (None without)."""
        return tuple(None if a.shaper is None else a.shaper.impulses for a in (self._x, self._y))

    def get_state(self) -> np.ndarray:
        """Return a copy of the whole internal state as a flat float array."""
        return np.array(
            [
                float(self._initialised),
                float(self._ticks),
                *self._x.get_state(),
                *self._y.get_state(),
                *self._z.get_state(),
            ],
            dtype=float,
        )

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state returned by :meth:`get_state` (same configuration)."""
        s = np.asarray(state, dtype=float).ravel()
        n = self._state_size
        if s.shape != (n,) or not np.all(np.isfinite(s)):
            raise InputError("state", state, f"must be {n} finite floats")
        v = s.tolist()
        self._initialised = bool(v[0])
        self._ticks = int(v[1])
        a = 2
        nx, ny = self._x.state_size, self._y.state_size
        self._x.set_state(v[a : a + nx])
        a += nx
        self._y.set_state(v[a : a + ny])
        a += ny
        self._z.set_state(v[a : a + 4])
