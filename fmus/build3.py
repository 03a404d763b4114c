"""Build the four crane FMUs as FMI 3.0 co-simulation FMUs (pythonfmu3 runtime).

The FMI 3.0 FMUs run the SAME adapter classes as the FMI 2.0 ones
(``fmus/<adapter>.py``, their ``VARIABLES`` declarations and the cores): the
bundled copy of ``fmus/_slave.py`` imports the pythonfmu names from
``fmus/_fmi3_compat.py`` instead of pythonfmu (imports rewritten at build time,
like the package names), and the slave script is a three-line entry class that
pythonfmu3's native wrapper finds (``class <Name>(<adapter>, Fmi3Slave)``).

As with :mod:`crane_cosim.fmus.build`, the archive is reproducible and its module names are
unique to the model, the FMI version and the hash of the bundled sources
(``crane_components_<model>3_<hash8>``, ``fmus_<model>3_<hash8>``, slave module
``<model>3_<hash8>``): an FMI 3.0 and an FMI 2.0 build of the same block load
side by side in one process.

``modelDescription.xml`` is written from the declarations (pythonfmu3's own is
incomplete): ``fmiVersion="3.0"``, ``instantiationToken`` = uuid5 of the hash,
``Float64`` / ``Int32`` / ``Boolean`` variables with the PINNED value references
of the FMI 2.0 build, explicit causality / variability / initial, exact start
values, units and ``UnitDefinitions``, ``DefaultExperiment``, and a
``ModelStructure`` listing every ``Output`` (no direct feed-through,
``dependencies=""``) and every ``InitialUnknown``. The independent variable is
``time`` (s, value reference :data:`~crane_cosim.fmus._fmi3_compat.TIME_VR`).
"""

from __future__ import annotations

import re
import sys
import uuid
from pathlib import Path
from xml.etree import ElementTree as ET

import pythonfmu3
from crane_cosim.fmus._fmi3_compat import TIME_VR
from crane_cosim.fmus.build import (
    ADAPTERS,
    HERE,
    REQUIREMENTS,
    _closure,
    _digest,
    _doc_page,
    _fmt,
    build_all,
    bundle_sources,
    markdown_to_html,
    staged_class,
    unit_definitions,
    write_archive,
)

__all__ = ["DEFAULT_OUT3", "FMI3_TYPES", "build_fmu3"]

#: Default output folder of the FMI 3.0 build (scenario variants point here).
DEFAULT_OUT3 = HERE / "build" / "fmi3"
#: Declared type -> FMI 3.0 element.
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
_FORMAT3 = "crane-cosim-fmu3-1"  # bump when the layout produced here changes
_PYFMU3 = Path(pythonfmu3.__file__).resolve().parent
_COMPAT = "fmus/_fmi3_compat.py"
_PLATFORMS = (  # pythonfmu3 binary -> FMI 3.0 platform tuple folder, extension
    ("x86_64-linux", "libpythonfmu-export.so", ".so"),
    ("x86_64-windows", "pythonfmu-export.dll", ".dll"),
)


def _model_description3(slave: object, cls: type, token: str) -> bytes:
    decl = list(cls.VARIABLES)
    if len({v.name for v in decl}) != len(decl) or len({v.vr for v in decl}) != len(decl):
        raise RuntimeError(f"{cls.__name__}: duplicate variable name or value reference")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": cls.__name__,
            "instantiationToken": token,
            "description": cls.DESCRIPTION,
            "version": "0.1.0",
            "generationTool": f"crane-cosim fmus.build3 (PythonFMU3 {pythonfmu3.__version__})",
            "variableNamingConvention": "structured",
        },
    )
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": cls.__name__,
            "needsExecutionTool": "true",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true",
            "canHandleVariableCommunicationStepSize": "true",
            "hasEventMode": "false",
        },
    )
    unit_definitions(root, {v.unit for v in decl if v.unit} | {"s"})  # s: the time variable
    cats = ET.SubElement(root, "LogCategories")
    for name, text in cls.log_categories.items():
        ET.SubElement(cats, "Category", name=name, description=text)
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime="0.0",
        stopTime=repr(float(cls.STOP_TIME)),
        stepSize=repr(float(cls.STEP_SIZE)),
    )
    mv = ET.SubElement(root, "ModelVariables")
    if TIME_VR in {v.vr for v in decl} or "time" in {v.name for v in decl}:
        raise RuntimeError(f"{cls.__name__}: value reference {TIME_VR} or name 'time' is taken")
    ET.SubElement(
        mv,
        "Float64",
        name="time",
        valueReference=str(TIME_VR),
        description="simulation time (the end of the last completed step)",
        causality="independent",
        variability="continuous",
        unit="s",
    )
    getters = {"Real": slave.get_real, "Integer": slave.get_integer, "Boolean": slave.get_boolean}
    for v in sorted(decl, key=lambda v: v.vr):
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description}
        attrs.update(causality=v.causality, variability=v.variability)
        if v.initial:
            attrs["initial"] = v.initial
        if v.initial != "calculated":
            start = getters[v.type]([v.vr])[0]
            if start != v.start:
                raise RuntimeError(f"{cls.__name__}.{v.name}: start {start!r} != {v.start!r}")
            attrs["start"] = _fmt(start, v.type)
        if v.unit:
            attrs["unit"] = v.unit
        ET.SubElement(mv, FMI3_TYPES[v.type], attrs)
    ms = ET.SubElement(root, "ModelStructure")
    for v in sorted(decl, key=lambda v: v.vr):
        if v.causality == "output":  # computed in fmi3DoStep only: no direct feed-through
            ET.SubElement(ms, "Output", valueReference=str(v.vr), dependencies="")
    for v in sorted(decl, key=lambda v: v.vr):
        if v.initial == "calculated":
            ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _entry_script(name: str, adapter_module: str, compat: str) -> bytes:
    return (
        f'"""FMI 3.0 entry point of {name} (generated by fmus.build3; the adapter is unchanged)."""'
        "\n\nfrom pythonfmu3 import Fmi3Slave\n\n"
        f"from {adapter_module} import {name} as _Adapter\n"
        f"from {compat} import Fmi3Entry\n\n\n"
        f"class {name}(Fmi3Entry, _Adapter, Fmi3Slave):\n"
        f'    """{name} under pythonfmu3: the FMI 2.0 adapter class, declarations and core."""\n'
    ).encode()


