"""Block contracts: generated files up to date, and each deviation of a modified FMU.

Modified FMUs are copies of our built FMUs with ``modelDescription.xml``
rewritten (tests/fmu_helpers/rewrite.py).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from crane_cosim.fmus.build import ADAPTERS
from crane_cosim.fmus.contracts import CONTRACT_DIR, render
from crane_cosim.master.contracts import check_fmu, check_swaps, load_contract, validate_against
from crane_cosim.master.errors import EXIT_NO_SUCCESS, ValidationError
from crane_cosim.master.ssp import load_system, open_system
from crane_cosim.master.units import UnitMeaning, unit_difference

from tests.fmu_helpers.rewrite import (
    make_local,
    remove_variables,
    rename_unit,
    rewrite_fmu,
    set_type,
    set_unit,
)
from tests.helpers import ROOT, SCENARIO, cli

PAPER = ("paper_2dof_case1", "paper_2dof_case2", "paper_feedforward")
REFERENCE = ("x_r", "y_r", "z_r", "vx_r", "vy_r")


def _by_name(block: str) -> dict[str, dict]:
    return {v["name"]: v for v in load_contract(block, CONTRACT_DIR)["variables"]}


def _levels(devs) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for d in devs:
        out.setdefault(d.level, set()).add(d.variable)
    return out


# ---------------------------------------------------------------- the contract files
@pytest.mark.parametrize("block", list(ADAPTERS))
def test_committed_contract_is_up_to_date(block: str) -> None:
    path = CONTRACT_DIR / f"{block}.json"
    assert path.read_text(encoding="utf-8") == render(block), (
        "run: python -m crane_cosim.fmus.contracts"
    )


def test_contract_states_every_field_and_si_base_units() -> None:
    v = _by_name("AntiSwayController")
    assert v["u_x"]["unit"] == {
        "name": "V",
        "base": {"kg": 1, "m": 2, "s": -3, "A": -1},
        "factor": 1.0,
        "offset": 0.0,
    }
    for entry in v.values():
        assert set(entry) >= {"name", "required", "causality", "variability", "type", "unit"}
        assert {"start", "range", "description"} <= set(entry)
        assert entry["description"]
    assert all(not v[n]["required"] and v[n]["if_missing"] for n in REFERENCE)


def test_paper_scenarios_need_only_required_variables() -> None:
    """Whatever a paper scenario connects or sets is required in the block's contract."""
    needed: dict[str, set[str]] = {b: {"status"} if b == "PathPlanner" else set() for b in ADAPTERS}
    for name in PAPER:
        with load_system(ROOT / "scenarios" / name) as loaded:
            spec = loaded.spec
        block_of = {c.name: Path(c.fmu).stem for c in spec.components}  # the FMU it runs
        for c in spec.components:
            needed[block_of[c.name]].update(c.parameters)
        for k in spec.connections:
            needed[block_of[k.start_component]].add(k.start_variable)
            needed[block_of[k.end_component]].add(k.end_variable)
    for block, names in needed.items():
        v = _by_name(block)
        assert {n for n in names if not v[n]["required"]} == set(), block


# ---------------------------------------------------------------- units by meaning
def test_unit_meaning_compares_base_units_factor_offset() -> None:
    ms = {"m/s": UnitMeaning((0, 1, -1, 0, 0, 0, 0, 0))}
    ms2 = {"m.s-1": UnitMeaning((0, 1, -1, 0, 0, 0, 0, 0))}
    mm = {"mm/s": UnitMeaning((0, 1, -1, 0, 0, 0, 0, 0), factor=0.001)}
    assert unit_difference("m/s", ms, "m.s-1", ms2) is None
    assert "factor 0.001" in unit_difference("mm/s", mm, "m/s", ms)
    assert unit_difference("m", {}, "m", {}) is None  # same spelling, no definitions
    assert unit_difference("m", {}, "metre", {}) is not None


