"""Controller modes beyond the paper (issue 8): input shapers, scheduling on the rope length.

References: the Singer-Seering formulas written out here, a damped oscillator
simulated by ``scipy.signal.lsim`` (residual vibration), ``numpy.convolve``
(the shaper as an FIR), ``scipy.signal.freqz`` and ``bilinear`` (the notch),
``control.lqr`` (the gain table) and the nonlinear plant core with hoisting.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest
import scipy.signal
from crane_cosim.crane_components.controller import (
    CASE1,
    CASE2,
    AntiSwayController,
    ControllerConfig,
    GainSchedule,
    NotchFilter,
    notch_coefficients,
)
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from crane_cosim.crane_components.plant import CranePlant
from crane_cosim.crane_components.shapers import (
    PositionShaper,
    ScheduledNotch,
    ei_shaper,
    residual_vibration,
    shaper_impulses,
    zv_shaper,
    zvd_shaper,
)
from hypothesis import given, settings
from hypothesis import strategies as st

H = 1e-3
W0 = math.sqrt(P.g / P.L0)


@functools.cache
def _cached(cfg: ControllerConfig) -> AntiSwayController:
    return AntiSwayController(config=cfg)


def make(cfg: ControllerConfig) -> AntiSwayController:
    """A controller of this configuration, reset (the gain tables are built once)."""
    c = _cached(cfg)
    c.reset()
    return c


def meas(**kw: float) -> SimpleNamespace:
    base = dict(x_t=0.0, y_t=0.0, vx_t=0.0, vy_t=0.0, alpha=0.0, beta=0.0, dalpha=0.0,
                dbeta=0.0, L=P.L0, z_load=0.0)  # fmt: skip
    base.update(kw)
    return SimpleNamespace(**base)


# ------------------------------------------------------------------ impulse sequences


@pytest.mark.parametrize("zeta", [0.0, 3e-8, 0.05, 0.2])
def test_zv_zvd_amplitudes_and_times_are_singer_seering(zeta: float) -> None:
    w = 3.0
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    Td = 2 * math.pi / (w * math.sqrt(1 - zeta**2))
    zv, zvd = zv_shaper(w, zeta), zvd_shaper(w, zeta)
    np.testing.assert_allclose(zv.amplitudes, [1 / (1 + K), K / (1 + K)], rtol=1e-14)
    np.testing.assert_allclose(zv.times, [0, Td / 2], rtol=1e-14)
    d = (1 + K) ** 2
    np.testing.assert_allclose(zvd.amplitudes, [1 / d, 2 * K / d, K * K / d], rtol=1e-14)
    np.testing.assert_allclose(zvd.times, [0, Td / 2, Td], rtol=1e-14)
    for s in (zv, zvd, ei_shaper(w, zeta, 0.05)):
        assert sum(s.amplitudes) == 1.0 and min(s.amplitudes) > 0


@pytest.mark.parametrize("vtol", [0.01, 0.05, 0.1])
def test_ei_undamped_is_the_closed_form(vtol: float) -> None:
    ei = ei_shaper(W0, 0.0, vtol)
    np.testing.assert_allclose(
        ei.amplitudes, [(1 + vtol) / 4, (1 - vtol) / 2, (1 + vtol) / 4], rtol=1e-14
    )
    np.testing.assert_allclose(ei.times, [0, math.pi / W0, 2 * math.pi / W0], rtol=1e-14)


def _simulated_residual(imp, w: float, zeta: float, ratio: float) -> float:
    """Residual oscillation of a shaped unit step on w_a^2/(s^2 + 2 zeta w_a s + w_a^2),
    w_a = ratio * w, relative to the unshaped step's (ZOH simulation by scipy.signal),
    in Singer's convention: the shaped envelope at t_N over the unshaped one at 0."""
    wa = ratio * w
    wd = wa * math.sqrt(1 - zeta**2)
    Td = 2 * math.pi / (w * math.sqrt(1 - zeta**2))
    dt = Td / 2000
    n_imp = [round(t / dt) for t in imp.times]
    n = n_imp[-1] + 2000
    u = np.zeros(n)
    for a, k in zip(imp.amplitudes, n_imp, strict=True):
        u[k:] += a
    A = np.array([[0.0, 1.0], [-wa * wa, -2 * zeta * wa]])
    B = np.array([[0.0], [wa * wa]])
    dsys = scipy.signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, "zoh")
    _, _, x = scipy.signal.dlsim(dsys, u)
    e, de = x[-1, 0] - 1.0, x[-1, 1]
    env = math.hypot(e, (de + zeta * wa * e) / wd)  # envelope of the damped sinusoid
    t_end = (n - 1) * dt
    # unshaped unit step: envelope (wa / wd) exp(-zeta wa t); Singer: relative to t = 0
    return env * math.exp(zeta * wa * (t_end - imp.times[-1])) / (wa / wd)


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_residual_vibration_formula_against_simulation(kind: str, zeta: float) -> None:
    imp = shaper_impulses(kind, W0, zeta, 0.05)
    for ratio in (0.7, 0.9, 1.0, 1.1, 1.3):
        v = float(residual_vibration(imp.amplitudes, imp.times, ratio * W0, zeta))
        assert _simulated_residual(imp, W0, zeta, ratio) == pytest.approx(v, abs=2e-3)
    v_design = float(residual_vibration(imp.amplitudes, imp.times, W0, zeta))
    if kind == "ei":
        assert v_design == pytest.approx(0.05, abs=1e-12)
    else:
        assert v_design < 1e-12


