"""Shared fixtures: the project's FMUs built once per test session.

The suite runs in pytest-xdist workers (``scripts/test.sh``: ``-n 2 --dist loadfile``).
Anything written into the repository (the FMU build folders the scenarios point at)
is built once per run under a file lock (:func:`build_once`); everything else a
test writes goes to its own ``tmp_path``.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILD = ROOT / "fmus" / "build"
NAMES = ("CranePlant", "UltrasonicSensor", "PathPlanner", "AntiSwayController")
CLI = Path(sys.executable).with_name("crane-cosim")


def cli_command(*args: str) -> list[str]:
    """``crane-cosim ARGS`` (the console script, else ``python -m crane_cosim.app.cli``)."""
    if CLI.exists():
        return [str(CLI), *args]
    return [sys.executable, "-m", "crane_cosim.app.cli", *args]


def build_once(folder: Path, command: list[str]) -> subprocess.CompletedProcess | None:
    """Run ``command`` (a build into ``folder``) once per test run, also across xdist workers.

    A file lock in ``folder`` serialises the workers; a marker named by the run id
    (shared by all workers of one run) says the build is done. Builds are
    deterministic, so rebuilding over an existing build is harmless.

    Returns
    -------
    subprocess.CompletedProcess or None
        The finished build (its exit code checked), or None if another worker built it.
    """
    folder.mkdir(parents=True, exist_ok=True)
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    with open(folder / ".test-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        marker = folder / f".built-{run}"
        if run is not None and marker.exists():
            return None
        for old in folder.glob(".built-*"):
            old.unlink(missing_ok=True)
        done = subprocess.run(
            command, cwd=ROOT, capture_output=True, text=True, timeout=600, check=False
        )
        assert done.returncode == 0, done.stdout + done.stderr
        marker.touch()
        return done


@pytest.fixture(scope="session")
def built_fmus() -> Path:
    """Build the four FMUs into ``fmus/build`` (where the scenarios point) with
    ``crane-cosim build``, in a subprocess, once per run: the exit code and the four
    archives are checked here (the paper experiment relies on this build)."""
    done = build_once(BUILD, cli_command("build", "--out", str(BUILD)))
    for n in NAMES:
        assert (BUILD / f"{n}.fmu").is_file()
        if done is not None:
            assert str(BUILD / f"{n}.fmu") in done.stdout  # build prints what it wrote
    return BUILD


@pytest.fixture(scope="session")
def fault_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tests' pythonfmu FMU (``tests/fault_fmus/crane_errtest_fault.py``: a gain
    with fault injection), built once per session and worker."""
    from fault_fmus.scenario import build_fault_fmu

    return build_fault_fmu(tmp_path_factory.mktemp("fault_fmu"))


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The native (C) FMUs ``{"plant": ..., "controller": ...}``, built once per session
    and worker (gcc; the test modules that use them skip without it)."""
    from native.build import build_native_controller, build_native_plant

    out = tmp_path_factory.mktemp("native_fmus")
    return {"plant": build_native_plant(out), "controller": build_native_controller(out)}


@pytest.fixture(scope="session")
def build_once_per_run() -> Callable[[Path, list[str]], subprocess.CompletedProcess | None]:
    """:func:`build_once` for test modules (conftest is not imported by name)."""
    return build_once


#: The longest test files, longest first by their test time in a run of the whole
#: suite (junit times, 2026-12-17 17:15, a loaded machine); the paper experiment
#: ahead (its three runs start in parallel), the real-time pacing files last.
#: Under pytest-xdist (``--dist loadfile --no-loadscope-reorder``)
#: files are handed to the workers in collection order, one at a time as a worker
#: frees up: starting with the long ones lets both workers finish together. Only
#: the order changes, never what runs; files not named here keep their order.
LONG_FILES_FIRST = (
    "test_paper_experiment.py",
    "test_native_swaps.py",
    "test_benchmarks.py",
    "test_fuzz.py",
    "test_hostile.py",
    "test_sweep.py",
    "test_fmi3.py",
    "test_fmus.py",
    "test_geometry.py",
    "test_cli.py",
    "test_errors.py",
    "test_crosscheck.py",
    "test_conformance.py",
    "test_wheel.py",
    "test_steered_fan.py",
    "test_warm.py",
    "test_native_controller.py",
    "test_faults.py",
    "test_exit_clean.py",
    "test_physical_faults.py",
    "test_cores_api.py",
    "test_pacing.py",
    "test_route_mode.py",
    "test_fmu_rollback.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist, put the long files first (a stable sort: file order kept)."""
    if "PYTEST_XDIST_WORKER" not in os.environ:  # (set in each xdist worker)
        return
    rank = {name: i for i, name in enumerate(LONG_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
