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

import math
from dataclasses import dataclass

import numpy as np

from ._checks import finite, finite_input, nonnegative, positive
from .axis_control import _Axis
from .errors import InputError, ParameterError
from .lqr import CASE1, CASE2, GainSchedule, LqrWeights, lqr_gains
from .notch import NotchFilter, notch_coefficients
from .params import DEFAULT_PARAMETERS, CraneParameters
from .reference import TrapezoidalReference, _clamp_target, keep_in_box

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


_MEAS = ("x_t", "y_t", "vx_t", "vy_t", "alpha", "beta", "dalpha", "dbeta", "z_load")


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
        self._open()
        self.reset()

    def _open(self) -> None:
        """Set up where the state lives before the first :meth:`reset` (here: the design).

        :class:`~crane_components.ccore.NativeAntiSwayController` copies the design
        into its C buffer here.
        """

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
        u_z = self._step_hoist(tz, z)
        self._ticks += 1
        return u_x, u_y, u_z

    def _step_hoist(self, tz: float, z: float) -> float:
        """Hoist voltage of one period; with ``hoist_lag_ff`` the lag is inverted."""
        zt = self._z
        if tz != zt.target:
            zt.set_target(tz)
        zr = zt.position
        v0 = zt.velocity if self._lag_ff else 0.0
        u_z = zt.step() * self._kz_inv + self.z_gain * (zr - z)
        if self._lag_ff:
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