@pytest.mark.parametrize("zeta", [0.0, 3e-8, 0.01])
def test_ei_stays_below_vtol_in_its_insensitivity_band(zeta: float) -> None:
    vtol = 0.05
    imp = ei_shaper(W0, zeta, vtol)
    r = np.linspace(0.5, 1.5, 20001)
    v = residual_vibration(imp.amplitudes, imp.times, r * W0, zeta)
    # band: the frequencies between the two zeros either side of the design frequency
    lo = r[:10000][np.argmin(v[:10000])]
    hi = r[10000:][np.argmin(v[10000:])]
    band = (r >= lo) & (r <= hi)
    # for zeta > 0 the hump moves slightly off the design frequency (5e-6 V at 0.01)
    assert np.max(v[band]) <= vtol * (1 + 1e-6 + 1e-3 * zeta)
    assert np.max(v[band]) >= vtol * (1 - 1e-6)  # the hump reaches V (at the design freq.)
    # analytic band where V <= vtol for zeta = 0: cos(pi r) <= (3V - 1)/(1 + V)
    c = math.acos((3 * vtol - 1) / (1 + vtol)) / math.pi
    ok = v <= vtol * (1 + 1e-9)
    inside = r[ok & (r > 0.6) & (r < 1.4)]
    assert inside.min() == pytest.approx(c, abs=2e-3 + 5 * zeta)
    assert inside.max() == pytest.approx(2 - c, abs=2e-3 + 5 * zeta)


def test_robustness_curves_zvd_flatter_than_zv_ei_widest() -> None:
    r = np.linspace(0.6, 1.4, 801)
    V = {
        k: residual_vibration((s := shaper_impulses(k, W0)).amplitudes, s.times, r * W0)
        for k in ("zv", "zvd", "ei")
    }
    assert np.all(V["zvd"] <= V["zv"] + 1e-12)  # cos^2 <= |cos|
    width = {k: np.ptp(r[v <= 0.05]) for k, v in V.items()}
    assert width["zv"] == pytest.approx(2 * 0.05 * 2 / math.pi, abs=3e-3)  # |cos(pi r/2)|
    assert width["zv"] < 0.1 < width["zvd"] < width["ei"]
    # the +-20 % rope-length error is a frequency ratio of 0.913..1.118
    band = (r >= math.sqrt(1 / 1.2)) & (r <= math.sqrt(1 / 0.8))
    assert np.max(V["ei"][band]) <= 0.05 + 1e-9
    assert np.max(V["zvd"][band]) < 0.04 < np.max(V["zv"][band])


