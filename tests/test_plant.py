"""Tests of the crane plant core against independent references.

References used: scipy.signal.lsim with zero-order-hold input and
python-control's forced_response (linear model), scipy.integrate.solve_ivp of the
design ODE and of a Cartesian constrained-particle model written here from
Newton's law (nonlinear model), analytic invariants (pendulum energy, sqrt(g/L),
the adiabatic invariant of a slowly hoisted pendulum) and closed-form servos.
"""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.crane_components.plant import STATE_NAMES, CranePlant, PlantOutputs
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

P = DEFAULT_PARAMETERS
G = P.g
PLANT_FILE = Path(__file__).resolve().parents[1] / "crane_components" / "plant.py"


def run(plant: CranePlant, h: float, inputs: np.ndarray) -> np.ndarray:
    """Step ``plant`` once per input row; return the outputs after each step as rows."""
    rows = []
    for u in inputs:
        plant.step(h, float(u[0]), float(u[1]), float(u[2]))
        o = plant.outputs()
        rows.append([getattr(o, f) for f in PlantOutputs.__dataclass_fields__])
    return np.array(rows)


COL = {f: i for i, f in enumerate(PlantOutputs.__dataclass_fields__)}


def piecewise_inputs(rng: np.random.Generator, n: int, hold: int) -> np.ndarray:
    """Random piecewise-constant voltages (held for ``hold`` steps), shape (n, 3)."""
    levels = rng.uniform(-2.0, 2.0, size=(n // hold + 1, 3))
    return np.repeat(levels, hold, axis=0)[:n]


# --------------------------------------------------------------------------- linear model


@pytest.mark.parametrize(
    ("params", "h"),
    [
        (DEFAULT_PARAMETERS, 0.01),
        (DEFAULT_PARAMETERS.replace(K_x=0.5, T_x=0.03, D_x=0.02, L0=0.4, m=2.0), 0.037),
    ],
)
def test_linear_matches_lsim_zoh(params: CraneParameters, h: float) -> None:
    rng = np.random.default_rng(1)
    n = 300
    U = piecewise_inputs(rng, n, 17)
    U[:, 2] = 0.0  # keep the hoist still here
    out = run(CranePlant(params, linear=True), h, U)
    t = h * np.arange(n + 1)
    for axis, k, cols in (
        ("x", 0, ("x_t", "vx_t", "alpha", "dalpha")),
        ("y", 1, ("y_t", "vy_t", "beta", "dbeta")),
    ):
        A, B = axis_state_space(params, axis)
        x0 = [params.x0 if axis == "x" else params.y0, 0.0, 0.0, 0.0]
        u = np.append(U[:, k], U[-1, k])
        _, _, xs = scipy.signal.lsim((A, B, np.eye(4), np.zeros((4, 1))), u, t, X0=x0, interp=False)
        got = out[:, [COL[c] for c in cols]]
        np.testing.assert_allclose(got, xs[1:], rtol=0, atol=1e-6)


def test_linear_matches_solve_ivp_of_design_model() -> None:
    """An expm-free reference: integrate eq. (12) interval by interval."""
    rng = np.random.default_rng(2)
    h, n = 0.05, 60
    U = piecewise_inputs(rng, n, 3)
    U[:, 2] = 0.0
    out = run(CranePlant(P, linear=True), h, U)
    A, B = axis_state_space(P, "x")
    x = np.array([P.x0, 0.0, 0.0, 0.0])
    ref = []
    for u in U[:, 0]:
        sol = solve_ivp(
            lambda _t, s, u=u: A @ s + B[:, 0] * u,
            (0, h),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        )
        x = sol.y[:, -1]
        ref.append(x)
    got = out[:, [COL["x_t"], COL["vx_t"], COL["alpha"], COL["dalpha"]]]
    np.testing.assert_allclose(got, np.array(ref), rtol=0, atol=1e-9)


def test_linear_step_response_matches_python_control() -> None:
    h, n = 1e-3, 3000
    U = np.tile([1.0, -0.5, 0.0], (n, 1))
    out = run(CranePlant(P, linear=True), h, U)
    t = h * np.arange(n + 1)
    for axis, u, cols in (("x", 1.0, ("x_t", "alpha")), ("y", -0.5, ("y_t", "beta"))):
        A, B = axis_state_space(P, axis)
        C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
        sys_ = control.ss(A, B, C, np.zeros((2, 1)))
        x0 = [P.x0 if axis == "x" else P.y0, 0, 0, 0]
        resp = control.forced_response(sys_, T=t, U=u * np.ones_like(t), X0=x0)
        # the trolley first moves at +v, the load trails: alpha > 0 for +u
        np.testing.assert_allclose(out[:, COL[cols[0]]], resp.outputs[0][1:], atol=1e-6)
        np.testing.assert_allclose(out[:, COL[cols[1]]], resp.outputs[1][1:], atol=1e-6)
    assert out[100, COL["alpha"]] > 0.0  # trailing convention
    assert out[100, COL["x_load"]] < out[100, COL["x_t"]]


def test_linear_swing_keeps_L0_while_hoist_moves_the_load() -> None:
    plant = CranePlant(P, linear=True)
    h = 1e-3
    # hoist up: closed form L(t) = L0 - c (t - T_z (1 - exp(-t/T_z)))
    u_z = 1.0
    c = P.K_z * u_z
    for _ in range(2000):
        plant.step(h, 0.0, 0.0, u_z)
    t = plant.time
    L_ref = P.L0 - c * (t - P.T_z * (1 - math.exp(-t / P.T_z)))
    o = plant.outputs()
    assert o.L == pytest.approx(L_ref, abs=1e-12)
    assert o.z_load == pytest.approx(P.L0 - L_ref + P.z0, abs=1e-12)
    # stop the hoist, swing freely: the frequency is still sqrt(g / L0)
    for _ in range(1000):
        plant.step(h, 0.0, 0.0, 0.0)
    s = plant.get_state()
    s[STATE_NAMES.index("alpha")] = 0.02
    plant.set_state(s)
    w = swing_frequency(plant, 10.0)
    assert plant.outputs().L < 0.5
    assert w == pytest.approx(math.sqrt(G / P.L0), rel=1e-3)


# --------------------------------------------------------------------------- nonlinear model


def test_nonlinear_agrees_with_linear_for_small_angles() -> None:
    h, n = 1e-3, 6000
    U = np.zeros((n, 3))
    U[:400, 0] = 0.05
    U[200:700, 1] = -0.08
    lin = run(CranePlant(P, linear=True), h, U)
    nl = run(CranePlant(P, linear=False), h, U)
    for col in ("x_t", "y_t", "vx_t", "alpha", "dalpha", "beta", "dbeta", "x_load", "z_load"):
        scale = max(np.max(np.abs(lin[:, COL[col]] - lin[0, COL[col]])), 1e-3)
        err = np.max(np.abs(nl[:, COL[col]] - lin[:, COL[col]]))
        assert err / scale < 1e-3, col
    assert np.max(np.abs(lin[:, COL["alpha"]])) > 1e-3  # the pulse did swing the load


def _n(al: float, be: float) -> np.ndarray:
    return np.array([-math.sin(al) * math.cos(be), -math.sin(be), -math.cos(al) * math.cos(be)])


def _cartesian_reference(
    params: CraneParameters, al: float, be: float, dal: float, dbe: float, segments: list
) -> list[np.ndarray]:
    """Point mass on a rope of length L(t) from a moving trolley, from Newton's law.

    State [x, vx, y, vy, L, vz, d(3), d'(3)] with d = load - suspension point; the
    rope tension keeps |d| = L: d'' = -g e_z - (T/m) d / L - s'',
    T/m = (|d'|² - L L'' - L'² - g d_z - d·s'') / L.
    """
    p = params
    L = p.L0
    ea = np.array([-math.cos(al) * math.cos(be), 0.0, math.sin(al) * math.cos(be)])
    eb = np.array([math.sin(al) * math.sin(be), -math.cos(be), math.cos(al) * math.sin(be)])
    s = np.concatenate([[p.x0, 0.0, p.y0, 0.0, L, 0.0], L * _n(al, be), L * (ea * dal + eb * dbe)])
    samples = []
    for (ux, uy, uz), duration, times in segments:

        def f(_t: float, z: np.ndarray, ux=ux, uy=uy, uz=uz) -> np.ndarray:
            ax = (p.K_x * ux - z[1]) / p.T_x
            ay = (p.K_y * uy - z[3]) / p.T_y
            az = (p.K_z * uz - z[5]) / p.T_z  # hoist acceleration (up)
            L, Ld, Ldd = z[4], -z[5], -az
            d, dd = z[6:9], z[9:12]
            sdd = np.array([ax, ay, 0.0])
            tm = (dd @ dd - L * Ldd - Ld * Ld - p.g * d[2] - d @ sdd) / L
            ddd = -p.g * np.array([0, 0, 1.0]) - tm * d / L - sdd
            return np.concatenate([[z[1], ax, z[3], ay, -z[5], az], dd, ddd])

        sol = solve_ivp(f, (0, duration), s, method="DOP853", rtol=1e-12, atol=1e-13, t_eval=times)
        samples.extend(sol.y.T)
        s = sol.y[:, -1]  # times[-1] == duration
    return samples


def test_nonlinear_matches_cartesian_newton_model_at_large_angles() -> None:
    """Full trig, moving trolley and hoisting, against an independent formulation."""
    params = P.replace(D_x=0.0, D_y=0.0)
    al, be, dal, dbe = 0.5, -0.35, 0.6, 0.3
    h = 2e-3  # two RK4 sub-steps of 1 ms per step
    segs = [((2.0, -1.5, 1.0), 1.5, 750), ((-1.0, 1.2, -0.6), 1.5, 750)]
    ref_segments = [(u, T, np.linspace(T / n, T, n)) for u, T, n in segs]
    ref = _cartesian_reference(params, al, be, dal, dbe, ref_segments)
    plant = CranePlant(params, linear=False)
    plant.reset(alpha=al, beta=be, dalpha=dal, dbeta=dbe)
    got = []
    for u, _T, n in segs:
        for _ in range(n):
            plant.step(h, *u)
            got.append(plant.outputs())
    H = params.suspension_height
    err_pos = err_vel = 0.0
    for o, z in zip(got, ref, strict=True):
        load_ref = np.array([z[0], z[2], H - 0.5 * params.load_height]) + z[6:9]
        load = np.array([o.x_load, o.y_load, o.z_load])
        err_pos = max(err_pos, np.max(np.abs(load - load_ref)))
        # rope velocity from the plant's angles and rates
        a, b = o.alpha, o.beta
        ea = np.array([-math.cos(a) * math.cos(b), 0.0, math.sin(a) * math.cos(b)])
        eb = np.array([math.sin(a) * math.sin(b), -math.cos(b), math.cos(a) * math.sin(b)])
        Ld = -z[5]
        dd = Ld * _n(a, b) + o.L * (ea * o.dalpha + eb * o.dbeta)
        err_vel = max(err_vel, np.max(np.abs(dd - z[9:12])))
        assert o.L == pytest.approx(z[4], abs=1e-12)
    assert err_pos < 1e-7
    assert err_vel < 1e-6
    assert max(abs(o.alpha) for o in got) > 0.4  # really large angles


def pendulum_energy(o: PlantOutputs, params: CraneParameters) -> float:
    """Energy per unit mass of a pendulum with fixed suspension point [J/kg]."""
    cb = math.cos(o.beta)
    kin = 0.5 * o.L**2 * (cb**2 * o.dalpha**2 + o.dbeta**2)
    return kin + params.g * o.L * (1.0 - math.cos(o.alpha) * cb)


def test_energy_conserved_without_friction() -> None:
    params = P.replace(D_x=0.0, D_y=0.0)
    plant = CranePlant(params, linear=False)
    plant.reset(alpha=0.6, beta=-0.4, dalpha=0.3, dbeta=0.8)  # a 3-D (conical-ish) swing
    E0 = pendulum_energy(plant.outputs(), params)
    drift = 0.0
    for _ in range(10000):
        plant.step(1e-3, 0.0, 0.0, 0.0)
        drift = max(drift, abs(pendulum_energy(plant.outputs(), params) - E0))
    assert plant.time == pytest.approx(10.0, abs=1e-12)
    assert drift / E0 < 1e-9


def test_friction_dissipates_energy() -> None:
    params = P.replace(D_x=0.01, D_y=0.01)
    plant = CranePlant(params, linear=False)
    plant.reset(alpha=0.2, beta=0.1)
    E0 = pendulum_energy(plant.outputs(), params)
    for _ in range(3000):
        plant.step(1e-3, 0.0, 0.0, 0.0)
    E1 = pendulum_energy(plant.outputs(), params)
    # small-angle decay: E ~ exp(-D/(m L²) t)
    assert E1 / E0 == pytest.approx(math.exp(-0.01 / 0.65**2 * 3.0), rel=0.02)


def swing_frequency(plant: CranePlant, duration: float, h: float = 1e-3) -> float:
    """Angular frequency of alpha from its upward zero crossings [rad/s]."""
    t_prev, a_prev = plant.time, plant.outputs().alpha
    crossings = []
    for _ in range(round(duration / h)):
        plant.step(h, 0.0, 0.0, 0.0)
        t, a = plant.time, plant.outputs().alpha
        if a_prev < 0.0 <= a:
            crossings.append(t_prev + (t - t_prev) * (-a_prev) / (a - a_prev))
        t_prev, a_prev = t, a
    assert len(crossings) >= 4
    period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    return 2.0 * math.pi / period


def test_hoisting_changes_the_swing_frequency() -> None:
    plant = CranePlant(P, linear=False)
    plant.reset(alpha=0.02)
    w_long = swing_frequency(plant, 8.0)
    assert w_long == pytest.approx(math.sqrt(G / P.L0), rel=1e-3)
    for _ in range(3000):  # hoist up ~0.3 m at 0.1 m/s
        plant.step(1e-3, 0.0, 0.0, 1.0)
    for _ in range(1500):  # let the hoist servo settle
        plant.step(1e-3, 0.0, 0.0, 0.0)
    L = plant.outputs().L
    assert 0.34 < L < 0.37
    w_short = swing_frequency(plant, 8.0)
    assert w_short == pytest.approx(math.sqrt(G / L), rel=1e-3)
    assert w_short / w_long > 1.3


def _amplitude(o: PlantOutputs, g: float) -> float:
    """Small-angle swing amplitude of alpha at constant rope length [rad]."""
    return math.hypot(o.alpha, o.dalpha / math.sqrt(g / o.L))


def test_hoisting_up_amplifies_and_lowering_damps_the_swing() -> None:
    """Adiabatic invariant of a slowly hoisted pendulum: amplitude ~ L^(-3/4)."""
    plant = CranePlant(P, linear=False)
    plant.reset(alpha=0.03)
    for _ in range(500):
        plant.step(1e-3, 0.0, 0.0, 0.0)
    o0 = plant.outputs()
    A0 = _amplitude(o0, G)
    for u_z, n_hoist in ((0.3, 10000), (-0.3, 10000)):
        for _ in range(n_hoist):
            plant.step(1e-3, 0.0, 0.0, u_z)
        for _ in range(1500):
            plant.step(1e-3, 0.0, 0.0, 0.0)
        o1 = plant.outputs()
        A1 = _amplitude(o1, G)
        expected = (o0.L / o1.L) ** 0.75
        assert A1 / A0 == pytest.approx(expected, rel=0.03)
        if u_z > 0:
            assert A1 / A0 > 1.4  # hoisting up amplifies
        else:
            assert A1 / A0 < 1 / 1.4  # lowering damps
        o0, A0 = o1, A1


def test_nonlinear_converges_with_substep() -> None:
    U = np.zeros((200, 3))
    U[:, 0], U[:, 1], U[:, 2] = 3.0, -3.0, 1.0
    res = []
    for ms in (1e-2, 1e-3):
        plant = CranePlant(P, linear=False, max_substep=ms)
        plant.reset(alpha=0.4, beta=0.3)
        res.append(run(plant, 0.01, U))
    ref = CranePlant(P, linear=False, max_substep=1e-4)
    ref.reset(alpha=0.4, beta=0.3)
    r = run(ref, 0.01, U)
    e_coarse = np.max(np.abs(res[0] - r))
    e_fine = np.max(np.abs(res[1] - r))
    assert e_fine < 1e-9
    assert e_fine < e_coarse * 1e-3  # fourth order: 10x smaller step, ~1e4 smaller error


# --------------------------------------------------------------------------- hoist limits


def test_hoist_stops_at_the_floor_and_at_L_min() -> None:
    for linear in (True, False):
        plant = CranePlant(P.replace(L_min=0.5), linear=linear)
        assert plant.L_max == pytest.approx(P.L0 + P.z0)
        for _ in range(500):  # lowering from the floor: stalled
            plant.step(1e-3, 0.0, 0.0, -2.0)
        o = plant.outputs()
        assert o.L == plant.L_max and o.z_load == pytest.approx(0.0, abs=1e-15)
        assert plant.get_state()[STATE_NAMES.index("v_z")] == 0.0
        for _ in range(3000):  # hoist up past L_min: held there
            plant.step(1e-3, 0.0, 0.0, 2.0)
        assert plant.outputs().L == 0.5
        assert plant.get_state()[STATE_NAMES.index("v_z")] == 0.0
        plant.step(1e-3, 0.0, 0.0, -1.0)  # leaves the stop downward
        assert plant.outputs().L > 0.5


@pytest.mark.parametrize("linear", [True, False])
def test_one_long_step_across_a_hoist_stop_equals_many_short(linear: bool) -> None:
    """Hit L_min while decelerating and leave it again, all inside one long step."""
    params = P.replace(L_min=0.6)
    a, b = CranePlant(params, linear=linear), CranePlant(params, linear=linear)
    a.reset(alpha=0.05)
    b.reset(alpha=0.05)
    a.step(0.3, 0.0, 0.0, 2.0)  # up to L ~ 0.609 at ~0.19 m/s
    a.step(1.0, 0.0, 0.0, -0.5)  # overshoots to L_min, stops, then lowers
    L_seen = []
    for u, n in ((2.0, 300), (-0.5, 1000)):
        for _ in range(n):
            b.step(1e-3, 0.0, 0.0, u)
            L_seen.append(b.outputs().L)
    free = CranePlant(P, linear=linear)  # the same without the stop (L_min = 0.1)
    free.step(0.3, 0.0, 0.0, 2.0)
    free.step(1.0, 0.0, 0.0, -0.5)
    assert 0.6 <= min(L_seen) < 0.6 + 1e-6  # the stop was reached ...
    assert 0.62 < L_seen[-1] < 0.65  # ... and left
    assert L_seen[-1] - free.outputs().L > 1e-3  # and it mattered
    sa, sb = a.get_state(), b.get_state()
    i, j = STATE_NAMES.index("L"), STATE_NAMES.index("v_z")
    np.testing.assert_allclose(sa[[i, j]], sb[[i, j]], rtol=0, atol=1e-12)
    # the swing sees the jump of L' at the stop: still close with 1 ms sub-steps
    np.testing.assert_allclose(sa[3:11], sb[3:11], rtol=0, atol=1e-12 if linear else 1e-7)


# --------------------------------------------------------------------------- step splitting


@settings(max_examples=40, deadline=None)
@given(
    h=st.floats(1e-4, 0.5),
    k=st.integers(2, 12),
    u=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    init=st.tuples(*[st.floats(-0.3, 0.3)] * 4),
)
def test_linear_one_step_equals_k_substeps(h: float, k: int, u: tuple, init: tuple) -> None:
    a, b = CranePlant(P, linear=True), CranePlant(P, linear=True)
    a.reset(alpha=init[0], beta=init[1], dalpha=init[2], dbeta=init[3])
    b.reset(alpha=init[0], beta=init[1], dalpha=init[2], dbeta=init[3])
    a.step(h, *u)
    for _ in range(k):
        b.step(h / k, *u)
    np.testing.assert_allclose(a.get_state()[3:], b.get_state()[3:], rtol=0, atol=1e-12)
    assert a.time == pytest.approx(b.time, abs=1e-14)


@settings(max_examples=25, deadline=None)
@given(h=st.floats(1e-3, 0.1), k=st.integers(2, 8), u=st.tuples(*[st.floats(-3.0, 3.0)] * 3))
def test_nonlinear_one_step_equals_k_substeps(h: float, k: int, u: tuple) -> None:
    a, b = CranePlant(P, linear=False), CranePlant(P, linear=False)
    a.reset(alpha=0.3, beta=-0.2)
    b.reset(alpha=0.3, beta=-0.2)
    a.step(h, *u)
    for _ in range(k):
        b.step(h / k, *u)
    np.testing.assert_allclose(a.get_state()[3:], b.get_state()[3:], rtol=0, atol=1e-9)


def test_nonlinear_equal_substeps_agree_to_rounding() -> None:
    a, b = CranePlant(P, linear=False), CranePlant(P, linear=False)
    a.step(0.05, 1.0, -1.0, 0.5)  # 50 sub-steps of 1 ms
    for _ in range(10):
        b.step(0.005, 1.0, -1.0, 0.5)  # 10 x 5 sub-steps of 1 ms
    np.testing.assert_allclose(a.get_state()[3:], b.get_state()[3:], rtol=0, atol=1e-13)


def test_time_is_counted_not_summed() -> None:
    plant = CranePlant()
    for _ in range(10000):
        plant.step(1e-3, 0.0, 0.0, 0.0)
    assert plant.time == 10.0
    plant.step(0.25, 0.0, 0.0, 0.0)
    plant.step(0.25, 0.0, 0.0, 0.0)
    assert plant.time == 10.5
    plant.reset()
    assert plant.time == 0.0


# --------------------------------------------------------------------------- state, outputs


@pytest.mark.parametrize("linear", [True, False])
def test_save_restore_continues_bit_identically(linear: bool) -> None:
    rng = np.random.default_rng(5)
    U = piecewise_inputs(rng, 600, 50)
    plant = CranePlant(P, linear=linear)
    run(plant, 1e-3, U[:200])
    plant.step(0.0123, 0.3, 0.2, 0.1)  # a different step size in the time bookkeeping
    s = plant.get_state()
    t = plant.time
    first = run(plant, 1e-3, U[200:])
    s[0] += 0.0  # the copy is ours: mutating it must not touch the plant
    plant.set_state(s)
    assert plant.time == t
    again = run(plant, 1e-3, U[200:])
    other = CranePlant(P, linear=linear)
    other.set_state(s)
    third = run(other, 1e-3, U[200:])
    assert np.array_equal(first, again)
    assert np.array_equal(first, third)
    assert plant.time == other.time


def test_get_state_is_a_copy() -> None:
    plant = CranePlant()
    s = plant.get_state()
    s[:] = 7.0
    assert plant.outputs().x_t == P.x0
    assert s.shape == (len(STATE_NAMES),)


def test_outputs_geometry() -> None:
    plant = CranePlant(P, linear=False)
    o = plant.outputs()
    assert (o.x_load, o.y_load, o.z_load) == pytest.approx((0.05, 0.10, 0.0), abs=1e-15)
    assert (o.x_t, o.y_t, o.L) == (P.x0, P.y0, P.L0)
    plant.reset(alpha=0.3, beta=0.2)
    o = plant.outputs()
    # hand-computed: bottom face centre = suspension point + L n - h/2 e_z
    H = 0.0 + 0.015 + 0.65
    assert o.x_load == pytest.approx(0.05 - 0.65 * math.sin(0.3) * math.cos(0.2), abs=1e-15)
    assert o.y_load == pytest.approx(0.10 - 0.65 * math.sin(0.2), abs=1e-15)
    assert o.z_load == pytest.approx(H - 0.65 * math.cos(0.3) * math.cos(0.2) - 0.015, abs=1e-15)


# --------------------------------------------------------------------------- bad arguments


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_size(h: float) -> None:
    with pytest.raises(ParameterError) as exc:
        CranePlant().step(h, 0.0, 0.0, 0.0)
    assert exc.value.name == "h"


@pytest.mark.parametrize("name", ["u_x", "u_y", "u_z"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_bad_inputs(name: str, bad: float) -> None:
    plant = CranePlant(linear=False)
    s = plant.get_state()
    u = {"u_x": 0.0, "u_y": 0.0, "u_z": 0.0, name: bad}
    with pytest.raises(InputError) as exc:
        plant.step(1e-3, **u)
    assert exc.value.name == name
    assert np.array_equal(plant.get_state(), s)  # nothing advanced


@pytest.mark.parametrize(
    "state",
    [
        np.zeros(12),
        np.zeros((13, 1)),
        np.full(13, math.nan),
        "abc",
    ],
)
def test_bad_state(state: object) -> None:
    with pytest.raises(InputError) as exc:
        CranePlant().set_state(state)  # type: ignore[arg-type]
    assert exc.value.name == "state"


def test_bad_state_values() -> None:
    plant = CranePlant()
    s = plant.get_state()
    s[STATE_NAMES.index("L")] = 2.0  # below the floor
    with pytest.raises(InputError, match="rope length"):
        plant.set_state(s)
    s = plant.get_state()
    s[1] = 1.5  # non-integer step count
    with pytest.raises(InputError):
        plant.set_state(s)


def test_bad_constructor_arguments() -> None:
    for ms in (0.0, -1.0, math.nan):
        with pytest.raises(ParameterError) as exc:
            CranePlant(max_substep=ms)
        assert exc.value.name == "max_substep"
    with pytest.raises(ParameterError) as exc:
        CranePlant(P.replace(z0=-0.1))
    assert exc.value.name == "z0"
    with pytest.raises(ParameterError) as exc:
        CranePlant(params={"L0": 0.65})  # type: ignore[arg-type]
    assert exc.value.name == "params"
    with pytest.raises(InputError) as exc:
        CranePlant().reset(alpha=math.nan)
    assert exc.value.name == "alpha"


# --------------------------------------------------------------------------- packaging


def test_no_fmi_imports() -> None:
    tree = ast.parse(PLANT_FILE.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    assert not names & {"pythonfmu", "fmpy"}
    code = (
        "import sys, crane_cosim.crane_components.plant; "
        "sys.exit(int(any(m in sys.modules for m in ('pythonfmu', 'fmpy'))))"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# --------------------------------------------------------------------------- hoist at rest


def test_resting_hoist_shortcut_is_exact() -> None:
    """The nonlinear step skips the hoist's closed form while it rests between its stops:
    that form gives exactly ``(L, 0)`` then, for any interval and time constant."""
    from crane_cosim.crane_components.plant_dynamics import _hoist_advance

    rng = np.random.default_rng(17)
    L_min, L_max = P.L_min, 0.9
    for _ in range(2000):
        L = float(rng.uniform(L_min, L_max))
        tau = float(rng.uniform(1e-5, 0.1))
        T = float(rng.uniform(1e-3, 1.0))
        assert _hoist_advance(L, 0.0, 0.0, tau, T, L_min, L_max) == (L, 0.0)
