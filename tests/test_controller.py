"""Tests of the 2-DOF anti-sway controller (paper §4) against independent references."""

from __future__ import annotations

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
    LqrWeights,
    NotchFilter,
    TrapezoidalReference,
    lqr_gains,
    notch_coefficients,
)
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.model import axis_matrices
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS as P
from hypothesis import given, settings
from hypothesis import strategies as st

H = 1e-3
RAIL = st.floats(0.0, 1.2)  # a trolley position on the x rail [m]

# Paper §4.4, as printed.
PRINTED = {
    ("x", "case1"): (3.1623, 1.1746, 13.9871, 0.5470),
    ("y", "case1"): (3.1623, 0.7775, 13.7073, 0.9018),
    ("x", "case2"): (22.3607, 3.1368, 3.9146, -1.5658),
    ("y", "case2"): (22.3607, 2.8927, 4.4057, -0.2216),
}
WEIGHTS = {"case1": CASE1, "case2": CASE2}


# ------------------------------------------------------------------ helpers

GOOD = dict(
    x_t=0.0, y_t=0.0, vx_t=0.0, vy_t=0.0, alpha=0.0, beta=0.0, dalpha=0.0, dbeta=0.0,
    L=0.65, z_load=0.0,
)  # fmt: skip


def plant_matrices(axis: str, h: float = H, L: float = P.L0) -> tuple[np.ndarray, np.ndarray]:
    """ZOH of eq. (12) by scipy.signal (independent of the controller's expm)."""
    K, T, D = P.axis(axis)
    g, m = P.g, P.m
    # Written out again here from the paper's eq. (12) (K_d in both rows of B).
    A = np.array(
        [
            [0, 1, 0, 0],
            [0, -1 / T, 0, 0],
            [0, 0, 0, 1],
            [0, -1 / (T * L), -g / L, -D / (m * L * L)],
        ],
        dtype=float,
    )
    B = np.array([[0], [K / T], [0], [K / (T * L)]], dtype=float)
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), h, "zoh")
    return Ad, Bd[:, 0]


def simulate(
    ctrl: AntiSwayController,
    target: tuple[float, float, float],
    t_end: float,
    x0: np.ndarray | None = None,
    y0: np.ndarray | None = None,
    L: float = P.L0,
) -> dict[str, np.ndarray]:
    """Linear design-model plant (X, Y; rope length L) + first-order hoist, closed loop."""
    Axd, Bxd = plant_matrices("x", L=L)
    Ayd, Byd = plant_matrices("y", L=L)
    sx = np.array([0.05, 0, 0, 0], dtype=float) if x0 is None else np.array(x0, dtype=float)
    sy = np.array([0.10, 0, 0, 0], dtype=float) if y0 is None else np.array(y0, dtype=float)
    # Hoist: z' = w, w' = (K_z u - w)/T_z, ZOH by hand (exact).
    e = math.exp(-H / P.T_z)
    z, w = 0.0, 0.0
    n = round(t_end / H)
    out = {k: np.empty(n) for k in ("x", "y", "z", "alpha", "beta", "ux", "uy", "uz")}
    meas = SimpleNamespace(L=P.L0)
    tgt = np.array(target, dtype=float)
    for k in range(n):
        meas.x_t, meas.vx_t, meas.alpha, meas.dalpha = (float(v) for v in sx)
        meas.y_t, meas.vy_t, meas.beta, meas.dbeta = (float(v) for v in sy)
        meas.z_load = z
        ux, uy, uz = ctrl.step(tgt, meas)
        sx = Axd @ sx + Bxd * ux
        sy = Ayd @ sy + Byd * uy
        z, w = (
            z + P.T_z * (1 - e) * w + P.K_z * uz * (H - P.T_z * (1 - e)),
            e * w + (1 - e) * P.K_z * uz,
        )
        for key, val in (
            ("x", sx[0]),
            ("y", sy[0]),
            ("z", z),
            ("alpha", sx[2]),
            ("beta", sy[2]),
            ("ux", ux),
            ("uy", uy),
            ("uz", uz),
        ):
            out[key][k] = val
    return out


def residual_amplitude(theta: np.ndarray, t0: float) -> float:
    """Max |theta| over the tail starting at t0 [s]."""
    return float(np.max(np.abs(theta[round(t0 / H) :])))


