"""Conformance kits: our FMUs and the native ones pass; flipped swing signs fail, named."""

from __future__ import annotations

from pathlib import Path

import pytest
from crane_cosim.fmus.build import ADAPTERS
from crane_cosim.master.errors import ConfigError

from crane_cosim.app.conformance import run_conformance
from tests.fmu_helpers.rewrite import (
    FLIP_CONTROLLER_SWING,
    FLIP_PLANT_SWING,
    offset_outputs,
    patch_python_fmu,
    remove_variables,
    rewrite_fmu,
)
from tests.test_cli import cli

SWING = {"alpha", "beta", "dalpha", "dbeta"}


def _failed(report) -> set[str]:
    return {c.signal for c in report.checks if not c.passed}


@pytest.mark.parametrize("block", list(ADAPTERS))
def test_our_fmus_pass(block: str, built_fmus: Path) -> None:
    report = run_conformance(block, built_fmus / f"{block}.fmu")
    assert report.passed, "\n".join(report.lines())
    assert report.lines()[-1].startswith(f"PASS {block}")


def test_native_plant_and_controller_pass(native_fmus: dict[str, Path]) -> None:
    for block, fmu in (
        ("CranePlant", native_fmus["plant"]),
        ("AntiSwayController", native_fmus["controller"]),
    ):
        report = run_conformance(block, fmu)
        assert report.passed, "\n".join(report.lines())


def test_flipped_plant_swing_fails_naming_it(tmp_path: Path, built_fmus: Path) -> None:
    fmu = patch_python_fmu(
        built_fmus / "CranePlant.fmu", tmp_path / "flip.fmu", "flip", FLIP_PLANT_SWING
    )
    r = cli("conformance", "CranePlant", str(fmu))
    assert r.returncode == 1, r.stdout + r.stderr
    last = r.stdout.splitlines()[-1]
    assert last == "FAIL CranePlant flip.fmu: differs in alpha, beta, dalpha, dbeta"
    fails = [line for line in r.stdout.splitlines() if line.startswith("FAIL ") and ": " in line]
    assert all("sign flipped" in line for line in fails[:-1])


def test_flipped_controller_swing_fails_in_the_probe(tmp_path: Path, built_fmus: Path) -> None:
    fmu = patch_python_fmu(
        built_fmus / "AntiSwayController.fmu", tmp_path / "flip.fmu", "flip", FLIP_CONTROLLER_SWING
    )
    report = run_conformance("AntiSwayController", fmu)
    assert not report.passed
    probe = [c for c in report.checks if c.case.startswith("swing probe")]
    assert probe and all(not c.passed and "sign flipped" in c.note for c in probe)
    assert {"alpha", "beta"} <= _failed(report)  # the closed loop swings


def test_contract_refusal_stops_the_kit(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "UltrasonicSensor.fmu", tmp_path / "s.fmu", remove_variables("r[4]")
    )
    report = run_conformance("UltrasonicSensor", fmu)
    assert not report.passed and not report.checks
    assert "'r[4]'" in report.problems[0]
    assert report.lines()[-1].endswith("differs in the contract")


def test_planner_kit_needs_known_map(tmp_path: Path, built_fmus: Path) -> None:
    fmu = rewrite_fmu(
        built_fmus / "PathPlanner.fmu", tmp_path / "p.fmu", remove_variables("known_map")
    )
    report = run_conformance("PathPlanner", fmu)
    assert not report.passed and not report.checks
    assert report.problems == [
        f"{fmu}: the PathPlanner kit needs the optional variable 'known_map'"
    ]


def test_unknown_block_or_file(built_fmus: Path) -> None:
    with pytest.raises(ConfigError, match="no such block"):
        run_conformance("Crane", built_fmus / "CranePlant.fmu")
    with pytest.raises(ConfigError, match="no such file"):
        run_conformance("CranePlant", built_fmus / "nope.fmu")


@pytest.mark.parametrize(
    ("block", "names", "offset", "fails"),
    [
        ("UltrasonicSensor", ("r[2]", "r[6]"), 0.01, {"r[2]", "r[6]"}),
        ("PathPlanner", ("y_n",), 0.02, {"route"}),
    ],
)
def test_sensor_and_planner_kits_see_an_offset(
    block: str, names: tuple, offset: float, fails: set, tmp_path: Path, built_fmus: Path
) -> None:
    fmu = patch_python_fmu(
        built_fmus / f"{block}.fmu",
        tmp_path / "off.fmu",
        "off",
        offset_outputs(block, names, offset),
    )
    report = run_conformance(block, fmu)
    assert not report.passed
    assert fails <= _failed(report)
    if block == "UltrasonicSensor":
        assert _failed(report) == fails
        worst = {c.signal: c.worst for c in report.checks}
        assert all(worst[n] == pytest.approx(offset) for n in names)