def _doc_page3(cls: type) -> str:
    page = _doc_page(cls)
    note = (
        f"- the pythonfmu3 {pythonfmu3.__version__} runtime is bundled in `resources/pythonfmu3`"
        " (this is the FMI 3.0 build of the block; same variables and value references as the"
        " FMI 2.0 build)"
    )
    lines = [note if "runtime is bundled in" in line else line for line in page.splitlines()]
    if note not in lines:
        lines.append(note)
    return "\n".join(lines) + "\n"


def build_fmu3(name: str, out_dir: Path) -> Path:
    """Build one FMI 3.0 co-simulation FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    name : str
        One of :data:`crane_cosim.fmus.build.ADAPTERS` (``"CranePlant"``, ...).
    out_dir : Path
        Destination folder (created if needed); the file is ``out_dir / f"{name}.fmu"``.
    """
    if name not in ADAPTERS:
        raise ValueError(f"unknown FMU {name!r}; known: {', '.join(ADAPTERS)}")
    adapter = ADAPTERS[name]
    sources = {**_closure(adapter), _COMPAT: HERE / "_fmi3_compat.py"}
    sources = dict(sorted(sources.items()))
    h = _digest(f"{_FORMAT3}\0{pythonfmu3.__version__}\0{name}\0", name, sources)
    tag = f"{name.lower()}3_{h[:8]}"
    fmus_pkg = f"fmus_{tag}"
    names = {
        "crane_components": f"crane_components_{tag}",
        "fmus": fmus_pkg,
        # every pythonfmu import of the bundled sources -> the FMI 3.0 compatibility module
        r"pythonfmu(?:\.\w+)*": f"{fmus_pkg}._fmi3_compat",
    }
    module = tag  # the slave script's module name
    files = bundle_sources(sources, names, {})
    stale = re.compile(rb"^\s*(?:from|import)\s+pythonfmu\b", re.M)
    if any(stale.search(d) for a, d in files.items() if a.endswith(".py")):
        raise RuntimeError(f"{name}: a bundled source still imports pythonfmu (FMI 2.0)")
    files[f"resources/{module}.py"] = _entry_script(
        name, f"{fmus_pkg}.{adapter}", f"{fmus_pkg}._fmi3_compat"
    )
    for p in sorted(_PYFMU3.glob("*.py")):
        files[f"resources/pythonfmu3/{p.name}"] = p.read_bytes()
    files["resources/slavemodule.txt"] = module.encode()
    files["resources/requirements.txt"] = REQUIREMENTS.encode()
    for platform, lib, ext in _PLATFORMS:
        binary = _PYFMU3 / "resources" / "binaries" / platform / lib
        if binary.is_file():
            files[f"binaries/{platform}/{name}{ext}"] = binary.read_bytes()
    with staged_class(files, module, name) as (cls, res):
        slave = cls(instance_name="build", resources=str(res))
        token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/fmi3/{name}/{h}")) + "}"
        files["modelDescription.xml"] = _model_description3(slave, cls, token)
        page = _doc_page3(cls)
    files[f"documentation/{name}.md"] = page.encode()
    files["documentation/index.html"] = markdown_to_html(page, name).encode()
    return write_archive(files, Path(out_dir), name)


if __name__ == "__main__":  # python -m crane_cosim.fmus.build3 [OUT_DIR]
    for p in build_all(Path(sys.argv[1]) if len(sys.argv) > 1 else None, fmi=3):
        print(p)
