"""Build the qfmu state-space FMU of the linear crane axes (runs under qfmu's Python).

Called by ``native.build.build_qfmu_plant`` as
``<qfmu python> native/qfmu_plant.py OUT.fmu < spec.json`` with the JSON object
``{"A": [[...]], "B": [[...]], "C": [[...]], "D": [[...]], "x0": [...], "dt": h}``.
Imports only numpy and qfmu (it must run in an environment that has qfmu's pinned
numpy/scipy, e.g. ``.venv-qfmu``).

qfmu writes its matrices into C with ``numpy.array2string``, i.e. with numpy's
print options (8 significant digits by default); they are set here to the
shortest round-trip representation so that the FMU gets the exact doubles.
"""

from __future__ import annotations

import json
import os
import pathlib
import sys

import numpy as np
from qfmu.model.ss import StateSpace
from qfmu.utils import build_fmu

__all__ = ["main"]


def main() -> int:
    """Read the spec from stdin, write the FMU named by ``sys.argv[1]``."""
    out = pathlib.Path(sys.argv[1]).resolve()
    spec = json.load(sys.stdin)
    np.set_printoptions(floatmode="unique", threshold=1 << 20, linewidth=1 << 20)
    model = StateSpace(
        np.array(spec["A"], dtype=float),
        np.array(spec["B"], dtype=float),
        np.array(spec["C"], dtype=float),
        np.array(spec["D"], dtype=float),
        x0=np.array(spec["x0"], dtype=float),
    )
    os.chdir(out.parent)  # qfmu assembles the archive in the working directory
    build_fmu(model, out, identifier=out.stem, dt=float(spec["dt"]))
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
