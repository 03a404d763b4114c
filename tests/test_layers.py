"""The layers of the design, enforced on the import statements of every module.

``crane_components`` (physics and algorithms) imports no FMI library and
nothing above it; ``fmus`` (the adapters) imports no master and no app;
``master`` (the generic SSP/FMI master) imports nothing crane-specific: no
``crane_components``, no ``fmus``, no ``app``. Relative imports are resolved,
imports inside functions count too. The module graph of ``master`` has no
cycle at module level.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: folder -> its import name
PACKAGES = {
    "crane_components": "crane_cosim.crane_components",
    "fmus": "crane_cosim.fmus",
    "master": "crane_cosim.master",
    "crane_cosim/app": "crane_cosim.app",
}
FMI_LIBRARIES = ("fmpy", "pythonfmu", "pythonfmu3", "libcosimpy", "ecospy")
#: package -> import names it must not use (prefixes)
FORBIDDEN = {
    "crane_cosim.crane_components": (
        "crane_cosim.fmus", "crane_cosim.master", "crane_cosim.app", *FMI_LIBRARIES,
    ),
    "crane_cosim.fmus": ("crane_cosim.master", "crane_cosim.app"),
    "crane_cosim.master": ("crane_cosim.crane_components", "crane_cosim.fmus", "crane_cosim.app"),
}  # fmt: skip


def _modules(folder: str) -> dict[str, Path]:
    base = ROOT / folder
    out = {}
    for path in sorted(base.rglob("*.py")):
        if "build" in path.relative_to(base).parts:
            continue
        rel = path.relative_to(base).with_suffix("")
        parts = [p for p in rel.parts if p != "__init__"]
        out[".".join([PACKAGES[folder], *parts])] = path
    return out


def imports_of(module: str, path: Path, top_level_only: bool = False) -> set[str]:
    """Absolute names imported by a module (relative imports resolved)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else ast.walk(tree)
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            names.add(mod)
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


def _violations(package: str) -> list[str]:
    folder = next(f for f, name in PACKAGES.items() if name == package)
    bad = []
    for module, path in _modules(folder).items():
        for name in sorted(imports_of(module, path)):
            for prefix in FORBIDDEN[package]:
                if name == prefix or name.startswith(prefix + "."):
                    bad.append(f"{path.relative_to(ROOT)}: imports {name}")
    return bad


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_runs_down_the_layers(package: str) -> None:
    assert _violations(package) == []


def test_the_check_sees_a_forbidden_import(tmp_path: Path) -> None:
    """The checker itself: a crafted master module that imports crane code is caught."""
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from ..app.summary import x\n    import crane_cosim.fmus.build\n")
    names = imports_of("crane_cosim.master.bad", f)
    assert "crane_cosim.app.summary" in names and "crane_cosim.fmus.build" in names


def test_master_has_no_import_cycle_at_module_level() -> None:
    mods = _modules("master")
    graph = {
        m: {n for n in imports_of(m, p, top_level_only=True) if n in mods and n != m}
        for m, p in mods.items()
    }
    done: set[str] = set()

    def visit(m: str, stack: list[str]) -> None:
        if m in stack:
            raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(m):], m]))
        if m in done:
            return
        for n in sorted(graph[m]):
            visit(n, [*stack, m])
        done.add(m)

    for m in sorted(graph):
        visit(m, [])


def test_every_package_folder_is_listed_for_the_wheel() -> None:
    """``pyproject.toml`` lists the packages explicitly (the folders are mapped): none forgotten."""
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {"crane_cosim"}
    for folder, name in PACKAGES.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            if "build" not in rel.parts:
                found.add(".".join([name, *rel.parts]))
    data = {n for n in cfg["package-data"] if n != "*"}  # data folders, listed as packages
    assert all(n in listed for n in data)
    for name in data:
        head = max((n for n in PACKAGES.values() if name.startswith(n + ".")), key=len)
        folder = next(f for f, n in PACKAGES.items() if n == head)
        assert (ROOT / folder / name.removeprefix(head + ".").replace(".", "/")).is_dir(), name
    assert found | data == listed
    assert cfg["package-dir"] == {
        "crane_cosim": "crane_cosim",
        **{n: f for f, n in PACKAGES.items() if not f.startswith("crane_cosim/")},
    }