def test_bad_shaper_arguments_named() -> None:
    for f, name in (
        (lambda: zv_shaper(-1.0), "omega"),
        (lambda: zvd_shaper(1.0, 1.0), "zeta"),
        (lambda: ei_shaper(1.0, 0.0, 1.2), "vtol"),
        (lambda: shaper_impulses("zvdd", 1.0), "shaper"),
    ):
        with pytest.raises(ParameterError, match=name):
            f()


# ------------------------------------------------------------------ the shaper as a filter


def test_position_shaper_with_integer_delays_is_the_fir_on_the_speed() -> None:
    imp = zvd_shaper(math.pi / 0.4)  # T_d = 0.8 s: delays 400 and 800 ticks
    rng = np.random.default_rng(1)
    v = rng.normal(size=3000) * 0.1
    v[2000:] = 0
    p = np.cumsum(v) * H
    sh = PositionShaper(imp, H, imp.duration)
    ps = np.array([sh.step(x) for x in p])
    vs = np.diff(np.concatenate([[0.0], ps])) / H
    fir = np.zeros(801)
    for a, t in zip(imp.amplitudes, imp.times, strict=True):
        fir[round(t / H)] += a
    np.testing.assert_allclose(vs, np.convolve(v, fir)[: len(v)], atol=1e-9)
    assert ps[-1] == p[-1]  # at rest: exactly the end position


@given(st.floats(0.5, 3.0), st.floats(0.0, 1.0))
@settings(max_examples=20, deadline=None)
def test_position_shaper_fractional_delay_is_linear_interpolation(Td: float, _f: float) -> None:
    imp = zv_shaper(2 * math.pi / Td)
    t = np.arange(4000) * H
    p = np.sin(2.1 * t) + 0.3 * t
    sh = PositionShaper(imp, H, imp.duration)
    sh.reset(p[0])
    ps = np.array([sh.step(x) for x in p])
    A0, A1 = imp.amplitudes
    k = t > imp.duration + 2 * H
    want = A0 * p[k] + A1 * np.interp(t[k] - imp.times[1], t, p)
    np.testing.assert_allclose(ps[k], want, atol=1e-12)


# ------------------------------------------------------------------ scheduled notch


@pytest.mark.parametrize("L", [0.1, 0.2, 0.33, 0.5, 0.65, 0.9])
def test_scheduled_notch_is_the_prewarped_notch_at_each_L(L: float) -> None:
    w = math.sqrt(P.g / L)
    f = ScheduledNotch(H)
    n = 40000
    x = np.zeros(n)
    x[0] = 1.0
    imp = np.array([f.step(u, w, 0.0) for u in x])  # impulse response
    z = np.exp(1j * w * H)
    G = np.sum(imp * z ** -np.arange(n))
    assert abs(G) < 1e-6  # |G(e^{j w(L) h})| ~ 0
    b, a = notch_coefficients(w, 0.0, H)  # scipy.signal.bilinear, pre-warped
    ww = np.array([0.3, 0.9, 1.1, 3.0]) * w
    _, Hz = scipy.signal.freqz(b, a, worN=ww * H)
    Hi = np.array([np.sum(imp * np.exp(-1j * q * H * np.arange(n))) for q in ww])
    np.testing.assert_allclose(Hi, Hz, atol=1e-8)
    assert np.sum(imp) == pytest.approx(1.0, abs=1e-9)  # unit DC gain


def test_scheduled_notch_state_is_continuous_when_omega_changes() -> None:
    f, g = ScheduledNotch(H), NotchFilter(W0, 0.0, H)
    u = np.sin(np.arange(3000) * 0.004)
    y1 = [f.step(x, W0) for x in u[:2000]]
    y2 = [g.step(x) for x in u[:2000]]
    np.testing.assert_allclose(y1, y2, atol=1e-10)  # same filter for a fixed omega
    before = f.step(u[2000], W0)
    q, r, _ = f.get_state()
    after = f.step(u[2001], 1.01 * W0)
    q2, r2, _ = f.get_state()
    # a 1 % change of omega moves the output by about 1 % of the swing term, no jump
    assert abs(after - before) < 0.02 * max(1.0, abs(r / W0))
    assert abs(q2 - q) < 0.01 and abs(r2 - r) < 0.05


