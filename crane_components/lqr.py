"""LQR design of the anti-sway controller (paper eqs. (13)-(14)) and its gain schedule.

:func:`lqr_gains` solves the continuous-time LQR of the design model eq. (12)
(the stabilising Riccati solution of :func:`scipy.linalg.solve_continuous_are`,
the same computation as ``control.lqr`` without slycot); :class:`GainSchedule`
tabulates it over rope lengths and interpolates in ``log L`` (beyond the paper).
The exact zero-order hold of the design model (the controller's reference model)
and the stability check of the sampled loop live here too.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ._checks import positive
from .errors import ParameterError
from .model import axis_state_space
from .params import CraneParameters

__all__ = ["CASE1", "CASE2", "GainSchedule", "LqrWeights", "lqr_gains"]

_STABILITY_MARGIN = 1e-6  # [1/s] closed-loop eigenvalues must satisfy Re(lambda) < -margin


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
    (:func:`crane_cosim.crane_components.model.axis_state_space`): ``X`` from
    :func:`scipy.linalg.solve_continuous_are`, ``F = R^-1 B^T X``. This is what
    ``control.lqr`` computes when slycot is not installed, bit for bit (tested);
    python-control itself is not imported, its import costs about 2 s in every
    fresh interpreter that loads the controller.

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
        R_ = np.array([[r]])
        X = scipy.linalg.solve_continuous_are(A, B, np.diag(q), R_)
        K = np.linalg.solve(R_, B.T @ X)
    except Exception as exc:  # scipy raises several types (LinAlgError, ValueError)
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
        import scipy.interpolate  # only scheduled designs need it (import: about 0.5 s)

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

    def locate(self, L: float) -> tuple[int, float]:
        """Interval ``j`` of ``L`` [m] (clamped to the range) and ``log L - x_j``."""
        x = math.log(min(max(L, self.lo), self.hi))
        j = min(max(bisect.bisect_right(self.x, x) - 1, 0), len(self.c) - 1)
        return j, x - self.x[j]

    def at(self, j: int, d: float) -> list[float]:
        """The quantities at a :meth:`locate` result (of this table or one on the same grid)."""
        return [((a * d + b) * d + e) * d + f for a, b, e, f in self.c[j]]

    def __call__(self, L: float) -> list[float]:
        return self.at(*self.locate(L))


class GainSchedule:
    """LQR gains of one axis scheduled on the rope length: a table of :func:`lqr_gains`.

    At construction :func:`lqr_gains` is solved on ``n`` rope lengths spaced
    geometrically over ``[L_min, L_max]``; :meth:`__call__` interpolates the four
    gains with a not-a-knot cubic spline in ``log L`` (lengths outside the range
    are clamped to it). With the default 16 points over 0.1-0.975 m the
    interpolated gains agree with :func:`lqr_gains` at intermediate lengths to a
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
