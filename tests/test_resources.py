"""Where scenarios and built FMUs live: the source checkout and an installed package.

The installed case is simulated here (fast): ``is_source_checkout`` is False
and the packaged scenarios are read from ``scenarios/``; ``tests/test_wheel.py``
checks the real wheel.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from crane_cosim.master.ssp import load_system

from crane_cosim.app import resources
from crane_cosim.app.resources import (
    ROOT,
    build_dir,
    cache_dir,
    find_scenario,
    is_source_checkout,
    scenario_dir,
)


def test_source_checkout_keeps_the_repository_folders() -> None:
    assert is_source_checkout()
    assert scenario_dir() == ROOT / "scenarios"
    assert build_dir() == ROOT / "fmus" / "build"
    assert find_scenario(None) == ROOT / "scenarios" / "paper_2dof_case2"


@pytest.fixture
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cache = tmp_path / "cache"
    monkeypatch.setenv("CRANE_COSIM_CACHE", str(cache))
    monkeypatch.setattr(resources, "is_source_checkout", lambda: False)
    monkeypatch.setattr(resources, "_packaged", lambda: ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    return cache


def test_installed_scenarios_are_copied_beside_the_fmu_cache(installed: Path) -> None:
    assert cache_dir() == installed
    folder = find_scenario("paper_2dof_case1")  # a shipped name, from any folder
    assert folder == installed / "scenarios" / "paper_2dof_case1"
    ssd = (folder / "SystemStructure.ssd").read_bytes()
    assert ssd == (ROOT / "scenarios" / "paper_2dof_case1" / "SystemStructure.ssd").read_bytes()
    with load_system(folder) as loaded:  # the relative sources land in the cache's build folder
        assert {c.fmu.parent for c in loaded.spec.components} == {build_dir()}
    assert build_dir() == installed / "fmus" / "build"
    assert find_scenario("no_such_scenario") == Path("no_such_scenario")


def test_a_set_cache_folder_forgets_another_installations_files(installed: Path) -> None:
    """CRANE_COSIM_CACHE names one folder for every version: a new installation clears it."""
    old_fmu = installed / "fmus" / "build" / "CranePlant.fmu"
    old_ssd = installed / "scenarios" / "paper_2dof_case2" / "SystemStructure.ssd"
    for f in (old_fmu, old_ssd):
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text("from an older installation")
    (installed / "installation.txt").write_text("0.0.1-000000000000\n")
    assert build_dir() == installed / "fmus" / "build"
    assert not old_fmu.exists() and not old_ssd.exists()
    tag = (installed / "installation.txt").read_text().strip()
    assert tag.endswith(resources._install_hash())
    fresh = find_scenario("paper_2dof_case2") / "SystemStructure.ssd"
    shipped = ROOT / "scenarios" / "paper_2dof_case2" / "SystemStructure.ssd"
    assert fresh.read_bytes() == shipped.read_bytes()
    old_fmu.parent.mkdir(parents=True, exist_ok=True)
    old_fmu.write_text("built by this installation")  # same installation: kept
    build_dir()
    assert old_fmu.read_text() == "built by this installation"


def test_installed_build_goes_to_the_cache(installed: Path, monkeypatch: pytest.MonkeyPatch):
    import crane_cosim.fmus.build

    from crane_cosim.app.cli import main

    seen: list[tuple[Path | None, int]] = []
    def fake_build_all(out: Path | None, fmi: int = 2) -> list[Path]:
        seen.append((out, fmi))
        return []

    monkeypatch.setattr(crane_cosim.fmus.build, "build_all", fake_build_all)
    assert main(["build"]) == 0
    assert main(["build", "--fmi", "3"]) == 0
    assert seen == [(installed / "fmus" / "build", 2), (installed / "fmus" / "build" / "fmi3", 3)]


def test_cache_key_names_version_and_sources(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CRANE_COSIM_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "/somewhere")
    d = cache_dir()
    assert d.parent == Path("/somewhere/crane-cosim")
    version, digest = d.name.rsplit("-", 1)
    assert version and len(digest) == 12 and int(digest, 16) >= 0


def test_installed_layout_and_sweep_files_by_name(installed: Path) -> None:
    from crane_cosim.app.resources import find_shipped_file

    shipped = installed / "scenarios" / "layouts" / "zigzag.toml"
    for typed in ("zigzag", "zigzag.toml", "layouts/zigzag.toml", "scenarios/layouts/zigzag.toml"):
        assert find_shipped_file(typed, "layouts") == shipped, typed
    assert shipped.read_bytes() == (ROOT / "scenarios" / "layouts" / "zigzag.toml").read_bytes()
    assert find_shipped_file("quick", "sweeps") == installed / "scenarios" / "sweeps" / "quick.toml"
    assert find_shipped_file("no_such", "layouts") == Path("no_such")
    assert find_shipped_file("zigzag", "sweeps") == Path("zigzag")  # not a sweep
    Path("zigzag.toml").write_text("# the user's own file wins\n")
    assert find_shipped_file("zigzag.toml", "layouts") == Path("zigzag.toml")


def test_installed_layout_check_by_name(installed: Path, capsys: pytest.CaptureFixture) -> None:
    from crane_cosim.app.cli import main

    assert main(["layout", "check", "zigzag"]) == 0
    assert "feasible" in capsys.readouterr().out


def test_sweep_without_the_sweep_extra_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import importlib.util

    from crane_cosim.app.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a)
    )
    assert main(["sweep", str(ROOT / "scenarios" / "sweeps" / "quick.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "crane-cosim sweep: error: Python package 'distributed' not installed "
        "(pip install crane-cosim[sweep])"
    ]
