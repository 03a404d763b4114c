"""Ship ``scenarios/`` inside the wheel as ``crane_cosim/app/_scenarios`` (package data).

Everything else is in ``pyproject.toml``. The scenarios stay where the design
puts them (``scenarios/`` at the top of the repository); at build time they are
copied into the built ``crane_cosim.app`` package, where ``crane_cosim.app.resources`` reads them
through ``importlib.resources``. An editable install reads ``scenarios/`` itself.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildPyWithScenarios(build_py):
    """``build_py`` that also copies ``scenarios/`` to ``<build>/crane_cosim/app/_scenarios``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        src = HERE / "scenarios"
        dst = Path(self.build_lib) / "crane_cosim" / "app" / "_scenarios"
        if src.is_dir():
            shutil.rmtree(dst, ignore_errors=True)
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithScenarios})
