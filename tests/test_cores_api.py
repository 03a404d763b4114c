"""Properties every core module must keep: no FMI imports, documented public API."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import crane_cosim.crane_components
import pytest

MODULES = sorted(
    m.name
    for m in pkgutil.iter_modules(crane_cosim.crane_components.__path__)
    if not m.name.startswith("_")
)


def test_every_core_module_is_listed() -> None:
    assert {"plant", "uss", "planner", "controller", "params", "model"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_core_imports_neither_pythonfmu_nor_fmpy(name: str) -> None:
    code = (
        f"import sys, crane_components.{name}; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('pythonfmu', 'fmpy')]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"crane_components.{name} imports {out.stdout.strip()}"


def _public(module):
    names = getattr(module, "__all__", None)
    assert names is not None, f"{module.__name__} has no __all__"
    for n in names:
        obj = getattr(module, n)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            yield n, obj


@pytest.mark.parametrize("name", MODULES)
def test_public_functions_document_their_parameters(name: str) -> None:
    """numpydoc: every public function and class has a docstring naming each parameter."""
    module = importlib.import_module(f"crane_components.{name}")
    missing = []
    for n, obj in _public(module):
        doc = inspect.getdoc(obj) or ""
        if not doc:
            missing.append(f"{n}: no docstring")
            continue
        target = obj.__init__ if inspect.isclass(obj) else obj
        if inspect.isclass(obj) and target is object.__init__:
            continue
        try:
            sig = inspect.signature(target)
        except (TypeError, ValueError):
            continue
        if inspect.isclass(obj):
            doc = doc + "\n" + (inspect.getdoc(obj.__init__) or "")
        for p in sig.parameters.values():
            if p.name in ("self", "cls") or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            if p.name not in doc:
                missing.append(f"{n}: parameter {p.name!r} undocumented")
    assert not missing, "\n".join(missing)
