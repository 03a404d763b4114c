"""The crane application's run: our FMUs, layout files, the transport summary and figures.

:func:`run_scenario` is :func:`crane_cosim.master.run.run_ssp` with the
:class:`CraneProfile`; it also finds the shipped scenarios by name (from an
installed wheel too).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from crane_cosim.fmus.contracts import CONTRACT_DIR
from crane_cosim.master.run import RunOptions, RunReport, run_ssp
from crane_cosim.master.system import SystemSpec

from .resources import build_dir, find_scenario
from .summary import is_crane_system, layout_from_parameters, transport_summary

__all__ = [
    "OUR_FMUS",
    "PLANNER_STATUS",
    "CraneProfile",
    "ensure_our_fmus",
    "run_scenario",
]

#: The FMUs this application builds (``crane-cosim build``).
OUR_FMUS = ("CranePlant.fmu", "UltrasonicSensor.fmu", "PathPlanner.fmu", "AntiSwayController.fmu")
#: The planner FMU's ``status`` -> ``summary["planner_status"]``.
PLANNER_STATUS = {0: "moving", 1: "reached", 2: "stuck", 3: "too_close"}


def ensure_our_fmus(spec: SystemSpec) -> None:
    """Build our FMUs if the system points at a missing one in the build folder.

    The build folder is ``fmus/build`` in a source checkout, the user cache of
    an installed package otherwise (:func:`.resources.build_dir`); FMI 3.0
    ones are in its ``fmi3`` sub-folder.
    """
    build = build_dir()
    for folder, fmi in ((build, 2), (build / "fmi3", 3)):
        missing = [
            c.fmu
            for c in spec.components
            if not c.fmu.exists() and c.fmu.parent == folder and c.fmu.name in OUR_FMUS
        ]
        if missing:
            from crane_cosim.fmus.build import build_all

            print(f"crane-cosim: building the FMUs into {folder} ...", file=sys.stderr)
            build_all(folder, fmi=fmi)


def _params(spec: SystemSpec, name: str) -> dict[str, Any]:
    try:
        return dict(spec.component(name).parameters)
    except KeyError:
        return {}


class CraneProfile:
    """The crane application's :class:`~crane_cosim.master.run.RunProfile`.

    Parameters
    ----------
    layout : Path, optional
        A layout file (:mod:`.layout_file`): its boxes replace the obstacle
        slots of ``sensor`` and ``planner``, its goal the planner's, its start
        the plant's.
    """

    kind = "crane"
    contract_dir: Path | None = CONTRACT_DIR
    signal_ended = "planner_done"

    def __init__(self, layout: Path | None = None) -> None:
        self.layout = Path(layout) if layout is not None else None
        self._world: Any = None
        self._transport: Any = None
        from .plots import PLOT_FILES

        self.files: tuple[str, ...] = tuple(PLOT_FILES)

    def prepare(self, peek: SystemSpec | None) -> None:
        """Build our missing FMUs (swapped-out ones too: harmless) and read the layout file."""
        if peek is not None:
            ensure_our_fmus(peek)
        if self.layout is not None:
            from .layout_file import load_layout

            self._world = load_layout(self.layout)

    def adapt(self, spec: SystemSpec) -> SystemSpec:
        """The system with the layout file's world applied (unchanged without one)."""
        if self._world is None:
            return spec
        from .layout_file import apply_layout

        return apply_layout(spec, self._world)

    def stop_signal(self, spec: SystemSpec) -> str | None:
        """``planner.status``: ``settle_after_s`` counts from the planner's verdict."""
        return "planner.status" if any(c.name == "planner" for c in spec.components) else None

    def settled(self, ex: Any, due: float) -> bool:
        """Stop ``settle_after_s`` after the verdict only once the trolley rests.

        :func:`.outcome.settled`: strict arrival needs a record that ends at rest.
        """
        from .outcome import settled

        return settled(ex, due)

    def summarise(
        self, spec: SystemSpec, cols: dict[str, Any], signal_value: int | None
    ) -> dict[str, Any] | None:
        """The transport summary of a crane system (None for any other system)."""
        if not is_crane_system(cols):
            return None
        out: dict[str, Any] = {}
        if self.layout is not None:
            out["layout"] = str(self.layout)
        out["planner_status"] = (
            PLANNER_STATUS.get(signal_value) if signal_value is not None else None
        )
        self._transport = layout_from_parameters(
            _params(spec, "sensor"), _params(spec, "planner"), _params(spec, "plant")
        )
        if cols["time"].size:
            out.update(transport_summary(cols, self._transport))
        return out

    def plot(self, spec: SystemSpec, cols: dict[str, Any], out: Path, title: str) -> list[Path]:
        """The path and swing figures (:mod:`.plots`)."""
        from .plots import plot_run

        if self._transport is None:
            return []
        return plot_run(cols, self._transport, out, title=title)


def run_scenario(
    path: Path | str | None = None, options: RunOptions | None = None, *, layout: Path | None = None
) -> RunReport:
    """Run a crane scenario (or any SSP system) with the crane profile.

    Parameters
    ----------
    path : Path or str, optional
        An ``.ssp``, an ``.ssd``, a folder holding ``SystemStructure.ssd`` or
        the name of a shipped scenario; default: the paper's 2-DOF Case 2.
    options : RunOptions, optional
        As for :func:`crane_cosim.master.run.run_ssp`.
    layout : Path, optional
        A layout file (see :class:`CraneProfile`).

    Returns
    -------
    RunReport
        ``summary["ended"]`` is ``"completed"``, ``"planner_done"`` (stopped
        ``settle_after_s`` after the planner's verdict), ``"interrupted"`` or
        ``"error"``; a crane system's summary has the transport figures and
        ``system_kind = "crane"``.
    """
    return run_ssp(find_scenario(path), options, profile=CraneProfile(layout))
