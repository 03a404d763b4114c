"""crane-cosim: FMI co-simulation components and SSP master for an autonomous overhead crane.

One distribution namespace, so that no top-level name can collide with another
package's:

* ``crane_cosim.crane_components``: the physics and algorithms (folder ``crane_components/``);
* ``crane_cosim.fmus``: the FMU adapters and their build (folder ``fmus/``);
* ``crane_cosim.master``: the generic SSP/FMI co-simulation master (folder ``master/``).

In a wheel the three folders are installed inside this package (setuptools
``package-dir``). In a source checkout they stay at the top of the repository,
beside this folder, and this package's search path includes the repository
root, so ``crane_cosim.master`` is ``master/`` there too (an editable install
maps them the same way).
"""

from __future__ import annotations

from pathlib import Path as _Path

_HERE = _Path(__file__).resolve().parent
if not (_HERE / "master").is_dir():  # source checkout: the sub-packages are beside this folder
    __path__.append(str(_HERE.parent))
