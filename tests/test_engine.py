"""Tests of the execution engine with mock slaves (and one real FMU in a subprocess).

References are independent of the engine: tick counts from integer
arithmetic, delays from the definition of each algorithm, and a linear loop
of two discrete first-order subsystems propagated with matrix powers.
"""

from __future__ import annotations

import csv
import logging
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.master.engine import Clock, Execution, MockSlave, gauss_seidel_order, run_system
from crane_cosim.master.errors import ConfigError, FmuError
from crane_cosim.master.observers import CallbackObserver, CsvObserver, LastValueObserver
from crane_cosim.master.system import Component, Connection, SystemSpec
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import run_script, script_report

REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def clock_source(name: str = "src", offset: float = 0.0, **kw) -> MockSlave:
    """Output y = offset + (time of the end of the last step)."""
    return MockSlave(name, outputs={"y": offset}, output=lambda t, s, u, p: {"y": offset + t}, **kw)


def gain(name: str, k: float = 1.0, **kw) -> MockSlave:
    """Delay-free gain: y = k * u (u held over the step)."""
    return MockSlave(
        name,
        inputs={"u": 0.0},
        outputs={"y": 0.0},
        output=lambda t, s, u, p: {"y": k * u["u"]},
        feedthrough=True,
        **kw,
    )


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(v) for v in r] for r in rows[1:]])


def conn(a: str, b: str, av: str = "y", bv: str = "u") -> Connection:
    return Connection(a, av, b, bv)


# ---------------------------------------------------------------------------
# integer time
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("start", "stop", "base", "n"),
    [
        (0.0, 1.0, 0.1, 10),
        (0.0, 0.3, 0.1, 3),
        (0.0, 0.1 * 3, 0.1, 3),  # 0.30000000000000004
        (0.0, 0.7, 0.1, 7),
        (0.2, 0.9, 0.1, 7),
        (0.0, 1.0, 1e-3, 1000),
        (0.0, 2.3, 0.01, 230),
    ],
)
def test_exact_step_count_and_stamps(tmp_path, start, stop, base, n):
    trace: list = []
    src = clock_source(trace=trace)
    csv_obs = CsvObserver(tmp_path / "r.csv")
    with Execution(
        [src], [], start_time=start, stop_time=stop, base_step=base, observers=[csv_obs]
    ) as ex:
        res = ex.run()
    assert res.ticks == n and src.steps == n
    step_starts = [t for (_, ev, t) in trace if ev == "step"]
    expected = [float(Fraction(repr(start)) + i * Fraction(repr(base))) for i in range(n + 1)]
    assert step_starts == expected[:-1]  # every step starts on the grid, none missing or extra
    header, data = read_csv(tmp_path / "r.csv")
    assert header == ["time", "src.y"]
    assert data[:, 0].tolist() == expected  # row i stamped t_i: the time after the i-th step
    # the source reports the end time of its last step: equals the row stamp
    np.testing.assert_allclose(data[:, 1], data[:, 0], rtol=0, atol=1e-12)
    assert res.time == expected[-1]


@settings(max_examples=60, deadline=None)
@given(
    base=st.builds(lambda m, e: m * 10.0**-e, st.integers(1, 99), st.integers(1, 4)),  # 0.01-9.9
    n=st.integers(1, 3000),
    start_ticks=st.integers(0, 50),
)
def test_clock_counts_whole_ticks_from_float_stop(base, n, start_ticks):
    start = start_ticks * base
    stop = start + n * base  # float arithmetic, possibly off by some ulps
    clock = Clock(start, base)
    assert clock.tick_of(stop, "stop") - clock.tick_of(start, "start") == n
    exact = Fraction(repr(start)) + n * Fraction(repr(base))
    assert clock.time(clock.tick_of(stop, "stop")) == float(exact)


def test_clock_rejects_off_grid_times():
    clock = Clock(0.0, 0.1)
    with pytest.raises(ConfigError, match="not on the grid"):
        clock.tick_of(0.25, "stop_time")
    with pytest.raises(ConfigError, match="whole number"):
        clock.ticks(0.15, "step_size")
    with pytest.raises(ConfigError, match="must be > 0"):
        Clock(0.0, 0.0)


