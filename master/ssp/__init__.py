"""Read, validate and write SSP 1.0 system descriptions (SSD / SSV / .ssp archives).

The layer follows *parse, validate, then build*:

1. :func:`load_system` (:mod:`.read`) reads an ``.ssp`` archive, a folder
   holding ``SystemStructure.ssd`` or an ``.ssd`` file into a frozen
   :class:`~crane_cosim.master.system.SystemSpec`. Only a file that cannot be read at all
   (missing, not XML, unsafe archive; :mod:`.files`) raises
   :class:`~crane_cosim.master.errors.SystemFileError`; every other problem is collected in
   :attr:`LoadedSystem.problems`.
2. :func:`apply_overrides` (:mod:`.overrides`) returns a new spec with
   command-line overrides (stop time, base step, algorithm, swapped FMUs).
3. :func:`validate_system` (:mod:`.validate`) reads each FMU's
   ``modelDescription.xml`` and returns *every* problem as one line naming the
   file, the component and the variable; :func:`timing_problems`
   (:mod:`.timing`) checks the steps by the engine clock's rule.
   :meth:`LoadedSystem.check` raises :class:`~crane_cosim.master.errors.ValidationError`
   with the parse problems and the validation problems together.

:func:`write_ssd` / :func:`write_ssp` (:mod:`.write`) produce SSD files (and
packed ``.ssp`` archives with the FMUs) from a spec. The step sizes are read
from and written into our own ``org.crane-cosim`` annotation and the
``com.opensimulationplatform`` annotations that libcosim (OSP) and Ecos read
(:mod:`.annotations`). See ``docs/ssp.md``.

Times are in seconds [s] throughout.
"""

from __future__ import annotations

from .annotations import ANNOTATION_TYPE, DEFAULT_PARAMETER_SET, OSP_ANNOTATION_TYPE, STEP_RTOL
from .files import MAX_ARCHIVE_BYTES, safe_extract, schema_problems
from .overrides import apply_overrides, parse_swaps
from .read import LoadedSystem, load_system, open_system
from .timing import ALGORITHMS, MAX_TICK_COUNT, step_factors, timing_problems
from .validate import validate_system
from .write import write_ssd, write_ssp

__all__ = [
    "ALGORITHMS",
    "ANNOTATION_TYPE",
    "DEFAULT_PARAMETER_SET",
    "MAX_ARCHIVE_BYTES",
    "MAX_TICK_COUNT",
    "OSP_ANNOTATION_TYPE",
    "STEP_RTOL",
    "LoadedSystem",
    "apply_overrides",
    "load_system",
    "open_system",
    "parse_swaps",
    "safe_extract",
    "schema_problems",
    "step_factors",
    "timing_problems",
    "validate_system",
    "write_ssd",
    "write_ssp",
]