# ---------------------------------------------------------------- each deviation
def test_our_fmus_meet_their_contracts(built_fmus: Path) -> None:
    for block in ADAPTERS:
        assert check_fmu(built_fmus / f"{block}.fmu", load_contract(block, CONTRACT_DIR)) == []


def test_other_block_is_refused_naming_variables(built_fmus: Path) -> None:
    lines, refused = validate_against(
        built_fmus / "CranePlant.fmu", "AntiSwayController", CONTRACT_DIR
    )
    assert refused > 0
    assert any("'x_n'" in line and "refused" in line and "missing" in line for line in lines)


def test_unit_spelling_is_accepted_by_contract_and_swap(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "AntiSwayController.fmu", tmp_path / "c.fmu", rename_unit("m/s", "m.s-1")
    )
    assert check_fmu(fmu, load_contract("AntiSwayController", CONTRACT_DIR)) == []
    with open_system(SCENARIO, swaps=[f"controller={fmu}"]) as loaded:  # plant says m/s
        assert loaded.spec.component("controller").fmu == fmu


def test_unit_factor_is_refused_not_converted(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "AntiSwayController.fmu",
        tmp_path / "c.fmu",
        set_unit("x_t", "mm", {"m": "1", "factor": "0.001"}),
    )
    devs = check_fmu(fmu, load_contract("AntiSwayController", CONTRACT_DIR))
    assert [(d.level, d.variable) for d in devs] == [("refused", "x_t")]
    assert "factor 0.001" in devs[0].text and "does not convert" in devs[0].text
    with load_system(SCENARIO) as loaded:
        before = loaded.spec
    with pytest.raises(ValidationError, match="x_t"):
        check_swaps(before, [f"controller={fmu}"], CONTRACT_DIR)
    with pytest.raises(ValidationError, match="unit mismatch 'm' -> 'mm'"):
        open_system(SCENARIO, swaps=[f"controller={fmu}"]).close()


def test_wrong_type_is_refused(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "CranePlant.fmu", tmp_path / "p.fmu", set_type("alpha", "Integer")
    )
    devs = check_fmu(fmu, load_contract("CranePlant", CONTRACT_DIR))
    assert _levels(devs) == {"refused": {"alpha"}}
    assert "type Integer, the contract needs Real" in devs[0].text


def test_missing_required_is_refused(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "CranePlant.fmu", tmp_path / "p.fmu", remove_variables("beta", "x0")
    )
    devs = check_fmu(fmu, load_contract("CranePlant", CONTRACT_DIR))
    assert _levels(devs) == {"refused": {"beta", "x0"}}


def test_missing_or_local_optional_outputs_are_reported(tmp_path: Path, built_fmus: Path) -> None:
    src = built_fmus / "AntiSwayController.fmu"
    contract = load_contract("AntiSwayController", CONTRACT_DIR)
    gone = rewrite_fmu(src, tmp_path / "gone.fmu", remove_variables(*REFERENCE))
    local = rewrite_fmu(src, tmp_path / "local.fmu", make_local(*REFERENCE))
    for fmu in (gone, local):
        devs = check_fmu(fmu, contract)
        assert _levels(devs) == {"reported": set(REFERENCE)}
    assert all(
        "'local'" in d.text and "treated as missing" in d.text for d in check_fmu(local, contract)
    )


def test_optional_parameter_default_and_variability_are_reported(
    tmp_path: Path, built_fmus: Path
) -> None:
    def edit(root) -> None:
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") == "shaper":
                sv.set("variability", "tunable")
                sv[0].set("start", "2")

    fmu = rewrite_fmu(built_fmus / "AntiSwayController.fmu", tmp_path / "c.fmu", edit)
    devs = check_fmu(fmu, load_contract("AntiSwayController", CONTRACT_DIR))
    assert [(d.level, d.variable) for d in devs] == [("reported", "shaper")] * 2