# ------------------------------------------------------------------ LQR gains


@pytest.mark.parametrize(("axis", "case"), sorted(PRINTED))
def test_printed_gains_reproduced(axis: str, case: str) -> None:
    w = WEIGHTS[case]
    F = np.round(lqr_gains(P, axis, w.Q, w.R), 4)
    printed = np.array(PRINTED[(axis, case)])
    if (axis, case) == ("x", "case2"):
        # The misprint: the 4th gain is printed as -1.5658, lqr gives -0.5658.
        assert F[3] - printed[3] == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_array_equal(F[:3], printed[:3])
    else:
        np.testing.assert_array_equal(F, printed)


def test_gains_follow_the_parameters() -> None:
    """Not hard-coded: a different rope length gives control.lqr's gain for it."""
    params = P.replace(L0=0.4, L_min=0.05)
    ctrl = AntiSwayController(params, ControllerConfig(weights=CASE1))
    K, T, D = params.axis("x")
    A, B = axis_matrices(K, T, 0.4, params.g, D, params.m)
    ref, _, _ = control.lqr(A, B, np.diag(CASE1.Q), CASE1.R)
    np.testing.assert_allclose(ctrl.F_x, np.ravel(ref), rtol=1e-10)
    assert abs(ctrl.F_x[2] - lqr_gains(P, "x", CASE1.Q, 1.0)[2]) > 0.1


@settings(max_examples=40, deadline=None)
@given(
    q=st.tuples(*[st.floats(1e-3, 1e3)] * 4),
    r=st.floats(1e-2, 1e2),
    L=st.floats(0.1, 1.0),
    axis=st.sampled_from("xy"),
)
def test_gains_are_control_lqr_bit_for_bit(q: tuple, r: float, L: float, axis: str) -> None:
    """lqr_gains solves the Riccati equation with scipy itself: control.lqr's result exactly."""
    K, T, D = P.axis(axis)
    A, B = axis_matrices(K, T, L, P.g, D, P.m)
    ref, _, _ = control.lqr(A, B, np.diag(q), np.array([[r]]))
    np.testing.assert_array_equal(lqr_gains(P, axis, q, r, L), np.ravel(ref))


@pytest.mark.parametrize("weights", [CASE1, CASE2])
@pytest.mark.parametrize("axis", ["x", "y"])
def test_closed_loop_stable(weights: LqrWeights, axis: str) -> None:
    ctrl = AntiSwayController(config=ControllerConfig(weights=weights))
    F = ctrl.F_x if axis == "x" else ctrl.F_y
    K, T, D = P.axis(axis)
    A, B = axis_matrices(K, T, P.L0, P.g, D, P.m)
    eig = np.linalg.eigvals(A - B @ F.reshape(1, 4))
    assert np.max(eig.real) < -0.2
    Ad, Bd = plant_matrices(axis)
    assert np.max(np.abs(np.linalg.eigvals(Ad - np.outer(Bd, F)))) < 1.0


def test_every_config_field_documented() -> None:
    from dataclasses import fields

    doc = ControllerConfig.__doc__ or ""
    missing = [f.name for f in fields(ControllerConfig) if f.name not in doc]
    assert missing == []


def test_default_config_is_case2_2dof() -> None:
    cfg = ControllerConfig()
    assert cfg.weights == CASE2 and cfg.mode == "2dof"
    np.testing.assert_allclose(
        AntiSwayController().F_y, lqr_gains(P, "y", (500, 0.01, 20, 0.01), 1.0)
    )


# ------------------------------------------------------------------ notch filter


def test_notch_zero_and_dc_gain() -> None:
    wn = math.sqrt(P.g / P.L0)
    b, a = notch_coefficients(wn, 0.0, H)
    _, resp = scipy.signal.freqz(b, a, worN=[wn * H])
    assert abs(resp[0]) < 1e-9
    assert abs(np.sum(b) / np.sum(a) - 1.0) < 1e-12
    # Away from the notch: |H| near 1 at very low and high frequency.
    _, r2 = scipy.signal.freqz(b, a, worN=[0.01 * wn * H, 50 * wn * H])
    assert np.all(np.abs(np.abs(r2) - 1.0) < 0.01)