# ---------------------------------------------------------------------------
# multi-rate
# ---------------------------------------------------------------------------
def test_multirate_step_counts_and_step_times():
    trace: list = []
    fast = clock_source("fast", trace=trace)
    mid = gain("mid", trace=trace)
    slow = gain("slow", trace=trace)
    ex = Execution(
        [fast, mid, slow],
        [conn("fast", "mid"), conn("fast", "slow")],
        stop_time=0.1,
        base_step=1e-3,
        step_sizes={"mid": 5e-3, "slow": 0.05},
    )
    with ex:
        res = ex.run()
    assert (fast.steps, mid.steps, slow.steps) == (100, 20, 2)
    stats = res.components
    assert [stats[c].ticks_per_step for c in ("fast", "mid", "slow")] == [1, 5, 50]
    assert stats["slow"].step_size == 0.05
    mid_starts = [t for (nm, ev, t) in trace if nm == "mid" and ev == "step"]
    assert mid_starts == [i * 5 / 1000 for i in range(20)]
    slow_starts = [t for (nm, ev, t) in trace if nm == "slow" and ev == "step"]
    assert slow_starts == [0.0, 0.05]


def test_multirate_sampling_and_hold_jacobi(tmp_path):
    # slow sampler (k = 5) of a fast clock, read back by a fast gain
    src = clock_source("src")
    slow = gain("slow")
    back = gain("back")
    obs = CsvObserver(tmp_path / "r.csv")
    ex = Execution(
        [src, slow, back],
        [conn("src", "slow"), conn("slow", "back")],
        stop_time=0.03,
        base_step=1e-3,
        step_sizes={"slow": 5e-3},
        observers=[obs],
    )
    with ex:
        ex.run()
    header, data = read_csv(tmp_path / "r.csv")
    col = {h: i for i, h in enumerate(header)}
    for m, row in enumerate(data):
        # Jacobi: the slow step [t_n, t_{n+5}] samples u = src.y(t_n) = t_n and its
        # output is published at t_{n+5}, held until t_{n+10}
        j = m // 5
        expected_slow = (5 * (j - 1)) / 1000 if j >= 1 else 0.0
        assert row[col["slow.y"]] == pytest.approx(expected_slow, abs=1e-15), m
        # the fast reader sees the held value one base tick later
        expected_back = 0.0 if m < 1 else (5 * ((m - 1) // 5 - 1)) / 1000 if m >= 6 else 0.0
        assert row[col["back.y"]] == pytest.approx(expected_back, abs=1e-15), m


def test_multirate_sampling_and_hold_gauss_seidel(tmp_path):
    src = clock_source("src")
    slow = gain("slow")
    obs = LastValueObserver(["slow.y"])
    seen = []
    cb = CallbackObserver(lambda ex, tick, t: seen.append((tick, ex.get("slow", "y"))))
    ex = Execution(
        [slow, src],
        [conn("src", "slow")],
        stop_time=0.02,
        base_step=1e-3,
        step_sizes={"slow": 5e-3},
        algorithm="gauss-seidel",
        observers=[obs, cb],
    )
    with ex:
        ex.run()
    assert ex.order == ("src", "slow")
    for tick, value in seen[1:]:
        # at tick 5j the source steps first (y = t_{5j+1}), the sampler takes it at once
        assert value == pytest.approx((5 * ((tick - 1) // 5) + 1) / 1000, abs=1e-15)
    assert obs.value("slow.y") == pytest.approx(0.016, abs=1e-15)


# ---------------------------------------------------------------------------
# delays, initial exchange
# ---------------------------------------------------------------------------
def chain(trace=None):
    src = clock_source("src", offset=1.0, trace=trace)
    gains = [gain(f"g{j}", 2.0, trace=trace) for j in (1, 2, 3)]
    conns = [conn("src", "g1"), conn("g1", "g2"), conn("g2", "g3")]
    return [src, *gains], conns


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_delay_per_link(tmp_path, algorithm):
    slaves, conns = chain()
    obs = CsvObserver(tmp_path / "r.csv", ["src.y", "g1.y", "g2.y", "g3.y"])
    ex = Execution(
        slaves, conns, stop_time=1.0, base_step=0.1, algorithm=algorithm, observers=[obs]
    )
    with ex:
        res = ex.run()
    # initial outputs settle through the chain: one round per link and one to confirm
    assert res.init_rounds == 4 and res.init_settled
    _, data = read_csv(tmp_path / "r.csv")
    times = [i / 10 for i in range(11)]
    for m, row in enumerate(data):
        for j in (1, 2, 3):
            delay = j if algorithm == "jacobi" else 0
            expected = 2.0**j * (1.0 + times[max(m - delay, 0)])
            assert row[j + 1] == pytest.approx(expected, rel=1e-14), (m, j)
    if algorithm == "jacobi":
        assert set(res.delayed_connections) == set(conns)
    else:
        assert res.delayed_connections == ()


def test_initial_exchange_not_settling_is_reported(caplog):
    b = gain("b", 2.0)
    a = MockSlave(
        "a",
        inputs={"u": 0.0},
        outputs={"y": 1.0},
        output=lambda t, s, u, p: {"y": 1.0 + 2.0 * u["u"]},
        feedthrough=True,
    )
    ex = Execution(
        [a, b], [conn("a", "b"), conn("b", "a")], stop_time=0.1, base_step=0.1, max_init_rounds=5
    )
    with caplog.at_level(logging.WARNING, logger="crane_cosim.master.engine"), ex:
        ex.initialize()
        assert ex.init_rounds == 5 and not ex.init_settled
    assert "did not settle" in caplog.text


# ---------------------------------------------------------------------------
# an independent reference: two first-order ZOH subsystems in a loop
# ---------------------------------------------------------------------------
A1, B1, C1 = 0.9, 0.1, 1.0
A2, B2, C2, D2 = 0.8, 0.2, 1.0, 0.5
XA0, XB0, R = 0.5, -0.3, 1.0


def loop_system():
    sub_a = MockSlave(
        "A",
        inputs={"u": 0.0},
        outputs={"y": 0.0},
        parameters={"r": 0.0},
        state=XA0,
        step=lambda t, h, x, u, p: A1 * x + B1 * (p["r"] - u["u"]),  # negative feedback
        output=lambda t, x, u, p: {"y": C1 * x},
        feedthrough=False,
    )
    sub_b = MockSlave(
        "B",
        inputs={"u": 0.0},
        outputs={"y": 0.0},
        state=XB0,
        step=lambda t, h, x, u, p: A2 * x + B2 * u["u"],
        output=lambda t, x, u, p: {"y": C2 * x + D2 * u["u"]},
        feedthrough=True,
    )
    return [sub_a, sub_b], [conn("A", "B"), conn("B", "A")]


def loop_reference(algorithm: str, n: int) -> np.ndarray:
    """Published outputs [y_A, y_B] at ticks 0..n from matrix powers.

    Homogeneous state z = [x_A, x_B, p_A, p_B, 1] (p: published outputs).
    """
    if algorithm == "jacobi":
        # everyone from the snapshot: u_A = r - p_B, u_B = p_A
        m = np.array(
            [
                [A1, 0, 0, -B1, B1 * R],
                [0, A2, B2, 0, 0],
                [C1 * A1, 0, 0, -C1 * B1, C1 * B1 * R],
                [0, C2 * A2, C2 * B2 + D2, 0, 0],
                [0, 0, 0, 0, 1],
            ]
        )
    else:
        # B first (A has no feedthrough), then A with B's new output
        def op(row: int, coeffs: list[float]) -> np.ndarray:
            e = np.eye(5)
            e[row] = coeffs
            return e

        e1 = op(1, [0, A2, B2, 0, 0])  # x_B <- A2 x_B + B2 p_A
        e2 = op(3, [0, C2, D2, 0, 0])  # p_B <- C2 x_B(new) + D2 p_A
        e3 = op(0, [A1, 0, 0, -B1, B1 * R])  # x_A <- A1 x_A + B1 (r - p_B(new))
        e4 = op(2, [C1, 0, 0, 0, 0])  # p_A <- C1 x_A(new)
        m = e4 @ e3 @ e2 @ e1
    assert max(abs(np.linalg.eigvals(m[:4, :4]))) < 1.0
    # initial exchange: p_A = C1 x_A0, then p_B = C2 x_B0 + D2 p_A
    z0 = np.array([XA0, XB0, C1 * XA0, C2 * XB0 + D2 * C1 * XA0, 1.0])
    return np.array([(np.linalg.matrix_power(m, k) @ z0)[2:4] for k in range(n + 1)])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_linear_loop_matches_closed_form(tmp_path, algorithm):
    slaves, conns = loop_system()
    obs = CsvObserver(tmp_path / "r.csv", ["A.y", "B.y"])
    ex = Execution(
        slaves,
        conns,
        stop_time=5.0,
        base_step=0.05,
        parameters={"A": {"r": R}},
        algorithm=algorithm,
        observers=[obs],
    )
    with ex:
        res = ex.run()
    _, data = read_csv(tmp_path / "r.csv")
    ref = loop_reference(algorithm, 100)
    assert data.shape == (101, 3)
    np.testing.assert_allclose(data[:, 1:], ref, rtol=0, atol=1e-12)
    assert res.init_rounds == 2 and res.init_settled
    if algorithm == "gauss-seidel":
        assert res.order == ("B", "A")
        assert res.delayed_connections == (conn("A", "B"),)


# ---------------------------------------------------------------------------
# Gauss-Seidel ordering
# ---------------------------------------------------------------------------
def test_gauss_seidel_steps_in_dependency_order():
    trace: list = []
    slaves, conns = chain(trace)
    ex = Execution(
        list(reversed(slaves)), conns, stop_time=0.2, base_step=0.1, algorithm="gauss_seidel"
    )
    with ex:
        ex.run()
    assert ex.order == ("src", "g1", "g2", "g3")
    steps = [(nm, t) for (nm, ev, t) in trace if ev == "step"]
    assert steps == [(c, t) for t in (0.0, 0.1) for c in ("src", "g1", "g2", "g3")]


def test_gauss_seidel_cuts_loops_at_outputs_without_feedthrough():
    links = [
        ("plant", "sensor", False),
        ("sensor", "planner", True),
        ("planner", "controller", True),
        ("controller", "plant", True),
        ("plant", "controller", False),
    ]
    order = gauss_seidel_order(["plant", "controller", "sensor", "planner"], links)
    assert order == ["sensor", "planner", "controller", "plant"]
    pos = {c: i for i, c in enumerate(order)}
    # every feedthrough link goes forward; only the plant outputs close the loops
    assert all(pos[a] < pos[b] for a, b, ft in links if ft)
    assert {(a, b) for a, b, _ in links if pos[a] >= pos[b]} == {
        ("plant", "sensor"),
        ("plant", "controller"),
    }


def test_algebraic_loop_strict_and_relaxed():
    links = [("a", "b", True), ("b", "a", True), ("c", "a", True)]
    with pytest.raises(ConfigError, match="algebraic loop"):
        gauss_seidel_order(["b", "a", "c"], links, strict=True)
    # relaxed: upstream c first, then the loop cut before its first-declared member b
    assert gauss_seidel_order(["b", "a", "c"], links) == ["c", "b", "a"]
    a = gain("a")
    b = gain("b")
    with pytest.raises(ConfigError, match="algebraic loop"):
        Execution(
            [a, b], [conn("a", "b"), conn("b", "a")], algorithm="gauss-seidel", strict_order=True
        )
    assert a.freed and b.freed  # ownership: freed when construction fails
    ex = Execution(
        [gain("a"), gain("b")], [conn("a", "b"), conn("b", "a")], algorithm="gauss-seidel"
    )
    assert ex.order == ("a", "b") and ex.delayed_connections == (conn("b", "a"),)
    ex.close()


def test_undeclared_feedthrough_counts_as_feedthrough():
    a = MockSlave("a", inputs={"u": 0.0}, outputs={"y": 0.0})  # feedthrough None
    b = gain("b")
    with pytest.raises(ConfigError, match="algebraic loop"):
        Execution(
            [a, b], [conn("a", "b"), conn("b", "a")], algorithm="gauss-seidel", strict_order=True
        )


# ---------------------------------------------------------------------------
# statuses and clean stops
# ---------------------------------------------------------------------------
def three_slaves(fail_status="fmi2Error", fail_at=0.5):
    src = clock_source("src")
    bad = gain("bad", fail_at=fail_at, fail_status=fail_status)
    tail = gain("tail")
    return [src, bad, tail], [conn("src", "bad"), conn("bad", "tail")]


def spec_of(slaves, conns, **kw) -> SystemSpec:
    comps = tuple(Component(s.name, Path(f"/nonexistent/{s.name}.fmu")) for s in slaves)
    return SystemSpec("test", comps, tuple(conns), **kw)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_fmu_error_stops_cleanly_and_keeps_rows(tmp_path, algorithm):
    slaves, conns = three_slaves()
    by_name = {s.name: s for s in slaves}
    spec = spec_of(slaves, conns, stop_time=1.0, base_step=0.1, algorithm=algorithm)
    with pytest.raises(FmuError) as info:
        run_system(spec, tmp_path, slave_factory=lambda c: by_name[c.name])
    err = info.value
    assert (err.component, err.time, err.status) == ("bad", 0.5, "fmi2Error")
    assert "mock bad fails" in err.log
    _, data = read_csv(tmp_path / "results.csv")
    # rows up to the fault (after the step ending at 0.5), none after it
    assert data[:, 0].tolist() == [i / 10 for i in range(6)]
    assert all(s.freed for s in slaves)
    assert by_name["src"].terminated and by_name["tail"].terminated
    assert not by_name["bad"].terminated  # no fmi2Terminate after a failed call


def test_fmu_error_result_without_raising(tmp_path):
    slaves, conns = three_slaves(fail_status="fmi2Fatal", fail_at=0.3)
    by_name = {s.name: s for s in slaves}
    spec = spec_of(slaves, conns, stop_time=1.0, base_step=0.1)
    res = run_system(spec, tmp_path, slave_factory=lambda c: by_name[c.name], raise_errors=False)
    assert isinstance(res.error, FmuError) and res.error.status == "fmi2Fatal"
    assert res.ticks == 3 and res.time == 0.3
    assert res.results == tmp_path / "results.csv"
    _, data = read_csv(res.results)
    assert len(data) == 4


def test_on_discard_continue_and_stop(tmp_path, caplog):
    slaves, conns = three_slaves(fail_status="fmi2Discard", fail_at=0.3)
    obs = LastValueObserver()
    ex = Execution(
        slaves, conns, stop_time=1.0, base_step=0.1, on_discard="continue", observers=[obs]
    )
    with caplog.at_level(logging.WARNING, logger="crane_cosim.master.engine"), ex:
        res = ex.run()
    assert res.ticks == 10 and res.error is None
    assert res.components["bad"].discards == 1 and res.components["bad"].steps == 10
    assert "fmi2Discard" in caplog.text
    # the discarded step kept its old output (0.2); later steps go on normally
    assert obs.value("bad.y") == pytest.approx(0.9)
    slaves, conns = three_slaves(fail_status="fmi2Discard", fail_at=0.3)
    ex = Execution(slaves, conns, stop_time=1.0, base_step=0.1)
    with pytest.raises(FmuError, match="fmi2Discard"):
        ex.run()
    assert ex.closed and ex.time == 0.3 and all(s.freed for s in slaves)


def test_warning_is_logged_and_counted(caplog):
    src = clock_source("src", warn_at=0.2)
    with caplog.at_level(logging.WARNING, logger="crane_cosim.master.engine"):
        with Execution([src], [], stop_time=0.5, base_step=0.1) as ex:
            res = ex.run()
    assert res.components["src"].warnings == 1 and res.ticks == 5
    assert "fmi2Warning" in caplog.text and "warns at t=0.2" in caplog.text


def test_observer_failure_also_frees_slaves():
    src = clock_source("src")

    def boom(ex, tick, t):
        if tick == 2:
            raise RuntimeError("observer broke")

    ex = Execution([src], [], stop_time=0.5, base_step=0.1, observers=[CallbackObserver(boom)])
    with pytest.raises(RuntimeError, match="observer broke"):
        ex.run()
    assert src.freed and src.terminated and ex.tick == 2


# ---------------------------------------------------------------------------
# validation and the Python API
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "conns", "match"),
    [
        ({"step_sizes": {"b": 0.0015}}, [], "whole number"),
        ({"step_sizes": {"b": 0.3}}, [], "not a multiple"),
        ({"algorithm": "newton"}, [], "unknown algorithm"),
        ({"stop_time": 0.0}, [], "must be after"),
        ({"parameters": {"a": {"nope": 1.0}}}, [], "no such variable"),
        ({"on_discard": "retry"}, [], "on_discard"),
        ({}, [conn("a", "b"), conn("a", "b")], "already fed"),
        ({}, [conn("a", "b", "y", "y")], "not input"),
        ({}, [conn("a", "zz")], "no component"),
    ],
)
def test_configuration_errors_free_the_slaves(kwargs, conns, match):
    a, b = clock_source("a"), gain("b")
    args = {"stop_time": 1.0, "base_step": 0.1, **kwargs}
    with pytest.raises(ConfigError, match=match):
        Execution([a, b], conns, **args)
    assert a.freed and b.freed


def test_api_get_set_run_until_and_limits():
    acc = MockSlave(
        "acc",
        inputs={"u": 0.0},
        outputs={"x": 0.0},
        parameters={"k": 1.0, "n": 0, "on": False},
        kinds={"n": "integer", "on": "boolean"},
        state=0.0,
        step=lambda t, h, x, u, p: x + p["k"] * u["u"] * h,
        output=lambda t, x, u, p: {"x": x},
    )
    ex = Execution([acc], [], stop_time=1.0, base_step=0.1, parameters={"acc": {"k": 2, "n": 3}})
    with ex:
        ex.set("acc", "u", 1.5)  # before init: applied with the parameters
        ex.set("acc", "on", True)
        with pytest.raises(ConfigError, match="does not fit"):
            ex.set("acc", "n", 1.5)
        ex.run_until(0.4)
        assert ex.time == 0.4 and ex.tick == 4
        assert ex.get("acc", "x") == pytest.approx(2 * 1.5 * 0.4, rel=1e-14)
        assert ex.get("acc", "n") == 3 and ex.get("acc", "on") is True
        ex.set("acc", "u", -1.0)  # during the run: applied at once
        ex.step(2)
        assert ex.get("acc", "x") == pytest.approx(1.2 - 2 * 0.2, rel=1e-14)
        with pytest.raises(ConfigError, match="past stop_time"):
            ex.step(5)
        with pytest.raises(ConfigError, match="before the current time"):
            ex.run_until(0.1)
        res = ex.run()
        assert res.time == 1.0 and acc.steps == 10
        assert res.real_time_factor > 0 and res.components["acc"].wall_time >= 0
    assert acc.freed and acc.terminated
    with pytest.raises(ConfigError, match="closed"):
        ex.step()


def test_connected_input_cannot_be_set():
    with Execution(
        [clock_source("a"), gain("b")], [conn("a", "b")], stop_time=0.2, base_step=0.1
    ) as ex:
        with pytest.raises(ConfigError, match="connected input"):
            ex.set("b", "u", 1.0)


def test_from_spec_applies_component_settings(tmp_path):
    made: dict[str, MockSlave] = {}

    def factory(c: Component) -> MockSlave:
        made[c.name] = clock_source(c.name) if c.name == "src" else gain(c.name, 3.0)
        return made[c.name]

    comps = (
        Component("src", tmp_path / "src.fmu"),
        Component("g", tmp_path / "g.fmu", step_size=0.2),
    )
    spec = SystemSpec("s", comps, (conn("src", "g"),), stop_time=1.0, base_step=0.1)
    res = run_system(spec, tmp_path / "out", slave_factory=factory, interval=0.2, variables=["g.y"])
    assert made["g"].steps == 5 and made["src"].steps == 10
    header, data = read_csv(tmp_path / "out" / "results.csv")
    assert header == ["time", "g.y"]
    assert data[:, 0].tolist() == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    # g samples src.y(t_n) = t_n at t_n = 0, 0.2, ...; publishes 3 t_n at t_n + 0.2
    np.testing.assert_allclose(data[:, 1], [0.0, 0.0, 0.6, 1.2, 1.8, 2.4], atol=1e-12)
    assert res.init_settled and res.ticks == 10


def test_csv_and_last_value_interleave_kinds_in_declaration_order(tmp_path):
    # reals, integers and booleans interleaved in one component and across two: every
    # column is its output function's value (integers and booleans written as integers)
    def out_a(t, s, u, p):
        n = round(t * 10)
        return {"x": t / 3, "k": n * n, "on": n % 2 == 1, "y": -t}

    a = MockSlave(
        "a",
        outputs={"x": 0.0, "k": 0, "on": False, "y": 0.0},
        output=out_a,
        kinds={"k": "integer", "on": "boolean"},
    )
    b = MockSlave(
        "b",
        outputs={"m": 0, "z": 0.0},
        output=lambda t, s, u, p: {"m": 7 - round(t * 10), "z": t * t},
        kinds={"m": "integer"},
    )
    path = tmp_path / "r.csv"
    last = LastValueObserver(["b.z", "a.k", "a.x", "b.m"])
    ex = Execution([a, b], [], stop_time=0.5, base_step=0.1, observers=[CsvObserver(path), last])
    with ex:
        ex.run()
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["time", "a.x", "a.k", "a.on", "a.y", "b.m", "b.z"]
    for row in rows[1:]:
        t = float(row[0])
        n = round(t * 10)
        assert [row[i] for i in (2, 3, 5)] == [str(n * n), str(n % 2), str(7 - n)]
        reals = [float(row[i]) for i in (1, 4, 6)]
        assert reals == pytest.approx([t / 3, -t, t * t], abs=1e-15)
    got = last.values()
    assert [got["a.k"], got["b.m"]] == [25, 2] and [type(got["a.k"]), type(got["b.m"])] == [
        int,
        int,
    ]
    assert [got["b.z"], got["a.x"]] == pytest.approx([0.25, 0.5 / 3], abs=1e-15)


def test_csv_interval_must_be_on_the_grid(tmp_path):
    obs = CsvObserver(tmp_path / "r.csv", interval=0.15)
    ex = Execution([clock_source()], [], stop_time=1.0, base_step=0.1, observers=[obs])
    with pytest.raises(ConfigError, match="whole number"):
        ex.initialize()
    assert ex.closed


# ---------------------------------------------------------------------------
# the FMPy path: a real pythonfmu FMU (the session's fault_fmu), run in a fresh subprocess
# ---------------------------------------------------------------------------
DRIVER = """
import json, os, sys
from pathlib import Path
from crane_cosim.master.engine import Execution, FmpySlave, MockSlave
from crane_cosim.master.errors import FmuError
from crane_cosim.master.observers import CsvObserver
from crane_cosim.master.system import Connection

fmu, out = Path(sys.argv[1]), Path(sys.argv[2])
report = {}
for mode in (0, 1, 2):
    src = MockSlave("src", outputs={"y": 0.0}, output=lambda t, s, u, p: {"y": t})
    g = FmpySlave(fmu, "gain")
    tmp = g.unzip_directory
    params = {"gain": {"k": 3.0}}
    if mode:
        params["gain"].update(fault_time=0.3, fault=mode)
    path = out / f"results{mode}.csv"
    ex = Execution([src, g], [Connection("src", "y", "gain", "u")], stop_time=0.5,
                   base_step=0.1, parameters=params, observers=[CsvObserver(path)])
    entry = {"tmp_existed": os.path.isdir(tmp)}
    try:
        with ex:
            ex.run()
    except FmuError as e:
        entry["error"] = [e.component, e.time, e.status, e.log, e.call]
    entry["tmp_exists_after"] = os.path.exists(tmp)
    entry["rows"] = path.read_text().splitlines()
    report[mode] = entry
print(json.dumps(report))
"""


def test_fmpy_slave_runs_a_real_fmu(fault_fmu, tmp_path):
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}
    report = script_report(run_script(tmp_path, DRIVER, fault_fmu, tmp_path, env=env))
    ok = report["0"]
    assert ok["tmp_existed"] and not ok["tmp_exists_after"] and "error" not in ok
    rows = [[float(v) for v in r.split(",")] for r in ok["rows"][1:]]
    assert ok["rows"][0] == "time,src.y,gain.y,gain.t_out"
    # Jacobi: gain.y(t_m) = k * src.y(t_{m-1}) = 3 t_{m-1}; parameter k = 3 applied
    for m, (t, y_src, y_gain, t_out) in enumerate(rows):
        assert t == m / 10 and y_src == pytest.approx(t, abs=1e-12)
        assert y_gain == pytest.approx(3.0 * max(m - 1, 0) / 10, abs=1e-12)
        assert t_out == pytest.approx(t, abs=1e-12)  # the end of the FMU's last step
    for mode, status in (("1", "fmi2Discard"), ("2", "fmi2Fatal")):
        entry = report[mode]
        comp, t, st_, log, call = entry["error"]
        assert (comp, t, st_, call) == ("gain", 0.3, status, "fmi2DoStep")
        assert f"fault {mode} at t=0.3" in log  # the FMU's own message
        assert not entry["tmp_exists_after"]
        assert [r.split(",")[0] for r in entry["rows"][1:]] == ["0.0", "0.1", "0.2", "0.3"]
