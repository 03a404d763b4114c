"""The notch filter of paper eq. (11): Tustin-discretised, pre-warped at the swing frequency."""

from __future__ import annotations

import math

import numpy as np

from ._checks import finite, nonnegative, positive
from .errors import ParameterError

__all__ = ["NotchFilter", "notch_coefficients"]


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
    pre-warp); :func:`_tustin` computes it here with numpy in the same floating
    point operations, so the coefficients equal scipy's bit for bit (tested)
    without importing ``scipy.signal`` (about 1.8 s in every fresh interpreter).
    The map sends ``s = 0`` to ``z = 1`` (unit DC gain kept) and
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
    b, a = _tustin(num, c), _tustin(den, c)
    return b / a[0], a / a[0]


def _tustin(poly: list[float], c: float) -> np.ndarray:
    """``(z + 1)^n poly(c (z - 1)/(z + 1))`` for a polynomial ``poly`` of degree ``n`` in ``s``.

    Coefficients in powers of ``s`` and of ``z`` highest first. As in
    :func:`scipy.signal.bilinear` the factor ``c`` [1/s] is split as ``sqrt(c)``
    between ``(z + 1)`` and ``(z - 1)``, and the terms are summed from the
    constant one up, so the rounding is scipy's.
    """
    n = len(poly) - 1
    root = np.sqrt(c)
    plus = np.array([1.0, 1.0]) / root  # (z + 1) / sqrt(c), lowest power first
    minus = np.array([-1.0, 1.0]) * root  # (z - 1) sqrt(c)

    def power(p: np.ndarray, k: int) -> np.ndarray:
        out = np.array([1.0])
        for i in range(k):
            out = p if i == 0 else np.convolve(out, p)
        return out

    total = sum(
        np.convolve(coef * power(plus, n - k), power(minus, k)) for k, coef in enumerate(poly[::-1])
    )
    return np.asarray(total, dtype=float)[::-1]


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
