"""Helpers shared by the hand-run benchmarks run as ``python -m benchmarks.X``.

:func:`run_in_process`: a system run in our engine with plain FMPy slaves (no
run guards, no isolation), as the engine measurements need it.
:func:`add_tree_arguments` and :func:`source_trees`: the ``--runs`` and
``--tree NAME=PATH`` options of the benchmarks that time source trees in
alternation. :func:`print_report`: a report as JSON or one line per tree.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from crane_cosim.master.engine import Execution
from crane_cosim.master.engine.fmpy_slave import FmpySlave
from crane_cosim.master.engine.results import RunResult
from crane_cosim.master.observers import Observer
from crane_cosim.master.system import SystemSpec

__all__ = ["add_tree_arguments", "print_report", "run_in_process", "source_trees"]

_ROOT = Path(__file__).resolve().parents[1]


def run_in_process(
    spec: SystemSpec, observers: Sequence[Observer], clock: Callable[[], float]
) -> tuple[RunResult, float]:
    """Initialise and run ``spec`` with one :class:`FmpySlave` per component.

    Returns the result and ``clock()`` read right after initialisation (the
    end of the set-up, in the caller's clock: wall or CPU time [s]).
    """
    with Execution.from_spec(
        spec, observers=list(observers), slave_factory=lambda c: FmpySlave(c.fmu, c.name)
    ) as ex:
        ex.initialize()
        ready = clock()
        return ex.run(), ready


def add_tree_arguments(ap: argparse.ArgumentParser) -> None:
    """Add ``--runs`` (runs per tree, default 3) and ``--tree NAME=PATH`` (repeatable)."""
    ap.add_argument("--runs", type=int, default=3, help="runs per tree (default 3)")
    ap.add_argument("--tree", action="append", default=[], help="NAME=PATH of a source tree")


def source_trees(specs: Sequence[str]) -> dict[str, Path]:
    """``{name: resolved path}`` of the ``--tree`` values; this tree as ``"this"`` if none."""
    trees = dict(t.split("=", 1) for t in specs) or {"this": str(_ROOT)}
    return {k: Path(v).resolve() for k, v in trees.items()}


def print_report(
    report: dict[str, Any],
    as_json: bool,
    names: Sequence[str],
    line: Callable[[str, dict[str, Any]], str],
) -> int:
    """Print ``report`` as indented JSON, or ``line(name, report[name])`` per tree.

    Parameters
    ----------
    report : dict
        The benchmark's report: one entry per source tree and the run's own keys.
    as_json : bool
        ``--json``.
    names : sequence of str
        The source trees, in the order of their lines.
    line : callable
        Formats one tree's entry.

    Returns
    -------
    int
        0 (the exit code).
    """
    if as_json:
        print(json.dumps(report, indent=1))
    else:
        for name in names:
            print(line(name, report[name]))
    return 0
