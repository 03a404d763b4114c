"""The checks of one FMU file, shared by ``crane-cosim validate X.fmu`` and ``--swap``.

:func:`fmu_problems` applies the zip policy of :mod:`crane_cosim.master.safezip` and then
FMPy's validation (:func:`fmpy.validation.validate_fmu`: the FMI 2.0 XML
schema of ``modelDescription.xml``, variable names, model structure, start
values, units). ``run --swap INSTANCE=FILE.fmu`` refuses a file with any
problem before the run, in the same words as ``validate``; errors that FMPy
raises are caught where they are raised and become one line.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from .safezip import open_archive

__all__ = ["fmu_problems"]


def _one(text: object) -> str:
    return " ".join(str(text).split())


def fmu_problems(path: str | os.PathLike[str]) -> list[str]:
    """Every problem of the FMU file ``path``, one line each (empty: valid).

    Never raises for a bad file.
    """
    p = Path(path)
    if not p.is_file():
        return [f"{p}: no such file" if not p.exists() else f"{p}: not a file"]
    zf, problem = open_archive(p)
    if zf is None:
        return [f"{p}: FMU {problem}"]
    try:
        names = zf.namelist()
        if "modelDescription.xml" not in names:
            return [f"{p}: FMU has no modelDescription.xml"]
        zf.read("modelDescription.xml")  # CRC check: a truncated archive fails here
    except Exception as exc:  # zipfile raises several kinds on a damaged archive
        return [f"{p}: cannot be read: {_one(exc) or type(exc).__name__}"]
    finally:
        zf.close()
    try:
        from fmpy.validation import validate_fmu

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            found = validate_fmu(str(p))
    except Exception as exc:  # fmpy raises many kinds on a broken file
        return [f"{p}: cannot be read: {_one(exc) or type(exc).__name__}"]
    return [f"{p}: {_one(x)}" for x in found]