# ------------------------------------------------------------------ LQR gain table


@pytest.mark.parametrize("weights", [CASE1, CASE2])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_gain_schedule_interpolates_control_lqr(weights, axis: str) -> None:
    gs = GainSchedule(P, axis, weights, 0.1, 0.975, 16)
    for L in np.geomspace(0.1, 0.975, 9)[1:-1] * 1.013:
        A, B = axis_state_space(P, axis, float(L))
        K, _, _ = control.lqr(A, B, np.diag(weights.Q), weights.R)
        # stated tolerance (docs/model/controller.md): 5e-5 of each gain's largest value
        assert np.all(np.abs(gs(L) - K[0]) <= 5e-5 * np.max(np.abs(gs.F), 0)), L
    np.testing.assert_allclose(gs(0.05), gs.F[0])  # clamped below the range


def test_scheduled_controller_uses_the_table_and_design_L() -> None:
    ctrl = make(ControllerConfig(schedule_L=True))
    A, B = axis_state_space(P, "y", 0.4)
    K, _, _ = control.lqr(A, B, np.diag(CASE2.Q), CASE2.R)
    np.testing.assert_allclose(ctrl.gains(0.4)[1], K[0], rtol=1e-4)
    fixed = AntiSwayController(config=ControllerConfig(design_L=0.4))
    np.testing.assert_allclose(fixed.F_y, K[0], rtol=1e-9)
    np.testing.assert_allclose(fixed.gains(0.2)[1], K[0], rtol=1e-9)
    assert fixed.omega_n == pytest.approx(math.sqrt(P.g / 0.4))


# ------------------------------------------------------------------ the reference reaches NP


def _run_reference(cfg: ControllerConfig, L_of_t, target, t_end: float = 16.0):
    """Controller alone (the trolley 'measured' on its own reference: no plant)."""
    ctrl = make(cfg)
    m = meas(x_t=0.05, y_t=0.1)
    for k in range(round(t_end / H)):
        m.L = L_of_t(k * H)
        ctrl.step(target, m)
    return ctrl


@pytest.mark.parametrize("shaper", ["zv", "zvd", "ei", "notch"])
@pytest.mark.parametrize("scheduled", [False, True])
def test_reference_reaches_the_target_with_each_shaper(shaper: str, scheduled: bool) -> None:
    cfg = ControllerConfig(mode="feedforward", shaper=shaper, schedule_L=scheduled)
    target = (0.83, 0.47, 0.0)

    def L(t: float) -> float:  # hoisting up and down while moving
        return 0.65 - 0.3 * math.sin(0.4 * t) ** 2

    ctrl = _run_reference(cfg, L, target)
    x_r, y_r, *_ = ctrl.reference
    # the notch's IIR tail decays at d omega_n ~ 2 1/s (1e-8 m left at 16 s); shapers are FIR
    tol = 1e-7 if shaper == "notch" else 1e-9
    assert abs(x_r - 0.83) < tol and abs(y_r - 0.47) < tol
    if shaper != "notch":  # the shaped position is the target, exactly
        assert ctrl._x.shaper.output == 0.83 and ctrl._y.shaper.output == 0.47


@given(st.lists(st.floats(0.15, 0.9), min_size=2, max_size=6), st.sampled_from(["zvd", "ei"]))
@settings(max_examples=8, deadline=None)
def test_scheduled_shaper_exact_for_any_rope_history(Ls: list[float], shaper: str) -> None:
    cfg = ControllerConfig(mode="feedforward", shaper=shaper, schedule_L=True)
    ctrl = _run_reference(cfg, lambda t: Ls[min(int(t / 2.0), len(Ls) - 1)], (0.4, 0.35, 0.0))
    assert ctrl._x.shaper.output == 0.4 and ctrl._y.shaper.output == 0.35


# ------------------------------------------------------------------ paper defaults unchanged


