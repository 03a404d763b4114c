"""The master's import graph: no cycle through the engine, every module importable alone.

The graph is read from the source (``ast``): every ``import`` of a module of
``master/``, at module level and inside functions (a deferred import closes a
cycle as soon as that function runs), except those under ``if TYPE_CHECKING:``
(never executed). Importing ``a.b.c`` runs ``a`` and ``a.b`` first, so those
count as edges too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from crane_cosim.master.engine.schedule import _sccs

ROOT = Path(__file__).resolve().parents[1]
MASTER = ROOT / "master"

#: Modules whose imports may not take part in any cycle.
ENGINE_SIDE = tuple(f"crane_cosim.master.{m}" for m in ("engine", "observers", "clock", "system"))


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(MASTER.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out["crane_cosim." + ".".join(parts)] = p
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, module_level: bool):
    """Import nodes, skipping ``if TYPE_CHECKING:`` bodies (and functions if ``module_level``)."""
    stack = list(ast.iter_child_nodes(tree))
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if module_level and isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _graph(module_level: bool) -> dict[str, set[str]]:
    mods = _modules()
    edges: dict[str, set[str]] = {}
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        out: set[str] = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8")), module_level):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                targets = [stem] + [f"{stem}.{a.name}" for a in node.names]
            for t in targets:
                segs = t.split(".")
                for i in range(1, len(segs) + 1):
                    pre = ".".join(segs[:i])
                    # a package's own submodules do not import the package again
                    if pre in mods and pre != name and not name.startswith(pre + "."):
                        out.add(pre)
        edges[name] = out
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module."""
    succ = {m: sorted(edges[m]) for m in edges}
    return sorted(sorted(c) for c in _sccs(list(edges), succ) if len(c) > 1)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_module_level_imports_of_the_master_have_no_cycle():
    assert _cycles(_graph(module_level=True)) == []


def test_no_import_cycle_runs_through_the_engine():
    engine_cycles = [
        c
        for c in _cycles(_graph(module_level=False))
        if any(m == e or m.startswith(e + ".") for m in c for e in ENGINE_SIDE)
    ]
    assert engine_cycles == []


def test_engine_modules_import_alone_in_a_fresh_interpreter():
    names = [m for m in _modules() if any(m == e or m.startswith(e + ".") for e in ENGINE_SIDE)]
    assert (
        "crane_cosim.master.engine.algorithms" in names
        and "crane_cosim.master.engine.execution" in names
    )
    script = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    for m in [m for m in sys.modules if m.startswith(('master', 'crane_cosim'))]:\n"
        "        del sys.modules[m]\n"
        "    importlib.import_module(name)\n"
        "print('ok')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "ok"
