"""Where the shipped scenarios and the FMUs built on first use live.

Two cases:

* **Source checkout** (``pyproject.toml`` beside the packages): the scenarios
  are ``scenarios/`` and the FMUs are built into ``fmus/build/``, so the
  scenarios' relative sources ``../../fmus/build/*.fmu`` resolve as they are.
* **Installed package** (a wheel): the scenarios ship as package data
  (``crane_cosim/app/_scenarios``, read through :mod:`importlib.resources`). On first use
  they are copied into the user cache folder
  ``$XDG_CACHE_HOME/crane-cosim/<version>-<hash>/scenarios/`` (default
  ``~/.cache``), and the FMUs are built into ``.../<version>-<hash>/fmus/build/``
  beside them: the same relative layout, so the SSDs need no change. ``<hash>``
  covers the installed sources of ``master``, ``fmus`` and ``crane_components``
  and the scenarios, so a new installation never reuses stale FMUs.
  ``CRANE_COSIM_CACHE`` overrides the cache folder.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import os
import shutil
import tempfile
from functools import cache
from importlib.resources.abc import Traversable
from pathlib import Path

import crane_cosim.master

__all__ = [
    "DEFAULT_SCENARIO_NAME",
    "ROOT",
    "build_dir",
    "cache_dir",
    "find_scenario",
    "find_shipped_file",
    "is_source_checkout",
    "scenario_dir",
    "shipped_scenario",
]

#: Folder holding the packages (the repository root in a source checkout).
ROOT = Path(crane_cosim.master.__file__).resolve().parents[1]
#: The scenario ``crane-cosim run`` runs without an argument.
DEFAULT_SCENARIO_NAME = "paper_2dof_case2"
#: Folder of the scenarios inside the ``crane_cosim.app`` package of a wheel.
PACKAGED = "_scenarios"
_PACKAGES = ("app", "master", "fmus", "crane_components")


def is_source_checkout() -> bool:
    """True when running from the repository (``pyproject.toml`` and ``scenarios/`` at ROOT)."""
    return (ROOT / "pyproject.toml").is_file() and (ROOT / "scenarios").is_dir()


def _packaged() -> Traversable:
    return importlib.resources.files("crane_cosim.app") / PACKAGED


@cache
def _install_hash() -> str:
    """12 hex digits over the installed sources and the packaged scenarios."""
    h = hashlib.sha256()
    for pkg in _PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*")):
            if f.is_file() and f.suffix in (".py", ".c", ".h", ".md", ".json", ".ssd", ".toml"):
                h.update(str(f.relative_to(ROOT)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


def cache_dir() -> Path:
    """The user cache folder of this installation (not created).

    ``$CRANE_COSIM_CACHE``, else ``$XDG_CACHE_HOME/crane-cosim/<version>-<hash>``
    (``~/.cache`` when ``XDG_CACHE_HOME`` is unset).
    """
    explicit = os.environ.get("CRANE_COSIM_CACHE")
    if explicit:
        return Path(explicit)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "crane-cosim" / _installation_tag()


def _installation_tag() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("crane-cosim")
    except PackageNotFoundError:
        ver = "0"
    return f"{ver}-{_install_hash()}"


def fresh_cache() -> Path:
    """The cache folder, cleared of scenarios and FMUs that another installation left there.

    The default folder is named after the installation already; a folder set by
    ``CRANE_COSIM_CACHE`` is not, so the installation's ``<version>-<hash>`` is
    written into ``installation.txt`` there, and the copied scenarios and the
    built FMUs of a different one are removed (then copied and built again).
    """
    root = cache_dir()
    stamp = root / "installation.txt"
    tag = _installation_tag()
    try:
        old = stamp.read_text(encoding="utf-8").strip()
    except OSError:
        old = None
    if old != tag:
        for sub in ("scenarios", "fmus"):
            shutil.rmtree(root / sub, ignore_errors=True)
        root.mkdir(parents=True, exist_ok=True)
        tmp = root / f".installation.{os.getpid()}.txt"
        tmp.write_text(tag + "\n", encoding="utf-8")
        os.replace(tmp, stamp)
    return root


def build_dir() -> Path:
    """Where our FMUs are built on first use: ``fmus/build`` or the cache's ``fmus/build``."""
    if is_source_checkout():
        return ROOT / "fmus" / "build"
    return fresh_cache() / "fmus" / "build"


def _copy_tree(src: Traversable, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for item in src.iterdir():
        if item.name == "__pycache__":
            continue
        if item.is_dir():
            _copy_tree(item, dst / item.name)
        else:
            (dst / item.name).write_bytes(item.read_bytes())


def scenario_dir() -> Path:
    """The folder of the shipped scenarios (in a wheel: copied into the cache on first use).

    Raises
    ------
    FileNotFoundError
        An installed package without its scenarios (a broken installation).
    """
    if is_source_checkout():
        return ROOT / "scenarios"
    target = fresh_cache() / "scenarios"
    if target.is_dir():
        return target
    src = _packaged()
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: the package holds no scenarios (reinstall crane-cosim)")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".scenarios-", dir=target.parent))
    try:
        _copy_tree(src, tmp)
        try:
            tmp.rename(target)  # atomic: a concurrent first run may have won
        except OSError:
            if not target.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def shipped_scenario(name: str | None = None) -> Path:
    """The folder of the shipped scenario ``name`` (default :data:`DEFAULT_SCENARIO_NAME`)."""
    return scenario_dir() / (name or DEFAULT_SCENARIO_NAME)


def find_scenario(path: str | os.PathLike[str] | None) -> Path:
    """The scenario a user means: ``path`` if it exists, else a shipped scenario of that name.

    None: the default scenario. A bare name that is no file or folder here but
    the name of a shipped scenario (``paper_2dof_case1``) means that scenario,
    from any folder. Anything else is returned unchanged (and refused later
    as missing).
    """
    if path is None:
        return shipped_scenario()
    p = Path(path)
    if p.exists() or len(p.parts) != 1:
        return p
    try:
        shipped = scenario_dir() / p.name
    except FileNotFoundError:
        return p
    return shipped if (shipped / "SystemStructure.ssd").is_file() else p


def find_shipped_file(path: str | os.PathLike[str], kind: str) -> Path:
    """The layout or sweep file a user means: ``path`` if it exists, else a shipped one.

    Parameters
    ----------
    path
        What the user typed. When it names no file here, a shipped file of
        that name is meant, from any folder: ``zigzag``, ``zigzag.toml``,
        ``layouts/zigzag.toml`` or the README's ``scenarios/layouts/zigzag.toml``
        (``kind = "layouts"``) all mean the shipped ``zigzag.toml``.
    kind
        The shipped folder: ``"layouts"`` or ``"sweeps"``.

    Returns
    -------
    Path
        The shipped file, or ``path`` unchanged (refused later as missing).
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    parts = p.parts
    if parts[:1] == ("scenarios",):
        parts = parts[1:]
    if parts[:1] == (kind,):
        parts = parts[1:]
    if len(parts) != 1:
        return p
    try:
        folder = scenario_dir() / kind
    except FileNotFoundError:
        return p
    for name in (parts[0], parts[0] + ".toml"):
        if (folder / name).is_file():
            return folder / name
    return p
