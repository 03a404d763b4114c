"""The 3-axis overhead crane with a swinging load: linear and nonlinear plant.

Girder X and cart Y are first-order velocity servos (gain ``K_d`` [m/(s·V)], time
constant ``T_d`` [s]); the hoist Z is a velocity servo too (``K_z``, ``T_z``; a
positive hoist velocity ``v_z`` lifts the load, the rope length obeys
``L' = -v_z`` and is held in ``[L_min, L_max]`` by hard stops, ``L_max`` putting
the load's bottom face on the floor). The load hangs from the trolley at the fixed
height ``params.suspension_height`` and swings by ``alpha`` (in X) and ``beta``
(in Y), both positive when the load trails the trolley. Its centre of mass is at::

    r = (x_t - L sin(alpha) cos(beta),  y_t - L sin(beta),  H - L cos(alpha) cos(beta))

Two models share one interface (:class:`CranePlant`):

linear (``linear=True``, paper-faithful)
    Eq. (12) per axis, exactly the design model
    :func:`crane_cosim.crane_components.model.axis_state_space` with the constant rope length
    ``L0``, discretised by an exact zero-order hold (``expm`` of the augmented
    matrix, cached per step size). The hoist moves the load and the reported
    rope length ``L``, but the swing dynamics keep ``L0``.

nonlinear (``linear=False``)
    The spherical pendulum with moving suspension point and varying rope length
    (Lagrange equations, see ``docs/model/plant.md``)::

        alpha'' = (cos(alpha) a_x - g sin(alpha)) / (L cos(beta)) - 2 L' alpha' / L
                  + 2 tan(beta) alpha' beta' - D_x alpha' / (m L² cos²(beta))
        beta''  = (cos(beta) a_y - sin(beta) (sin(alpha) a_x + g cos(alpha))) / L
                  - 2 L' beta' / L - sin(beta) cos(beta) alpha'² - D_y beta' / (m L²)

    with the trolley accelerations ``a_d = (K_d u_d - v_d) / T_d``. The servos
    (trolley and hoist) are advanced in closed form; the swing by fixed-step RK4
    sub-steps no longer than ``max_substep``.

The module imports neither pythonfmu nor fmpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import finite_input, positive
from .errors import InputError, ParameterError
from .model import axis_state_space
from .params import DEFAULT_PARAMETERS, CraneParameters
from .plant_dynamics import _hoist_advance, _swing_rates, _zoh

__all__ = ["STATE_NAMES", "CranePlant", "PlantOutputs"]

STATE_NAMES: tuple[str, ...] = (
    "t_base",
    "n_steps",
    "h_last",
    "x_t",
    "vx_t",
    "alpha",
    "dalpha",
    "y_t",
    "vy_t",
    "beta",
    "dbeta",
    "L",
    "v_z",
)
"""Layout of :meth:`CranePlant.get_state`. Time is ``t_base + n_steps * h_last`` [s]
(kept as a count of equal steps, not a float sum); positions [m], velocities
[m/s], angles [rad], rates [rad/s]; ``v_z`` is the hoist velocity (up > 0) [m/s]."""

_N_STATE = len(STATE_NAMES)
_SUBSTEP_RTOL = 1e-12  # h/max_substep within this of an integer k gives k sub-steps


@dataclass(frozen=True)
class PlantOutputs:
    """Measured outputs of the crane (SI units, world frame, z up from the floor).

    Attributes
    ----------
    x_t, y_t : float
        Trolley position: girder X and cart Y [m].
    vx_t, vy_t : float
        Trolley velocity [m/s].
    alpha, beta : float
        Swing angles in X and Y [rad], positive when the load trails the trolley.
    dalpha, dbeta : float
        Swing rates [rad/s].
    L : float
        Rope length, suspension point to the load's centre of mass [m] (the
        actual hoist rope length in both models).
    x_load, y_load, z_load : float
        Centre of the load column's bottom face [m].
    """

    x_t: float
    y_t: float
    vx_t: float
    vy_t: float
    alpha: float
    beta: float
    dalpha: float
    dbeta: float
    L: float
    x_load: float
    y_load: float
    z_load: float


_OUTPUT_FIELDS = tuple(PlantOutputs.__dataclass_fields__)
_new_outputs = object.__new__


def _zoh_axis(
    coef: tuple[float, ...], p: float, v: float, th: float, om: float, u: float
) -> tuple[float, float, float, float]:
    """One exact-ZOH step of an axis (eq. (12)) with the voltage ``u`` held.

    ``coef`` are the axis's twelve coefficients ``a b c d e f g k G0 G1 G2 G3``;
    returns the new ``(position, speed, swing angle, swing rate)``.
    """
    a, b, c, d, e, f, g, k, G0, G1, G2, G3 = coef
    return (
        p + (a * v + G0 * u),
        b * v + G1 * u,
        c * v + d * th + e * om + G2 * u,
        f * v + g * th + k * om + G3 * u,
    )


class CranePlant:
    """Overhead crane: trolley X/Y and hoist Z velocity servos with a swinging load.

    Parameters
    ----------
    params : CraneParameters, optional
        The shared parameter set (the controller's design model uses the same).
    linear : bool, optional
        ``True`` (default): eq. (12) per axis with the constant rope length ``L0``
        for the swing, exact ZOH (paper-faithful). ``False``: 3-D spherical
        pendulum with moving suspension point and varying rope length.
    max_substep : float, optional
        Longest internal RK4 sub-step of the nonlinear model [s]; a step ``h``
        is split into ``ceil(h / max_substep)`` equal sub-steps. Unused by the
        linear model (exact for any ``h``).

    Attributes
    ----------
    params : CraneParameters
        The parameter set.
    linear : bool
        ``True`` for the linear (paper) model, ``False`` for the nonlinear one.
    max_substep : float
        Longest RK4 sub-step of the nonlinear model [s].
    L_max : float
        Longest rope length [m]: the load's bottom face on the floor (z = 0).

    Raises
    ------
    ParameterError
        If ``max_substep`` is not finite and > 0 (names ``"max_substep"``), or
        ``params.z0 < 0`` (the load would start below the floor).

    Notes
    -----
    Inputs are the servo voltages ``u_x``, ``u_y``, ``u_z`` [V], held constant
    over a step. At :meth:`reset` the load rests on the floor-level start
    ``(x0, y0, z0)``, the trolley straight above it, ``L = L0``, all velocities 0.
    The attributes are fixed at construction: read them, build a new plant to
    change them.
    """

    state_names: tuple[str, ...] = STATE_NAMES

    def __init__(
        self,
        params: CraneParameters = DEFAULT_PARAMETERS,
        linear: bool = True,
        max_substep: float = 1e-3,
    ) -> None:
        if not isinstance(params, CraneParameters):
            raise ParameterError("params", params, "must be a CraneParameters")
        self.max_substep = positive("max_substep", max_substep)
        if params.z0 < 0.0:
            raise ParameterError("z0", params.z0, "must be >= 0 (the load starts on the floor)")
        self.params = params
        self.linear = bool(linear)
        p = params
        self._H = p.suspension_height
        self._L_min = p.L_min
        self.L_max = self._H - 0.5 * p.load_height  # load bottom face at z = 0
        self._half_height = 0.5 * p.load_height
        self._Ax, self._Bx = axis_state_space(p, "x")
        self._Ay, self._By = axis_state_space(p, "y")
        self._cache: dict[float, tuple] = {}
        self._h_coef = math.nan
        self._coef: tuple = ()
        self._open()
        self.reset()

    def _open(self) -> None:
        """Set up where the state lives before the first :meth:`reset` (here: attributes).

        :class:`~crane_components.ccore.NativeCranePlant` allocates and initialises
        its C buffer here.
        """

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulated time [s]: ``t_base + n_steps * h_last``."""
        return self._t_base + self._n * self._h_last

    # ------------------------------------------------------------------ state
    def reset(
        self, *, alpha: float = 0.0, beta: float = 0.0, dalpha: float = 0.0, dbeta: float = 0.0
    ) -> None:
        """Return to the start: time 0, load at ``(x0, y0, z0)``, ``L = L0``, at rest.

        Parameters
        ----------
        alpha, beta : float, optional
            Initial swing angles [rad] (default 0).
        dalpha, dbeta : float, optional
            Initial swing rates [rad/s] (default 0).
        """
        p = self.params
        self._t_base = 0.0
        self._n = 0
        self._h_last = 0.0
        self._x = p.x0
        self._vx = 0.0
        self._al = finite_input("alpha", alpha)
        self._dal = finite_input("dalpha", dalpha)
        self._y = p.y0
        self._vy = 0.0
        self._be = finite_input("beta", beta)
        self._dbe = finite_input("dbeta", dbeta)
        self._L = p.L0
        self._vz = 0.0

    def get_state(self) -> np.ndarray:
        """Return a copy of the whole internal state (layout :data:`STATE_NAMES`).

        Returns
        -------
        ndarray, shape (13,)
            Time bookkeeping, trolley, swing and hoist states (SI units).
        """
        return np.array(
            [
                self._t_base,
                float(self._n),
                self._h_last,
                self._x,
                self._vx,
                self._al,
                self._dal,
                self._y,
                self._vy,
                self._be,
                self._dbe,
                self._L,
                self._vz,
            ]
        )

    def set_state(self, s: np.ndarray) -> None:
        """Restore a state from :meth:`get_state`; stepping on continues bit-identically.

        Parameters
        ----------
        s : array_like, shape (13,)
            A state vector (layout :data:`STATE_NAMES`).

        Raises
        ------
        InputError
            If ``s`` has the wrong shape, non-finite entries, a negative or
            non-integer step count, or a rope length outside ``[L_min, L_max]``
            (names ``"state"``).
        """
        try:
            a = np.asarray(s, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError("state", s, "must be a numeric array") from exc
        if a.shape != (_N_STATE,):
            raise InputError("state", a.shape, f"must have shape ({_N_STATE},)")
        if not np.all(np.isfinite(a)):
            raise InputError("state", a, "must be finite")
        n = a[1]
        if n < 0 or n != math.floor(n) or a[2] < 0.0:
            raise InputError("state", a, "n_steps must be a non-negative integer, h_last >= 0")
        if not (self._L_min <= a[11] <= self.L_max):
            raise InputError(
                "state", a[11], f"rope length must be in [{self._L_min}, {self.L_max}]"
            )
        v = [float(x) for x in a]
        self._t_base = v[0]
        self._n = int(n)
        self._h_last = v[2]
        (self._x, self._vx, self._al, self._dal) = v[3:7]
        (self._y, self._vy, self._be, self._dbe) = v[7:11]
        self._L, self._vz = v[11], v[12]

    # ------------------------------------------------------------------ outputs
    def outputs(self) -> PlantOutputs:
        """Return the current outputs (see :class:`PlantOutputs`)."""
        # the frozen dataclass filled without its generated __init__ (twelve
        # object.__setattr__ calls): the same instance, built in a fifth of the time
        o = _new_outputs(PlantOutputs)
        o.__dict__.update(zip(_OUTPUT_FIELDS, self.output_values(), strict=True))
        return o

    def output_values(self) -> tuple[float, ...]:
        """The current outputs as a plain tuple, in the field order of :class:`PlantOutputs`.

        The same numbers as :meth:`outputs` without building the dataclass (the
        FMU adapter reads them once per step).
        """
        L, al, be = self._L, self._al, self._be
        sb, cb = math.sin(be), math.cos(be)
        return (
            self._x,
            self._y,
            self._vx,
            self._vy,
            al,
            be,
            self._dal,
            self._dbe,
            L,
            self._x - L * math.sin(al) * cb,
            self._y - L * sb,
            self._H - L * math.cos(al) * cb - self._half_height,
        )

    # ------------------------------------------------------------------ stepping
    def step(self, h: float, u_x: float, u_y: float, u_z: float) -> None:
        """Advance by ``h`` with the servo voltages held constant.

        Parameters
        ----------
        h : float
            Step size [s], finite and > 0.
        u_x, u_y, u_z : float
            Voltages of the girder, cart and hoist servos [V].

        Raises
        ------
        ParameterError
            If ``h`` is not finite and > 0 (names ``"h"``).
        InputError
            If an input is NaN or infinite (names ``"u_x"``, ``"u_y"`` or ``"u_z"``).
        """
        if not (h > 0.0 and h < math.inf):  # also rejects NaN
            raise ParameterError("h", h, "must be finite and > 0")
        if not math.isfinite(u_x):
            raise InputError("u_x", u_x, "must be finite")
        if not math.isfinite(u_y):
            raise InputError("u_y", u_y, "must be finite")
        if not math.isfinite(u_z):
            raise InputError("u_z", u_z, "must be finite")
        if h != self._h_coef:
            self._set_coefficients(h)
        if self.linear:
            self._step_linear(h, u_x, u_y, u_z)
        else:
            self._step_nonlinear(u_x, u_y, u_z)
        if h != self._h_last:
            self._t_base += self._n * self._h_last
            self._n = 0
            self._h_last = h
        self._n += 1

    def _set_coefficients(self, h: float) -> None:
        coef = self._cache.get(h)
        if coef is None:
            if len(self._cache) > 64:
                self._cache.clear()
            if self.linear:
                coef = (_zoh(self._Ax, self._Bx, h), _zoh(self._Ay, self._By, h))
            else:
                p = self.params
                n = max(1, math.ceil(h / self.max_substep * (1.0 - _SUBSTEP_RTOL)))
                s = h / n
                per_axis = []
                for T in (p.T_x, p.T_y):
                    per_axis.append(
                        (
                            math.exp(-0.5 * s / T),  # E(s/2)
                            math.exp(-s / T),  # E(s)
                            -T * math.expm1(-s / T),  # T (1 - E(s))
                        )
                    )
                coef = (n, s, per_axis[0], per_axis[1])
            self._cache[h] = coef
        self._coef = coef
        self._h_coef = h

    def _step_linear(self, h: float, u_x: float, u_y: float, u_z: float) -> None:
        cx, cy = self._coef
        self._x, self._vx, self._al, self._dal = _zoh_axis(
            cx, self._x, self._vx, self._al, self._dal, u_x
        )
        self._y, self._vy, self._be, self._dbe = _zoh_axis(
            cy, self._y, self._vy, self._be, self._dbe, u_y
        )
        p = self.params
        self._L, self._vz = _hoist_advance(
            self._L, self._vz, p.K_z * u_z, h, p.T_z, self._L_min, self.L_max
        )

    def _step_nonlinear(self, u_x: float, u_y: float, u_z: float) -> None:
        # RK4 on (alpha, alpha', beta, beta') with the servos in closed form at the
        # stage times 0, s/2, s (one loop over floats, no arrays).
        p = self.params
        n, s, (Exh, Ex, Fx), (Eyh, Ey, Fy) = self._coef
        Tx, Ty, Tz = p.T_x, p.T_y, p.T_z
        g = p.g
        dx = p.D_x / p.m
        dy = p.D_y / p.m
        L_min, L_max = self._L_min, self.L_max
        cx, cy, cz = p.K_x * u_x, p.K_y * u_y, p.K_z * u_z
        x, vx, y, vy = self._x, self._vx, self._y, self._vy
        al, dal, be, dbe = self._al, self._dal, self._be, self._dbe
        L, vz = self._L, self._vz
        hs = 0.5 * s
        s6 = s / 6.0
        hoist = _hoist_advance
        rates = _swing_rates
        for _ in range(n):
            ex, ey = vx - cx, vy - cy
            ax0, axh, ax1 = -ex / Tx, -ex * Exh / Tx, -ex * Ex / Tx
            ay0, ayh, ay1 = -ey / Ty, -ey * Eyh / Ty, -ey * Ey / Ty
            if vz == 0.0 and cz == 0.0 and L_min < L < L_max:  # hoist at rest: stays
                Lh, vzh, L1, vz1 = L, 0.0, L, 0.0
            else:
                Lh, vzh = hoist(L, vz, cz, hs, Tz, L_min, L_max)
                L1, vz1 = hoist(L, vz, cz, s, Tz, L_min, L_max)
            k1a, k1b = rates(al, dal, be, dbe, ax0, ay0, L, -vz, g, dx, dy)
            a2, da2, b2, db2 = al + hs * dal, dal + hs * k1a, be + hs * dbe, dbe + hs * k1b
            k2a, k2b = rates(a2, da2, b2, db2, axh, ayh, Lh, -vzh, g, dx, dy)
            a3, da3, b3, db3 = al + hs * da2, dal + hs * k2a, be + hs * db2, dbe + hs * k2b
            k3a, k3b = rates(a3, da3, b3, db3, axh, ayh, Lh, -vzh, g, dx, dy)
            a4, da4, b4, db4 = al + s * da3, dal + s * k3a, be + s * db3, dbe + s * k3b
            k4a, k4b = rates(a4, da4, b4, db4, ax1, ay1, L1, -vz1, g, dx, dy)
            al += s6 * (dal + 2.0 * (da2 + da3) + da4)
            be += s6 * (dbe + 2.0 * (db2 + db3) + db4)
            dal += s6 * (k1a + 2.0 * (k2a + k3a) + k4a)
            dbe += s6 * (k1b + 2.0 * (k2b + k3b) + k4b)
            x += cx * s + ex * Fx
            vx = cx + ex * Ex
            y += cy * s + ey * Fy
            vy = cy + ey * Ey
            L, vz = L1, vz1
        self._x, self._vx, self._y, self._vy = x, vx, y, vy
        self._al, self._dal, self._be, self._dbe = al, dal, be, dbe
        self._L, self._vz = L, vz