def test_notch_is_prewarped_tustin() -> None:
    """H(e^{jW h}) = G(j c tan(W h/2)), c = wn / tan(wn h/2); coefficients by hand."""
    wn, zeta, h = 3.9, 0.02, 0.01
    b, a = notch_coefficients(wn, zeta, h)
    c = wn / math.tan(wn * h / 2)
    # s = c (1 - q)/(1 + q), q = z^-1: multiply through by (1 + q)^2.
    num = np.array([c * c + 2 * zeta * wn * c + wn * wn, 2 * wn * wn - 2 * c * c,
                    c * c - 2 * zeta * wn * c + wn * wn])  # fmt: skip
    den = np.array([c * c + wn * c + wn * wn, 2 * wn * wn - 2 * c * c, c * c - wn * c + wn * wn])
    np.testing.assert_allclose(b, num / den[0], rtol=1e-12)
    np.testing.assert_allclose(a, den / den[0], rtol=1e-12)
    W = np.array([0.3, 1.0, 3.9, 10.0, 100.0])
    _, resp = scipy.signal.freqz(b, a, worN=W * h)

    def G(s: np.ndarray) -> np.ndarray:
        return (s**2 + 2 * zeta * wn * s + wn**2) / (s**2 + wn * s + wn**2)

    np.testing.assert_allclose(resp, G(1j * c * np.tan(W * h / 2)), rtol=1e-10, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    wn=st.floats(0.2, 30.0),
    zeta=st.floats(0.0, 0.99),
    frac=st.floats(1e-4, 0.999),
    damping=st.floats(0.01, 3.0),
)
def test_notch_is_scipy_bilinear_bit_for_bit(wn: float, zeta: float, frac: float, damping: float):
    """Computed without scipy.signal, the coefficients are scipy.signal.bilinear's exactly."""
    h = frac * math.pi / wn
    b, a = notch_coefficients(wn, zeta, h, damping)
    c = wn / math.tan(0.5 * wn * h)
    num = [1.0, 2.0 * zeta * wn, wn**2]
    den = [1.0, 2.0 * damping * wn, wn**2]
    B, A = scipy.signal.bilinear(num, den, fs=0.5 * c)
    np.testing.assert_array_equal(b, B / A[0])
    np.testing.assert_array_equal(a, A / A[0])


def test_notch_filter_matches_lfilter_and_state_copies() -> None:
    rng = np.random.default_rng(1)
    u = rng.normal(size=2000)
    f = NotchFilter(3.88, 0.0, H)
    y = np.array([f.step(float(v)) for v in u])
    np.testing.assert_allclose(y, scipy.signal.lfilter(f.b, f.a, u), rtol=1e-11, atol=1e-12)
    f.reset()
    for v in u[:500]:
        f.step(float(v))
    s = f.get_state()
    y1 = [f.step(float(v)) for v in u[500:700]]
    f.set_state(s)
    y2 = [f.step(float(v)) for v in u[500:700]]
    assert y1 == y2
    f.reset(2.0)  # steady state of a constant input
    assert all(abs(f.step(2.0) - 2.0) < 1e-12 for _ in range(50))


def test_default_notch_zeta_from_swing_friction() -> None:
    ctrl = AntiSwayController()
    wn = math.sqrt(9.8 / 0.65)
    assert ctrl.omega_n == pytest.approx(wn, rel=1e-12)
    assert ctrl._x.notch.zeta == pytest.approx(1e-7 / (2 * 1.0 * 0.65**2 * wn), rel=1e-12)


# ------------------------------------------------------------ trapezoidal reference


def run_reference(ref: TrapezoidalReference, n: int) -> tuple[np.ndarray, np.ndarray]:
    v = np.empty(n)
    p = np.empty(n)
    for k in range(n):
        v[k] = ref.step()
        p[k] = ref.position
    return p, v


def check_limits(v: np.ndarray, v_max: float, a_max: float, h: float, v_before: float) -> None:
    # Float rounding of (P(t+h) - P(t)) / h with |P| ~ 1 m: ~ 4 eps / h ~ 1e-12 m/s.
    tol = 1e-11
    assert np.max(np.abs(v)) <= v_max + tol
    dv = np.diff(np.concatenate([[v_before], v]))
    assert np.max(np.abs(dv)) <= a_max * h + tol


