"""Design model of one horizontal axis: eq. (12) of the paper, as reconstructed.

Per axis d in {x, y}, state ``[p, v, theta, omega]`` (trolley position [m],
velocity [m/s], swing angle [rad], swing rate [rad/s]) and input ``u`` [V]::

    p'     = v
    v'     = (K u - v) / T                         (first-order velocity servo)
    theta' = omega
    omega' = (K u - v) / (T L) - g/L theta - D/(m L²) omega

i.e. ``omega' = a / L - g/L theta`` with the trolley acceleration ``a``: the
swing angle is positive when the load trails the trolley (the load hangs at
``p - L sin theta``). These are the matrices of eq. (12) with K_d in both rows
of B; with the defaults of :mod:`crane_cosim.crane_components.params` they reproduce the
printed LQR gains. The paper writes the state as reference minus trolley,
``[p_r - p, v_r - v, theta, omega]``; the same (A, B) govern the deviation
``[p - p_r, v - v_r, theta, omega]`` used by the controller.
"""

from __future__ import annotations

import numpy as np

from ._checks import nonnegative, positive
from .params import CraneParameters

__all__ = ["axis_matrices", "axis_state_space"]


def axis_matrices(
    K: float, T: float, L: float, g: float, D: float = 0.0, m: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A, B) of one axis.

    Parameters
    ----------
    K : float
        Motor gain [m/(s·V)].
    T : float
        Motor time constant [s].
    L : float
        Rope length [m].
    g : float
        Gravitational acceleration [m/s²].
    D : float, optional
        Swing friction [kg·m²/s].
    m : float, optional
        Load mass [kg].

    Returns
    -------
    A : ndarray, shape (4, 4)
        State matrix [1/s, 1/s², ...].
    B : ndarray, shape (4, 1)
        Input matrix (per volt).
    """
    K = positive("K", K)
    T = positive("T", T)
    L = positive("L", L)
    g = positive("g", g)
    D = nonnegative("D", D)
    m = positive("m", m)
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, -1.0 / T, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, -1.0 / (T * L), -g / L, -D / (m * L * L)],
        ]
    )
    B = np.array([[0.0], [K / T], [0.0], [K / (T * L)]])
    return A, B


def axis_state_space(
    params: CraneParameters, axis: str, L: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of axis ``"x"`` or ``"y"`` for a parameter set.

    Parameters
    ----------
    params : CraneParameters
        The crane's parameters.
    axis : {"x", "y"}
        Which horizontal axis.
    L : float, optional
        Rope length [m]; defaults to ``params.L0``.

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
    """
    K, T, D = params.axis(axis)
    return axis_matrices(K, T, params.L0 if L is None else L, params.g, D, params.m)
