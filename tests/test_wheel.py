"""The installed wheel works outside the repository: ``run`` (default scenario) and ``export``.

The wheel is built from a copy of the working tree (pip, PEP 517 build
isolation: the build backend comes from the package index as a user gets it),
installed into a fresh virtual environment, and run from a folder outside the
repository with ``PYTHONPATH`` unset, so every import comes from the wheel. The
dependencies are not reinstalled: the fresh environment sees this
environment's site-packages through a ``.pth`` line (which, unlike a site
folder, does not load this environment's editable install of the project).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from crane_cosim.master.errors import EXIT_NO_SUCCESS, EXIT_OK

ROOT = Path(__file__).resolve().parents[1]
SKIP_PARTS = {".git", ".venv", "build", "results", "__pycache__", ".pytest_cache", ".ruff_cache"}

pytestmark = pytest.mark.slow


def _copy_tree(dst: Path) -> Path:
    """Copy the working tree without build outputs, caches and virtual environments."""

    def ignore(folder: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n in SKIP_PARTS or n.endswith(".egg-info")}
        if Path(folder).resolve() == ROOT / "fmus":
            skip.add("build")
        return skip

    shutil.copytree(ROOT, dst, ignore=ignore)
    return dst


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 300) -> tuple[int, str]:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    return proc.returncode, proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    """``(venv bin folder, environment, a working folder outside the repository)``."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_tree(tmp / "src")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code, log = _run(
        [sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", str(tmp / "dist"), "."],
        src,
        env,
    )
    if code != 0 and ("No matching distribution" in log or "Could not find a version" in log):
        pytest.skip("building needs setuptools>=77 from the package index, which is unreachable")
    assert code == 0, log[-3000:]
    assert "deprecat" not in log.lower(), [ln for ln in log.splitlines() if "eprecat" in ln]
    wheel = next((tmp / "dist").glob("crane_cosim-*.whl"))
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    assert "crane_cosim/app/_scenarios/paper_2dof_case2/SystemStructure.ssd" in names
    assert not any(n.endswith(".fmu") for n in names)

    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(purelib, "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    code, log = _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
         str(wheel)],
        tmp,
        env,
    )  # fmt: skip
    assert code == 0, log[-3000:]
    work = tmp / "elsewhere"
    work.mkdir()
    env = {**env, "XDG_CACHE_HOME": str(tmp / "cache"), "MPLBACKEND": "Agg"}
    env.pop("CRANE_COSIM_CACHE", None)
    return venv / "bin", env, work


def test_imports_come_from_the_wheel(installed: tuple[Path, dict[str, str], Path]) -> None:
    """The wheel installs one top-level name, ``crane_cosim``; ``master`` and ``fmus`` stay free."""
    bindir, env, work = installed
    code, out = _run(
        [str(bindir / "python"), "-c",
         "import importlib.util as u, crane_cosim.master as m, crane_cosim.fmus;"
         "print(m.__file__);"
         "print([u.find_spec(n) for n in ('master', 'fmus', 'crane_components')])"],
        work,
        env,
    )  # fmt: skip
    assert code == 0, out
    first, second = out.strip().splitlines()[-2:]
    assert first.startswith(str(bindir.parent)) and "crane_cosim/master" in first, out
    assert second == "[None, None, None]", out


def test_run_default_scenario_and_export(installed: tuple[Path, dict[str, str], Path]) -> None:
    bindir, env, work = installed
    cli = str(bindir / "crane-cosim")
    code, out = _run([cli, "run", "--stop-time", "2", "--quiet", "--no-plots"], work, env)
    assert code in (EXIT_OK, EXIT_NO_SUCCESS), out  # 3: the goal is not reached in 2 s
    summary = json.loads((work / "results" / "paper_2dof_case2" / "summary.json").read_text())
    assert summary["ended"] == "completed" and summary["system_kind"] == "crane"
    assert summary["sim_time_s"] == pytest.approx(2.0)
    cache = Path(env["XDG_CACHE_HOME"]) / "crane-cosim"
    built = sorted(p.name for p in cache.glob("*/fmus/build/*.fmu"))
    assert built == sorted(
        f"{n}.fmu" for n in ("AntiSwayController", "CranePlant", "PathPlanner", "UltrasonicSensor")
    )

    code, out = _run(
        [cli, "export", "paper_2dof_case2", "case2.ssp", "--stop-time", "1"], work, env
    )
    assert code == EXIT_OK, out
    with zipfile.ZipFile(work / "case2.ssp") as zf:
        names = set(zf.namelist())
        ssd = zf.read("SystemStructure.ssd").decode()
    assert "resources/CranePlant.fmu" in names and 'source="resources/CranePlant.fmu"' in ssd
    assert "../" not in ssd
    other = work / "colleague"
    other.mkdir()
    shutil.move(work / "case2.ssp", other / "case2.ssp")
    code, out = _run([cli, "run", "case2.ssp", "--quiet", "--no-plots"], other, env)
    assert code in (EXIT_OK, EXIT_NO_SUCCESS), out
    s2 = json.loads((other / "results" / "case2" / "summary.json").read_text())
    assert s2["ended"] == "completed" and s2["sim_time_s"] == pytest.approx(1.0)

    code, out = _run([cli, "layout", "check", "zigzag"], other, env)  # a shipped layout by name
    assert code == EXIT_OK and "feasible" in out, out