@pytest.mark.parametrize(("p0", "target"), [(0.05, 1.05), (0.65, 0.1), (0.0, 0.01), (0.3, 0.3)])
def test_trapezoid_from_rest(p0: float, target: float) -> None:
    V, A = 0.1, 0.2
    ref = TrapezoidalReference(V, A, H, p0)
    ref.set_target(target)
    d = abs(target - p0)
    T = d / V + V / A if d >= V * V / A else 2 * math.sqrt(d / A)  # analytic duration
    p, v = run_reference(ref, round(T / H) + 50)
    check_limits(v, V, A, H, 0.0)
    assert p[-1] == target  # exactly
    assert ref.done and ref.velocity == 0.0
    n_move = int(np.count_nonzero(v))
    assert abs(n_move * H - T) <= 1.5 * H
    # Monotone, no overshoot, and the held commands integrate to the positions.
    s = np.sign(target - p0)
    assert np.all(s * np.diff(np.concatenate([[p0], p])) >= 0)
    assert np.all(s * (p - target) <= 0)
    np.testing.assert_allclose(p0 + H * np.cumsum(v), p, atol=1e-12)


def test_trapezoid_reverses_when_target_is_behind() -> None:
    V, A = 0.1, 0.2
    ref = TrapezoidalReference(V, A, H, 0.0)
    ref.set_target(1.0)
    _, v1 = run_reference(ref, 2000)  # cruising at V by now
    assert ref.velocity == pytest.approx(V)
    here = ref.position
    ref.set_target(here + 0.005)  # closer than the stopping distance V²/2A = 25 mm
    p, v = run_reference(ref, 4000)
    check_limits(v, V, A, H, v1[-1])
    assert np.max(p) == pytest.approx(here + V * V / (2 * A), abs=1e-6)  # brakes through
    assert p[-1] == here + 0.005


@settings(max_examples=40, deadline=None)
@given(p0=RAIL, t1=RAIL, t2=RAIL, switch=st.integers(0, 6000))
def test_trapezoid_new_target_while_moving(p0: float, t1: float, t2: float, switch: int) -> None:
    V, A, h = 0.1, 0.2, 2e-3
    ref = TrapezoidalReference(V, A, h, p0)
    ref.set_target(t1)
    n1 = min(switch, 3000)
    _, va = run_reference(ref, n1)
    p_sw, v_sw = ref.position, ref.velocity
    ref.set_target(t2)
    p, vb = run_reference(ref, 10000)
    check_limits(np.concatenate([va, vb]), V, A, h, 0.0)
    assert p[-1] == t2
    # If stopping in front of t2 is possible, the reference never passes t2.
    d, ds = t2 - p_sw, v_sw * abs(v_sw) / (2 * A)
    if d != 0 and np.sign(d - ds) == np.sign(d):
        assert np.all(np.sign(d) * (p - t2) <= 0)


def test_trapezoid_state_roundtrip() -> None:
    ref = TrapezoidalReference(0.1, 0.2, H, 0.2)
    ref.set_target(0.9)
    run_reference(ref, 1234)
    s = ref.get_state()
    a = run_reference(ref, 3000)
    ref2 = TrapezoidalReference(0.1, 0.2, H)
    ref2.set_state(s)
    b = run_reference(ref2, 3000)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


# ------------------------------------------------- closed loop, independent plant


def test_2dof_damps_initial_swing_feedforward_cannot() -> None:
    a0 = math.radians(3.0)
    start = (0.4, 0.3, 0.0)
    res = {}
    for mode in ("feedforward", "2dof"):
        ctrl = AntiSwayController(config=ControllerConfig(mode=mode))
        res[mode] = simulate(
            ctrl, start, 12.0, x0=np.array([0.4, 0, a0, 0]), y0=np.array([0.3, 0, a0, 0])
        )
    ff, fb = res["feedforward"], res["2dof"]
    for key in ("alpha", "beta"):
        # CASE2's slowest swing pole (Y) is -0.31 1/s: 3 deg -> about 0.14 deg at 10 s.
        amp_ff = residual_amplitude(ff[key], 10.0)
        amp_fb = residual_amplitude(fb[key], 10.0)
        assert amp_ff > 0.95 * a0  # undamped pendulum: feed-forward cannot act on it
        assert amp_fb < 0.1 * a0
    # ... and the trolley comes back to where it started.
    assert abs(fb["x"][-1] - 0.4) < 2e-3 and abs(fb["y"][-1] - 0.3) < 2e-3


