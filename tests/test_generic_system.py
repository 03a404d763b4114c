"""A system the crane app does not know, of FMUs that did not come from our adapters.

Two C FMUs written here (``tests/c_fmus``: a Van der Pol oscillator and a
feedthrough gain, compiled with gcc against FMPy's FMI 2.0 headers) in an SSD
with no annotation, no step and no stop time: the base step and the stop time
come from the FMUs' ``DefaultExperiment`` (docs/master.md, "Where the steps
come from"), ``mu`` and ``k`` from SSD parameter bindings. It must validate and
run with no flags, agree with scipy's ``solve_ivp`` and with FMPy's own
simulation of the same FMU, and get the generic summary and figures only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.master.default_experiment import resolve_default_experiment
from crane_cosim.master.run import RunOptions, validate_file
from crane_cosim.master.ssp import load_system, open_system

from crane_cosim.app.cli import main
from crane_cosim.app.run import run_scenario
from crane_cosim.app.summary import read_results_csv
from tests.c_fmus import build_c_fmu, gcc_available

pytestmark = pytest.mark.skipif(not gcc_available(), reason="needs gcc and FMPy's FMI headers")

MU, K = 1.5, 2.5
VDP_STEP, GAIN_STEP, VDP_STOP = 0.01, 0.02, 4.0

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="vdp_gain">
  <ssd:System name="vdp_gain">
    <ssd:Elements>
{components}
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="osc" startConnector="x0" endElement="amp" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""

COMPONENT = """      <ssd:Component name="{name}" source="{fmu}" type="{mime}">
        <ssd:Connectors>
{connectors}
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="{param}"><ssv:Real value="{value!r}"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>"""


def _component(name: str, fmu: str, param: str, value: float, **connectors: str) -> str:
    conns = "\n".join(
        f'          <ssd:Connector name="{c}" kind="{kind}"><ssc:Real/></ssd:Connector>'
        for c, kind in connectors.items()
    )
    mime = "application/x-fmu-sharedlibrary"
    return COMPONENT.format(
        name=name, fmu=fmu, mime=mime, connectors=conns, param=param, value=value
    )


def _system(folder: Path, gain_step: float | None = GAIN_STEP) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    build_c_fmu("vanderpol", folder, step=VDP_STEP, stop=VDP_STOP)
    build_c_fmu("gain", folder, step=gain_step, stop=2.0)
    ssd = folder / "SystemStructure.ssd"
    osc = _component("osc", "vanderpol.fmu", "mu", MU, x0="output", x1="output")
    amp = _component("amp", "gain.fmu", "k", K, u="input", y="output")
    ssd.write_text(SSD.format(components=osc + "\n" + amp))
    return folder


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _system(tmp_path_factory.mktemp("generic") / "vdp_gain")


def _vdp_reference(t: np.ndarray) -> np.ndarray:
    from scipy.integrate import solve_ivp

    def rhs(_t: float, x: np.ndarray) -> list[float]:
        return [x[1], MU * (1 - x[0] ** 2) * x[1] - x[0]]

    sol = solve_ivp(rhs, (0.0, t[-1]), [2.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12)
    assert sol.success
    return sol.y


def test_steps_and_stop_time_come_from_the_fmus(system: Path) -> None:
    assert validate_file(system) == []
    with open_system(system) as loaded:
        spec = loaded.spec
    assert spec.base_step == pytest.approx(VDP_STEP, rel=1e-15)  # gcd(0.01, 0.02)
    assert spec.stop_time == VDP_STOP  # the largest FMU stopTime
    steps = {c.name: c.step_size for c in spec.components}
    assert steps == {"osc": VDP_STEP, "amp": GAIN_STEP}
    # --step wins: every component without an annotation steps at it
    with open_system(system, base_step=0.005) as loaded:
        assert loaded.spec.base_step == 0.005
        assert {c.step_size for c in loaded.spec.components} == {None}


def test_steps_that_are_not_commensurable_are_refused(tmp_path: Path) -> None:
    folder = _system(tmp_path / "odd", gain_step=0.0123457)
    problems = validate_file(folder)
    assert len(problems) >= 1
    assert "not commensurable" in problems[0]
    assert "osc 0.01 s" in problems[0] and "amp 0.0123457 s" in problems[0]
    with load_system(folder) as loaded:
        _spec, refused = resolve_default_experiment(loaded.spec)
    assert refused and math.isnan(_spec.base_step)


def test_gcd_of_steps_on_the_decimal_grid(tmp_path: Path) -> None:
    folder = _system(tmp_path / "gcd", gain_step=0.015)
    with load_system(folder) as loaded:
        spec, problems = resolve_default_experiment(loaded.spec)
    assert problems == []
    assert spec.base_step == 0.005  # gcd(0.01, 0.015), exact decimals


def test_runs_with_no_flags_against_scipy_and_fmpy(
    system: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(system), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    for crane_word in ("reached_goal", "transport_time", "collisions", "swing"):
        assert crane_word not in printed
    assert "outcome: completed" in printed
    out = tmp_path / "results" / "vdp_gain"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["system_kind"] == "generic"
    assert "transport_time_s" not in summary and "planner_status" not in summary
    status = summary["component_status"]
    n = round(VDP_STOP / VDP_STEP)
    assert status["osc"]["steps"] == n and status["amp"]["steps"] == n // 2
    assert status["osc"]["warnings"] == 0 and status["amp"]["discards"] == 0
    assert (out / "signals.png").stat().st_size > 0
    assert not (out / "path_xy.png").exists()

    cols = read_results_csv(out / "results.csv")
    t = cols["time"]
    assert t.size == n + 1 and t[-1] == pytest.approx(VDP_STOP)
    ref = _vdp_reference(t)
    assert np.max(np.abs(cols["osc.x0"] - ref[0])) < 1e-7
    assert np.max(np.abs(cols["osc.x1"] - ref[1])) < 1e-7
    assert summary["end_state"]["osc.x0"] == pytest.approx(ref[0][-1], abs=1e-7)
    # the gain samples x0 when it steps (every 2 ticks) and publishes at the end of its step
    m = np.arange(t.size)
    sampled = np.maximum(2 * (m // 2) - 2, 0)
    assert np.max(np.abs(cols["amp.y"] - K * ref[0][sampled])) < 1e-6

    # FMPy's own simulation of the same FMU with the same parameter and step
    import fmpy

    res = fmpy.simulate_fmu(
        str(system / "vanderpol.fmu"),
        stop_time=VDP_STOP,
        step_size=VDP_STEP,
        output_interval=VDP_STEP,
        start_values={"mu": MU},
    )
    assert np.max(np.abs(res["x0"] - cols["osc.x0"])) < 1e-12


def test_crane_words_only_for_crane_runs() -> None:
    from crane_cosim.app.cli import generic_line, outcome_line

    s = {"ended": "completed", "system_kind": "generic", "sim_time_s": 4.0, "steps": 400,
         "component_status": {"osc": {"steps": 400}}}  # fmt: skip
    assert "reached_goal" not in generic_line(s) and "osc 400" in generic_line(s)
    assert outcome_line(s) == "outcome: completed"


def test_run_scenario_writes_generic_summary_without_plots(system: Path, tmp_path: Path) -> None:
    rep = run_scenario(system, RunOptions(out_dir=tmp_path / "o", progress=False, plots=False))
    assert rep.error is None
    assert rep.summary["base_step_s"] == VDP_STEP
    assert rep.summary["connections"] == 1
    assert set(rep.summary["end_state"]) == {"osc.x0", "osc.x1", "amp.y"}
    assert not (tmp_path / "o" / "signals.png").exists()


@pytest.mark.parametrize("tool", ["ours", "libcosim", "ecos"])
def test_exported_archive_runs_in_every_master_from_any_folder(
    system: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, tool: str
) -> None:
    """``export`` packs the system with its FMUs; each master runs the archive elsewhere."""
    from crane_cosim.master.othertools import run_tool, tool_missing

    from crane_cosim.app.export import export_scenario

    if tool_missing(tool):
        pytest.skip(tool_missing(tool))
    ssp = export_scenario(system, tmp_path / "handed_on" / "vdp_gain.ssp")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    run = run_tool(
        tool, ssp.resolve(), elsewhere / f"{tool}.csv", ["osc.x0", "amp.y"], interval_ticks=2
    )
    assert run.ok, run.error
    cols = read_results_csv(elsewhere / f"{tool}.csv")
    t = cols["time"]
    assert t[-1] == pytest.approx(VDP_STOP)
    ref = _vdp_reference(t)
    assert np.max(np.abs(cols["osc.x0"] - ref[0])) < 1e-7  # the oscillator steps at the base step
    n = np.rint(t / VDP_STEP).astype(int)  # base ticks of the rows (every 2nd tick)
    full = _vdp_reference(np.arange(n[-1] + 1) * VDP_STEP)
    # ours and libcosim: the gain samples x0 at the start of its 2-tick step and publishes
    # at its end. Ecos 0.7.2 passes x0 on at every base tick, and this gain's output follows
    # its input at once (feedthrough), so its rows show k x0 of the same tick.
    lag = n if tool == "ecos" else np.maximum(n - 2, 0)
    assert np.max(np.abs(cols["amp.y"] - K * full[0][lag])) < 1e-6
