"""Shared fixtures: the project's FMUs built once per test session."""

from __future__ import annotations

import fcntl
import os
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
    BUILD.mkdir(parents=True, exist_ok=True)
    # one build per test session, also with pytest-xdist workers (they share the run id)
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    with open(BUILD / ".test-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        marker = BUILD / f".built-{run}"
        if run is None or not marker.exists():
            for old in BUILD.glob(".built-*"):
                old.unlink(missing_ok=True)
            subprocess.run(
                [sys.executable, "-m", "crane_cosim.fmus.build", str(BUILD)],
                cwd=ROOT,
                check=True,
                capture_output=True,
                timeout=600,
            )
            marker.touch()
    for n in NAMES:
        assert (BUILD / f"{n}.fmu").is_file()
    return BUILD