# ---------------------------------------------------------------- command line
def _run_swapped(fmu: Path, out: Path, stop: str) -> subprocess.CompletedProcess:
    args = ["--out", str(out), "--stop-time", stop, "--quiet", "--no-plots"]
    return cli("run", str(SCENARIO), "--swap", f"controller={fmu}", *args)


def test_validate_against_lists_every_deviation(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "AntiSwayController.fmu",
        tmp_path / "c.fmu",
        remove_variables("u_z", *REFERENCE),
        set_type("mode", "Boolean"),
    )
    r = cli("validate", str(fmu), "--against", "AntiSwayController")
    lines = r.stdout.splitlines()
    assert r.returncode == 2, r.stdout + r.stderr
    assert sum(": refused: " in line for line in lines) == 2
    assert sum(": reported: " in line for line in lines) == len(REFERENCE)
    r = cli("validate", str(built_fmus / "CranePlant.fmu"), "--against", "NoSuchBlock")
    assert r.returncode == 2 and "no such block" in r.stderr and "Traceback" not in r.stderr


def test_swap_refuses_wrong_type_before_the_run(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "AntiSwayController.fmu", tmp_path / "c.fmu", set_type("x_r", "Integer")
    )
    out = tmp_path / "run"
    r = _run_swapped(fmu, out, "0.2")
    assert r.returncode == 2, r.stderr
    assert "refused: variable 'x_r': type Integer" in r.stderr
    assert not (out / "results.csv").exists()


def test_swap_without_reference_outputs_runs_and_reports(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "AntiSwayController.fmu", tmp_path / "c.fmu", make_local(*REFERENCE)
    )
    out = tmp_path / "run"
    r = _run_swapped(fmu, out, "0.3")
    assert r.returncode == EXIT_NO_SUCCESS, r.stderr  # ran to the end; 0.3 s cannot reach G
    assert r.stderr.count("reported: variable") == len(REFERENCE)
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["contract_deviations"]) == len(REFERENCE)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert "controller.u_x" in header and "controller.x_r" not in header


def test_fmi3_fmus_meet_the_same_contracts(tmp_path: Path) -> None:
    """The check reads FMPy's model description: FMI 3.0 (Float64, Int32) passes as well."""
    pytest.importorskip("pythonfmu3")
    from crane_cosim.fmus.build import build_all

    for fmu in build_all(tmp_path, names=["AntiSwayController", "PathPlanner"], fmi=3):
        assert check_fmu(fmu, load_contract(fmu.stem, CONTRACT_DIR)) == []
    bad = rewrite_fmu(
        tmp_path / "AntiSwayController.fmu", tmp_path / "bad.fmu", remove_variables("u_x")
    )
    devs = check_fmu(bad, load_contract("AntiSwayController", CONTRACT_DIR))
    assert [(d.level, d.variable) for d in devs] == [("refused", "u_x")]


def test_contract_by_path_and_narrow_range_reported(tmp_path: Path, built_fmus: Path) -> None:
    def edit(root) -> None:
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") == "alpha":
                sv[0].set("min", "-0.1")
                sv[0].set("max", "0.1")

    fmu = rewrite_fmu(built_fmus / "CranePlant.fmu", tmp_path / "p.fmu", edit)
    lines, refused = validate_against(fmu, CONTRACT_DIR / "CranePlant.json")
    assert refused == 0 and len(lines) == 1
    assert "reported: variable 'alpha': declares range [-0.1, 0.1], narrower" in lines[0]


def test_the_generic_master_ships_no_block_contract(tmp_path: Path) -> None:
    """Without the application's contract folder a block name is refused in one line."""
    from crane_cosim.master.errors import ConfigError

    with pytest.raises(ConfigError, match="not a contract file"):
        load_contract("CranePlant")
    from crane_cosim.master.system import SystemSpec

    assert check_swaps(SystemSpec(name="empty", components=(), connections=()), [], None) == []
