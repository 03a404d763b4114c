"""What a sweep needs to know about the system it varies: the *sweep application*.

The sweep machinery (:mod:`crane_cosim.app.sweep`, :mod:`crane_cosim.app.sweep_spec`,
:mod:`crane_cosim.app.sweep_run`, :mod:`crane_cosim.app.sweep_table`) is generic: it expands a
sweep file into runs, runs them on Dask in warm workers, journals and tabulates
them. Everything about *what* a run is comes from a :class:`SweepApp`: which
parameter names exist, how a run's system is written into its run folder,
where its FMUs live, which ``summary.json`` figures become table columns, what
counts as a success, the default plots and the default settle time.

An application is a module-level ``APP = SweepApp(...)`` of a module; sweeps
name it by that module's import name (:data:`DEFAULT_APP`, the crane
application :mod:`crane_cosim.app.crane_sweep`), so a
:class:`~crane_cosim.app.sweep_run.RunTask` stays a small picklable object and
the application is imported on the worker.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_APP", "SweepApp", "get_app"]

#: Import name of the module whose ``APP`` sweeps use unless told otherwise
#: (relative to this package, so it follows the package's import name).
DEFAULT_APP = f"{__package__}.crane_sweep"


@dataclass(frozen=True)
class SweepApp:
    """The system-specific parts of a sweep (all callables are module-level functions).

    An application module exposes one as ``APP``; a sweep file's ``app`` names the
    module and :func:`get_app` finds it (default :data:`DEFAULT_APP`, the crane's).

    Parameters
    ----------
    name : str
        Short name (messages).
    check_name : callable
        ``check_name(name, where)``: raise :class:`~crane_cosim.master.errors.ConfigError`
        (message prefixed with ``where``) for a parameter name the application
        does not know.
    check_base : callable
        ``check_base(base, where)``: check the ``[base]`` table as a whole.
    layout_keys : frozenset of str
        Keys allowed in the sweep file's ``[layout]`` table.
    prepare : callable
        ``prepare(params, run_id, layout, run_dir, fmu_dir) -> dict``: write the
        run's system (``SystemStructure.ssd``) into ``run_dir``; returns extra
        table values of the run (e.g. ``n_obstacles``). Raises for a bad point.
    fmu_dir : callable
        ``fmu_dir(given) -> Path``: the FMU folder (``given`` or the default).
    ensure_fmus : callable
        ``ensure_fmus(folder)``: build the FMUs there if any is missing.
    figures : tuple of str
        ``summary.json`` keys copied into the table, plus the ``prepare`` values.
    success : callable
        ``success(summary) -> bool``: the run's verdict for the ``success`` column.
    default_plots : callable
        ``default_plots(varied, rows) -> [(x, y, by)]`` when the file has no ``[[plot]]``.
    settle_after_s : float or None
        Default ``settle_after_s`` of a sweep [s] (see ``docs/sweeps.md``).
    """

    name: str
    check_name: Callable[[str, str], None]
    check_base: Callable[[Mapping[str, Any], str], None]
    layout_keys: frozenset[str]
    prepare: Callable[[Mapping[str, Any], str, Mapping[str, Any], Path, Path], dict[str, Any]]
    fmu_dir: Callable[[str | None], Path]
    ensure_fmus: Callable[[Path], None]
    figures: tuple[str, ...]
    success: Callable[[Mapping[str, Any]], bool]
    default_plots: Callable[
        [Sequence[str], Sequence[Mapping[str, Any]]], list[tuple[str, str, str | None]]
    ]
    settle_after_s: float | None = None


def get_app(app: str | SweepApp | None = None) -> SweepApp:
    """The application ``app`` names (a module with an ``APP``), or ``app`` itself.

    Parameters
    ----------
    app : str or SweepApp, optional
        Default :data:`DEFAULT_APP`.
    """
    if isinstance(app, SweepApp):
        return app
    mod = importlib.import_module(app or DEFAULT_APP)
    found = getattr(mod, "APP", None)
    if not isinstance(found, SweepApp):
        raise TypeError(f"{app}: no SweepApp named APP")
    return found