def test_paper_defaults_unchanged_and_L_ignored() -> None:
    c = ControllerConfig()
    assert (c.shaper, c.schedule_L, c.design_L, c.L_scale) == ("notch", False, None, 1.0)
    a, b = AntiSwayController(), AntiSwayController(config=ControllerConfig(design_L=P.L0))
    assert a.get_state().shape == (26,)
    ua = [a.step((0.5, 0.3, 0.1), meas(L=0.3 + 0.001 * k)) for k in range(1500)]
    ub = [b.step((0.5, 0.3, 0.1), meas(L=0.65)) for k in range(1500)]
    assert ua == ub  # the measured L is not used, design_L = L0 is the paper


def test_new_config_fields_rejected_named() -> None:
    for kw, name in (
        (dict(shaper="zvdd"), "shaper"),
        (dict(design_L=-0.1), "design_L"),
        (dict(ei_vtol=1.0), "ei_vtol"),
        (dict(L_scale=0.0), "L_scale"),
        (dict(schedule_range=(0.5, 0.2)), "schedule_range"),
        (dict(schedule_points=3), "schedule_points"),
    ):
        with pytest.raises(ParameterError, match=name):
            ControllerConfig(**kw)


def test_scheduled_needs_a_finite_L() -> None:
    ctrl = make(ControllerConfig(schedule_L=True))
    m = meas()
    del m.L
    with pytest.raises(InputError, match="L"):
        ctrl.step((0, 0, 0), m)
    with pytest.raises(InputError, match="'L'"):
        ctrl.step((0, 0, 0), meas(L=math.nan))


@pytest.mark.parametrize(
    "cfg",
    [
        ControllerConfig(shaper="zvd", schedule_L=True),
        ControllerConfig(schedule_L=True, swing_reference=True),
        ControllerConfig(shaper="ei", mode="feedforward"),
    ],
)
def test_state_roundtrip_with_new_modes(cfg: ControllerConfig) -> None:
    a = make(cfg)
    for k in range(1200):
        a.step((0.5, 0.4, 0.2), meas(L=0.65 - 1e-4 * k, alpha=0.01))
    b = AntiSwayController(config=cfg)
    b.set_state(a.get_state())
    for k in range(800):
        m = meas(L=0.5 - 1e-4 * k, x_t=0.01, beta=-0.01)
        assert a.step((0.6, 0.3, 0.2), m) == b.step((0.6, 0.3, 0.2), m)
    with pytest.raises(InputError):
        b.set_state(np.zeros(26))


# ------------------------------------------------------------------ closed loop, nonlinear plant


def _transfer(cfg: ControllerConfig) -> float:
    """(0.05, 0.1, 0) -> (1.05, 0.65, 0.32) with hoisting on CranePlant(linear=False):
    the largest swing [deg] from 2 s after the reference's motion has ended, for 4 s."""
    plant, ctrl = CranePlant(linear=False), make(cfg)
    goal = (1.05, 0.65, 0.32)
    peak, t_done = 0.0, None
    for k in range(30000):
        o = plant.outputs()
        plant.step(H, *ctrl.step(goal, o))
        if t_done is None and ctrl.profile_done and k * H > 13.0:
            t_done = k * H  # trapezoid done + the longest shaper (1.2 s) elapsed
        if t_done is not None and k * H > t_done + 2.0:
            peak = max(peak, abs(o.alpha), abs(o.beta))
            if k * H > t_done + 6.0:
                break
    return math.degrees(peak)


def test_scheduled_and_robust_modes_leave_much_less_swing_than_the_fixed_notch() -> None:
    # measured (docs/results.md, "Controller: swing control beyond the paper"):
    # paper notch 1.14 deg; scheduled notch
    # 0.03, scheduled ZVD 0.08, scheduled EI with L mis-estimated by -20 %: 0.07
    paper = _transfer(ControllerConfig(mode="feedforward"))
    assert 0.7 < paper < 1.6  # the notch tuned at 0.65 m, the rope at 0.33 m
    for cfg, ratio in (
        (ControllerConfig(mode="feedforward", schedule_L=True), 0.1),
        (ControllerConfig(mode="feedforward", shaper="zvd", schedule_L=True), 0.2),
        (ControllerConfig(mode="feedforward", shaper="ei", schedule_L=True, L_scale=0.8), 0.3),
    ):
        assert _transfer(cfg) < ratio * paper, cfg
