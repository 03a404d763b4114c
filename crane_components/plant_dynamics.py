"""The plant's pieces in closed form: axis ZOH, hoist with hard stops, the swing's right-hand side.

Used by :class:`crane_cosim.crane_components.plant.CranePlant` (equations in its module
docstring and ``docs/model/plant.md``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

# (row, column) of Phi's non-zero pattern, then Gamma's four rows (column 4 of the expm)
__all__: list[str] = []  # internal: used by the plant and the controller


_ZOH_ENTRIES = ((0, 1), (1, 1), (2, 1), (2, 2), (2, 3), (3, 1), (3, 2), (3, 3))
_ZOH_ENTRIES += ((0, 4), (1, 4), (2, 4), (3, 4))


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[float, ...]:
    """Exact ZOH of one axis, packed as its 12 structurally non-zero coefficients.

    ``expm([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]``. The position does not
    feed back and the velocity is driven by the input only, so (exactly, also in
    floating point) ``Phi`` has the pattern ``[[1, a, 0, 0], [0, b, 0, 0],
    [0, c, d, e], [0, f, g, k]]``.
    """
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[:4, 4] = B[:, 0]
    E = scipy.linalg.expm(M * h)
    return tuple(float(E[i, j]) for i, j in _ZOH_ENTRIES)


def _hoist_advance(
    L: float, v: float, c: float, tau: float, T: float, L_min: float, L_max: float
) -> tuple[float, float]:
    """Advance the hoist exactly by ``tau`` for a constant target velocity ``c``.

    ``v' = (c - v) / T``, ``L' = -v``, with hard stops at ``L_min`` (fully up) and
    ``L_max`` (load on the floor): reaching a stop sets ``v = 0`` and the hoist
    stays there while its servo pushes outward. Piecewise closed form; the stop
    time is found by bisection on the (monotone) stretch that contains it.

    Returns
    -------
    L, v : float
        Rope length [m] and hoist velocity [m/s] after ``tau``.
    """
    for _ in range(8):  # at most a few stop/leave segments in one interval
        if L >= L_max and v <= 0.0:
            if c <= 0.0:
                return L_max, 0.0
            L, v = L_max, 0.0
        elif L <= L_min and v >= 0.0:
            if c >= 0.0:
                return L_min, 0.0
            L, v = L_min, 0.0
        d = v - c
        em = math.expm1(-tau / T)
        L_end = L - c * tau + d * T * em
        v_end = c + d * (1.0 + em)
        # L(t) has at most one extremum, where v changes sign.
        t_ext = -1.0
        if (v > 0.0 > v_end) or (v < 0.0 < v_end):
            t_ext = -T * math.log(-c / d)
            L_ext = L - c * t_ext - c * T - d * T
            if L_ext > L_max or L_ext < L_min:
                t_a, t_b = 0.0, t_ext
                bound = L_max if L_ext > L_max else L_min
            elif L_end > L_max or L_end < L_min:
                t_a, t_b = t_ext, tau
                bound = L_max if L_end > L_max else L_min
            else:
                return L_end, v_end
        elif L_end > L_max or L_end < L_min:
            t_a, t_b = 0.0, tau
            bound = L_max if L_end > L_max else L_min
        else:
            return L_end, v_end
        # bisection for the first time L(t) reaches ``bound`` on [t_a, t_b]
        out_is_above = bound == L_max
        for _ in range(200):
            t_m = 0.5 * (t_a + t_b)
            if t_m <= t_a or t_m >= t_b:
                break
            L_m = L - c * t_m + d * T * math.expm1(-t_m / T)
            if (L_m > bound) == out_is_above and L_m != bound:
                t_b = t_m
            else:
                t_a = t_m
        L, v = bound, 0.0
        tau -= t_b
        if tau <= 0.0:
            return L, v
    return L, v


def _swing_rates(
    al: float,
    dal: float,
    be: float,
    dbe: float,
    ax: float,
    ay: float,
    L: float,
    Ld: float,
    g: float,
    dx: float,
    dy: float,
) -> tuple[float, float]:
    """Swing accelerations ``(alpha'', beta'')`` [rad/s²] of the nonlinear plant.

    Parameters
    ----------
    al, dal, be, dbe : float
        ``alpha`` [rad], ``alpha'`` [rad/s], ``beta`` [rad], ``beta'`` [rad/s].
    ax, ay : float
        Trolley accelerations [m/s²].
    L, Ld : float
        Rope length [m] and its rate ``L'`` [m/s].
    g : float
        Gravity [m/s²].
    dx, dy : float
        Swing damping per unit mass ``D_d / m`` [m²/s].
    """
    sa, ca, sb, cb = math.sin(al), math.cos(al), math.sin(be), math.cos(be)
    iL = 1.0 / L
    icb = 1.0 / cb
    dda = (
        (ca * ax - g * sa) * iL * icb
        - 2.0 * Ld * dal * iL
        + 2.0 * sb * icb * dal * dbe
        - dx * dal * iL * iL * icb * icb
    )
    ddb = (
        (cb * ay - sb * (sa * ax + g * ca)) * iL
        - 2.0 * Ld * dbe * iL
        - sb * cb * dal * dal
        - dy * dbe * iL * iL
    )
    return dda, ddb