@pytest.mark.parametrize("axis", ["x", "y"])
def test_feedforward_transport_residual_swing_small_with_notch(axis: str) -> None:
    start = (0.05, 0.10, 0.0)
    target = (0.55, 0.10, 0.0) if axis == "x" else (0.05, 0.60, 0.0)
    key = "alpha" if axis == "x" else "beta"
    amp = {}
    for notch in (True, False):
        ctrl = AntiSwayController(config=ControllerConfig(mode="feedforward", notch=notch))
        out = simulate(ctrl, target, 12.0, x0=[start[0], 0, 0, 0], y0=[start[1], 0, 0, 0])
        assert ctrl.profile_done
        # The trapezoid ends at 5.5 s; the notch's own poles decay at 1.9 1/s.
        amp[notch] = residual_amplitude(out[key], 10.0)
        final = out[axis][-1]
        assert final == pytest.approx(target[0 if axis == "x" else 1], abs=1e-6)
    assert amp[True] < math.radians(0.01)
    assert amp[False] > math.radians(0.3)
    assert amp[False] > 100 * amp[True]


def test_2dof_damps_swing_left_by_a_mistuned_notch() -> None:
    """Paper §5: rope 0.45 m in the plant, notch and LQR designed for 0.65 m."""
    tail = {}
    for mode in ("feedforward", "2dof"):
        ctrl = AntiSwayController(config=ControllerConfig(mode=mode))
        out = simulate(ctrl, (0.55, 0.60, 0.0), 12.0, L=0.45)
        tail[mode] = max(residual_amplitude(out[k], 9.0) for k in ("alpha", "beta"))
    assert tail["feedforward"] > math.radians(0.5)  # the mistuned notch leaves ~1 deg
    assert tail["2dof"] < 0.3 * tail["feedforward"]


def test_2dof_transport_reaches_target() -> None:
    target = (0.55, 0.45, 0.2)
    ctrl = AntiSwayController()
    out = simulate(ctrl, target, 14.0)
    assert abs(out["x"][-1] - 0.55) < 1e-3
    assert abs(out["y"][-1] - 0.45) < 1e-3
    assert abs(out["z"][-1] - 0.2) < 1e-4
    assert residual_amplitude(out["alpha"], 12.0) < math.radians(0.05)
    assert residual_amplitude(out["beta"], 12.0) < math.radians(0.05)
    assert np.max(np.abs(out["ux"])) <= 10.0 and np.max(np.abs(out["uz"])) <= 10.0


def test_model_following_feedback_vanishes_on_the_design_model() -> None:
    """With swing_reference=True the reference model equals the (linear) plant:
    the 2-DOF output is the feed-forward output, to rounding."""
    target = (0.45, 0.5, 0.1)
    a = simulate(AntiSwayController(config=ControllerConfig(swing_reference=True)), target, 3.0)
    b = simulate(AntiSwayController(config=ControllerConfig(mode="feedforward")), target, 3.0)
    np.testing.assert_allclose(a["ux"], b["ux"], atol=1e-9)
    np.testing.assert_allclose(a["uy"], b["uy"], atol=1e-9)


def test_reference_ends_at_target_and_z_servo_gain() -> None:
    ctrl = AntiSwayController()
    assert ctrl.z_gain == pytest.approx(1 / (4 * P.K_z * P.T_z))
    meas = SimpleNamespace(**{**GOOD, "x_t": 0.05, "y_t": 0.1})
    for _ in range(16000):  # the notch's poles decay at 0.5 omega_n = 1.9 1/s
        ctrl.step((0.3, 0.2, 0.1), meas)
    x_r, y_r, z_r, vx_r, vy_r = ctrl.reference
    assert z_r == 0.1
    assert x_r == pytest.approx(0.3, abs=1e-9) and y_r == pytest.approx(0.2, abs=1e-9)
    assert abs(vx_r) < 1e-9 and abs(vy_r) < 1e-9


