"""``crane-cosim export SCENARIO OUT.ssp``: a self-contained SSP archive to hand on.

The archive holds ``SystemStructure.ssd`` at its root and every FMU under
``resources/`` (sources relative to the SSD), the parameters as ``.ssv``
files beside them, and the steps in our annotation and in the OSP one, so
that ``crane-cosim run OUT.ssp``, libcosim and Ecos run it from any folder
(:func:`crane_cosim.master.ssp.write_ssp`, ``docs/ssp.md``). Our FMUs are built first if
the scenario needs them and they are missing.
"""

from __future__ import annotations

import os
from pathlib import Path

from crane_cosim.master.errors import ConfigError
from crane_cosim.master.outdir import atomic_target

__all__ = ["export_scenario"]


def export_scenario(
    scenario: str | os.PathLike[str] | None,
    out: str | os.PathLike[str],
    *,
    stop_time: float | None = None,
    step: float | None = None,
) -> Path:
    """Write the scenario ``scenario`` as a self-contained ``.ssp`` archive ``out``.

    Parameters
    ----------
    scenario : str or Path, optional
        An ``.ssp``, an ``.ssd``, a folder with one, or the name of a shipped
        scenario; None: the default scenario.
    out : str or Path
        The archive to write (replaced atomically).
    stop_time, step : float, optional
        Override the stop time and the base step [s] in the archive.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    MasterError
        The scenario does not validate (nothing is written).
    """
    from crane_cosim.master.run import peek_spec
    from crane_cosim.master.ssp import open_system, write_ssp

    from .resources import find_scenario
    from .run import ensure_our_fmus

    dest = Path(out)
    if dest.suffix.lower() != ".ssp":
        raise ConfigError(f"{dest}: the archive must end in .ssp")
    path = find_scenario(scenario)
    peek = peek_spec(path)
    if peek is not None:
        ensure_our_fmus(peek)
    with open_system(path, stop_time=stop_time, base_step=step) as loaded:
        dest.parent.mkdir(parents=True, exist_ok=True)
        with atomic_target(dest) as tmp:
            write_ssp(loaded.spec, tmp)
    return dest
