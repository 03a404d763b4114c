"""One horizontal axis of the anti-sway controller: trapezoid -> notch or shaper -> LQR.

The per-tick arithmetic of :class:`crane_cosim.crane_components.controller.AntiSwayController`
for X and Y (paper §4.3: the axes are independent), with its reference model
(the exact zero-order hold of eq. (12) under the feed-forward).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from .lqr import GainSchedule, _CubicTable, _sampled_loop_check, _zoh_swing_rows, lqr_gains
from .notch import NotchFilter
from .params import CraneParameters
from .reference import TrapezoidalReference
from .shapers import Impulses, PositionShaper, ScheduledNotch, shaper_impulses

if TYPE_CHECKING:
    from .controller import ControllerConfig

__all__: list[str] = []  # internal: used by the plant and the controller


_AXIS_STATE = 10  # trapezoid 4 + notch 2 + reference model 4

L_SCHEDULE_TOL = 1e-9
"""Rope-length tolerance of the scheduled designs [m].

With ``schedule_L`` the shaper's impulses, the LQR gains and the reference
model's swing rows are redesigned only once the rope length has moved by more
than this from the length of the last design (a NaN, after :meth:`_Axis.reset`,
always redesigns). The pendulum frequency ``sqrt(g/L)`` changes by the relative
``dL / (2 L)``: 1e-9 m at ``L >= L_min = 0.1 m`` is at most 5e-9, which moves
the ZVD impulses (at most ~1 s) by ~5e-9 s, a few millionths of the 1 ms tick,
and the gains and model coefficients by the same relative amount -- far below
the rope-length measurement itself. Without it the hoist servo's convergence,
which moves ``L`` by ~2e-14 m per tick for seconds, redesigned at every tick.
"""

_impulses_at = functools.lru_cache(maxsize=8)(shaper_impulses)
""":func:`shaper_impulses` memoised: X and Y with equal friction share one design per L."""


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
            # gains and model on one grid: one log and bisection per redesign
            self._same_grid = self.schedule is not None and self.schedule._table.x == (
                self._model_table.x
            )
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
        if target != traj.target:
            traj.set_target(target)
        if self.shaper is None:
            u_ref = traj.step() / self.K
        else:
            traj.step()
            ps_old = self.shaper.output
            u_ref = (self.shaper.step(traj.position) - ps_old) / (self.h * self.K)
        u_ff = self.notch.step(u_ref) if self.use_notch else u_ref
        # the coefficients are read at every tick (tests perturb them one by one)
        gains = (self.f1, self.f2, self.f3, self.f4) if self.feedback else None
        model = (self.a21, self.a22, self.a23, self.b2, self.a31, self.a32, self.a33, self.b3)
        return self._close(u_ff, p, v, th, om, umax, gains, model)

    def step_scheduled(
        self, target: float, p: float, v: float, th: float, om: float, umax: float, L: float
    ) -> float:
        """One tick with notch/shaper, gains and reference model at rope length ``L``."""
        traj = self.traj
        if target != traj.target:
            traj.set_target(target)
        if not abs(L - self._L_last) <= L_SCHEDULE_TOL:  # redesign once L moved (NaN: always)
            self._L_last = L
            w = self._w = math.sqrt(self.g / L)
            self._zeta = self.D_m / (2.0 * L * L * w)
            if self.shaper is not None:
                self.shaper.set_impulses(_impulses_at(self.kind, w, self._zeta, self.vtol))
            table = self._model_table
            assert table is not None
            if self._same_grid:
                j, d = table.locate(L)
                self._gains = self.schedule._table.at(j, d)  # type: ignore[union-attr]
                self._model = table.at(j, d)
            else:
                if self.schedule is not None:
                    self._gains = self.schedule._table(L)
                self._model = table(L)
        if self.shaper is not None:
            traj.step()
            sh = self.shaper
            ps_old = sh.output
            u_ff = (sh.step(traj.position) - ps_old) / (self.h * self.K)
        elif self.snotch is not None:  # on the position: see ScheduledNotch
            traj.step()
            zeta = self._zeta if self.notch_zeta is None else self.notch_zeta
            ps = self.snotch.step(traj.position, self._w, zeta)
            u_ff = (ps - self.ps) / (self.h * self.K)
            self.ps = ps
        else:
            u_ff = traj.step() / self.K
        gains = None if self.schedule is None else self._gains
        return self._close(u_ff, p, v, th, om, umax, gains, self._model)

    def _close(
        self,
        u_ff: float,
        p: float,
        v: float,
        th: float,
        om: float,
        umax: float,
        gains: list[float] | tuple[float, ...] | None,
        model: list[float] | tuple[float, ...],
    ) -> float:
        """Feedback (``gains`` None: none), saturation, and the reference model's next tick.

        ``model`` holds the swing rows ``(a21, a22, a23, b2, a31, a32, a33, b3)`` of
        the exact ZOH of eq. (12) under the held feed-forward ``u_ff``.
        """
        pr, vr, thr, omr = self.pr, self.vr, self.thr, self.omr
        if gains is not None:
            if self.swing_reference:
                th -= thr
                om -= omr
            f1, f2, f3, f4 = gains
            u = u_ff - (f1 * (p - pr) + f2 * (v - vr) + f3 * th + f4 * om)
        else:
            u = u_ff
        if u > umax:
            u = umax
        elif u < -umax:
            u = -umax
        a21, a22, a23, b2, a31, a32, a33, b3 = model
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