def test_output_saturation() -> None:
    ctrl = AntiSwayController(config=ControllerConfig(u_max=2.0))
    meas = SimpleNamespace(
        x_t=0.0, y_t=0.0, vx_t=0.0, vy_t=0.0, alpha=0.0, beta=0.0, dalpha=0.0, dbeta=0.0,
        L=0.65, z_load=0.0,
    )  # fmt: skip
    ctrl.step((0.0, 0.0, 0.0), meas)
    meas.x_t, meas.y_t, meas.z_load = 1.0, -1.0, 0.3  # far off the reference
    u = ctrl.step((0.0, 0.0, 0.0), meas)
    assert u == (-2.0, 2.0, -2.0)


def test_state_roundtrip_reproduces_outputs() -> None:
    ctrl = AntiSwayController()
    simulate(ctrl, (0.5, 0.5, 0.2), 1.5)
    s = ctrl.get_state()
    a = simulate(ctrl, (0.7, 0.3, 0.1), 1.0, x0=[0.2, 0.05, 0.01, 0], y0=[0.3, 0.05, 0, 0])
    other = AntiSwayController()
    other.set_state(s)
    np.testing.assert_array_equal(other.get_state(), s)
    b = simulate(other, (0.7, 0.3, 0.1), 1.0, x0=[0.2, 0.05, 0.01, 0], y0=[0.3, 0.05, 0, 0])
    for key in ("ux", "uy", "uz"):
        np.testing.assert_array_equal(a[key], b[key])


# ------------------------------------------------------------------ bad arguments


@pytest.mark.parametrize("name", ["x_t", "vy_t", "alpha", "dbeta", "z_load"])
def test_nan_measurement_named(name: str) -> None:
    ctrl = AntiSwayController()
    meas = SimpleNamespace(**{**GOOD, name: float("nan")})
    with pytest.raises(InputError) as exc:
        ctrl.step((0.1, 0.1, 0.0), meas)
    assert exc.value.name == name


def test_bad_target_named() -> None:
    ctrl = AntiSwayController()
    with pytest.raises(InputError) as exc:
        ctrl.step((0.1, float("inf"), 0.0), SimpleNamespace(**GOOD))
    assert exc.value.name == "target[1]"
    with pytest.raises(InputError) as exc:
        ctrl.step((0.1, 0.2), SimpleNamespace(**GOOD))
    assert exc.value.name == "target"


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: AntiSwayController(h=0.0), "h"),
        (lambda: AntiSwayController(h=-1e-3), "h"),
        (lambda: AntiSwayController(h=0.9), "h"),  # beyond pi/omega_n
        (lambda: AntiSwayController(h=0.5), "h"),  # sampled loop unstable
        (lambda: LqrWeights(Q=(1, 1, 1, 1), R=0.0), "R"),
        (lambda: LqrWeights(Q=(1, 1, -1, 1), R=1.0), "Q[2]"),
        (lambda: LqrWeights(Q=(1, 1, 1), R=1.0), "Q"),
        (lambda: lqr_gains(P, "x", (0, 0, 0, 0), 1.0), "Q"),
        (lambda: lqr_gains(P, "x", (0, 0, 1, 0), 1.0), "Q"),
        (lambda: lqr_gains(P, "x", (1, 0, 1, 0), -1.0), "R"),
        (lambda: lqr_gains(P, "z", (1, 0, 1, 0), 1.0), "axis"),
        (lambda: ControllerConfig(mode="pid"), "mode"),
        (lambda: ControllerConfig(u_max=0.0), "u_max"),
        (lambda: ControllerConfig(a_max_y=float("nan")), "a_max_y"),
        (lambda: ControllerConfig(notch_zeta=-0.1), "notch_zeta"),
        (lambda: NotchFilter(3.9, 0.0, 0.0), "h"),
        (lambda: TrapezoidalReference(0.0, 0.2, H), "v_max"),
    ],
)
def test_bad_parameters_named(make, name: str) -> None:
    with pytest.raises(ParameterError) as exc:
        make()
    assert exc.value.name == name


def test_unsolvable_weights_rejected_by_controller() -> None:
    with pytest.raises(ParameterError) as exc:
        AntiSwayController(config=ControllerConfig(weights=LqrWeights(Q=(0, 1, 1, 1))))
    assert exc.value.name == "Q"


def test_bad_state_rejected() -> None:
    with pytest.raises(InputError) as exc:
        AntiSwayController().set_state(np.zeros(3))
    assert exc.value.name == "state"
