"""Real-time pacing (:class:`crane_cosim.master.engine.pacing.Pacer`) on mock slaves.

Not a timing target: the tests check the pacing's lower bound on the wall time
(a paced run cannot end before ``duration / factor``), that slow steps are
counted late with their lateness, and the report of a run that cannot keep up.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from crane_cosim.master.engine import Execution
from crane_cosim.master.engine.pacing import Pacer
from crane_cosim.master.engine.slave import MockSlave
from crane_cosim.master.errors import EXIT_NO_SUCCESS, EXIT_OK, ConfigError

ROOT = Path(__file__).resolve().parents[1]


def _clock_slave(step_sleep: dict[int, float] | None = None) -> MockSlave:
    """y = t; the step starting at tick n sleeps step_sleep[n] seconds (a slow fake step)."""
    slow = dict(step_sleep or {})

    def step(t, h, state, u, p):
        pause = slow.get(round(t / h))
        if pause:
            time.sleep(pause)
        return state

    return MockSlave("clk", outputs={"y": 0.0}, step=step, output=lambda t, s, u, p: {"y": t})


def _run(pacer: Pacer, slave: MockSlave, stop: float = 1.0, h: float = 0.01) -> float:
    ex = Execution([slave], [], stop_time=stop, base_step=h, observers=[pacer])
    with ex:
        t0 = time.perf_counter()
        ex.run()
        return time.perf_counter() - t0


def test_pacing_holds_the_run_to_the_wall_clock():
    pacer = Pacer(10.0)  # 1 s of simulation in >= 0.1 s of wall time
    wall = _run(pacer, _clock_slave())
    assert wall >= 0.1 - 1e-3
    rep = pacer.report()
    assert rep["ticks"] == 100 and rep["factor"] == 10.0
    assert rep["wall_time_s"] >= 0.1 - 1e-3
    assert 0 <= rep["late_steps"] <= rep["ticks"]


def test_slow_steps_are_counted_late_with_their_lateness():
    # ticks of 10 ms wall time (factor 1); the steps at ticks 10 and 30 take 60 ms
    pacer = Pacer(1.0, tolerance=0.02)
    wall = _run(pacer, _clock_slave({10: 0.06, 30: 0.06}), stop=0.5)
    assert wall >= 0.5 - 1e-3
    rep = pacer.report()
    assert rep["late_steps"] >= 2  # at least the two slow ticks (and the catch-up after)
    assert rep["worst_lateness_s"] >= 0.05 - 2e-3  # 60 ms step in a 10 ms slot
    assert rep["mean_lateness_s"] > 0
    assert rep["kept_up"] is False and "could NOT keep up" in rep["message"]
    assert rep["final_lag_s"] < 0.02  # ... but it caught up before the end


def test_a_run_that_cannot_keep_up_goes_on_and_says_so(caplog):
    pacer = Pacer(1e6)  # far faster than anything can run: every tick is late
    with caplog.at_level("WARNING", logger="crane_cosim.master.engine"):
        _run(pacer, _clock_slave({5: 0.15}), stop=0.2)
    rep = pacer.report()
    assert rep["ticks"] == 20  # the run went to the end
    assert rep["late_steps"] == 20 and not rep["kept_up"]
    assert sum("real time" in r.message for r in caplog.records) == 1  # warned once
    json.dumps(rep)  # fit for summary.json


def test_pacer_with_a_fake_clock_sleeps_exactly_the_slack():
    now = [0.0]
    sleeps: list[float] = []

    def sleep(s: float) -> None:
        sleeps.append(s)
        now[0] += s

    pacer = Pacer(2.0, clock=lambda: now[0], sleep=sleep)
    pacer.observe(None, 0, 0.0)  # the origin
    now[0] += 0.1  # a tick of 0.4 s simulated took 0.1 s: due at 0.2 s
    pacer.observe(None, 1, 0.4)
    now[0] += 0.5  # the next one took 0.5 s: due at 0.4 s, ends at 0.7 s
    pacer.observe(None, 2, 0.8)
    assert sleeps == [pytest.approx(0.1)]
    assert pacer.late_steps == 1 and pacer.worst_lateness == pytest.approx(0.3)


@pytest.mark.parametrize("factor", [0, -1, float("nan"), float("inf")])
def test_bad_factor_is_refused(factor):
    with pytest.raises(ConfigError, match="real-time"):
        Pacer(factor)


def test_cli_parses_real_time_factor():
    from crane_cosim.app.cli import build_parser

    args = build_parser().parse_args(["run", "--real-time"])
    assert args.real_time == 1.0 and args.real_time_tolerance == 0.1
    assert build_parser().parse_args(["run", "x.ssd", "--real-time", "10"]).real_time == 10.0
    assert build_parser().parse_args(["run", "x.ssd"]).real_time is None


def test_paper_run_in_real_time_reports_late_steps(built_fmus, tmp_path):
    """The CLI on the paper scenario (0.2 s at factor 1, in a subprocess)."""
    out = tmp_path / "rt"
    cmd = [
        sys.executable, "-m", "crane_cosim.app.cli", "run",
        str(ROOT / "scenarios" / "paper_2dof_case2"),
        "--stop-time", "0.2", "--real-time", "1", "--out", str(out), "--quiet", "--no-plots",
    ]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    # completed without reaching the goal in 0.2 s: exit code 3 (EXIT_NO_SUCCESS)
    assert r.returncode in (EXIT_OK, EXIT_NO_SUCCESS), r.stdout + r.stderr
    assert "ended: completed" in r.stdout
    rt = json.loads((out / "summary.json").read_text())["real_time"]
    assert rt["factor"] == 1.0 and rt["ticks"] == 200
    assert rt["wall_time_s"] >= 0.2 - 1e-3  # paced: not faster than the wall clock
    assert 0 <= rt["late_steps"] <= 200 and rt["worst_lateness_s"] >= 0.0
    assert rt["message"] in r.stdout.splitlines()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--real-time", "0"], "--real-time 0.0: the factor must be a finite number > 0"),
        (["--real-time", "--real-time-tolerance", "-1"], "real-time tolerance -1.0: must be"),
    ],
)
def test_cli_refuses_a_bad_factor_before_anything_runs(tmp_path, capsys, args, message):
    from crane_cosim.app.cli import main

    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()
