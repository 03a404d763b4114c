"""Shared fixtures: the project's FMUs built once per test session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "fmus" / "build"
NAMES = ("CranePlant", "UltrasonicSensor", "PathPlanner", "AntiSwayController")


@pytest.fixture(scope="session")
def built_fmus() -> Path:
    """Build the four FMUs into ``fmus/build`` (where the scenarios point), in a subprocess.

    Builds are deterministic, so rebuilding over an existing build is harmless.
    """
    subprocess.run(
        [sys.executable, "-m", "crane_cosim.fmus.build", str(BUILD)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=300,
    )
    for n in NAMES:
        assert (BUILD / f"{n}.fmu").is_file()
    return BUILD
