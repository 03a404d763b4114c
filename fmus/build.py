"""Build the four crane FMUs (FMI 2.0 co-simulation, pythonfmu 0.7.0 runtime), reproducibly.

Each FMU is assembled here rather than by ``pythonfmu build`` so that it is
byte-for-byte reproducible and loads next to any other build in one process:

* the adapter script, a copy of the ``crane_components`` modules it needs and
  of the ``fmus`` plumbing are bundled under names unique to this model AND to
  the hash of the bundled sources (``crane_components_<model>_<hash8>``,
  ``fmus_<model>_<hash8>``, slave module ``<model>_<hash8>``), imports rewritten;
  the same name therefore always means the same code;
* the GUID is ``uuid5`` of that hash; zip entries are sorted and stamped
  1980-01-01; ``generationDateAndTime`` is left out;
* ``modelDescription.xml`` starts from what pythonfmu's ``Fmi2Slave.to_xml``
  writes (instantiating the staged adapter, which doubles as a smoke test) and is
  completed: explicit causality/variability/initial, SI ``UnitDefinitions`` and
  ``unit=`` on every Real that has one, descriptions, exact (``repr``) start
  values, ``ModelStructure`` with ``Outputs`` and ``InitialUnknowns``,
  ``DefaultExperiment`` and the capability flags;
* ``documentation/index.html`` (the FMI 2.0 entry point) is rendered from
  ``fmus/doc/<Name>.md`` plus the variable table generated from the declarations.
"""

from __future__ import annotations

import ast
import contextlib
import hashlib
import html
import importlib.util
import os
import re
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterator
from pathlib import Path
from xml.etree import ElementTree as ET

import pythonfmu
from crane_cosim.fmus._slave import UNITS

__all__ = [
    "ADAPTERS",
    "DEFAULT_OUT",
    "build_all",
    "build_fmu",
    "markdown_to_html",
    "variable_table",
]

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_OUT = HERE / "build"
#: FMU name -> adapter module (file under fmus/); the class in it has the same name.
ADAPTERS: dict[str, str] = {
    "CranePlant": "crane_plant",
    "UltrasonicSensor": "ultrasonic_sensor",
    "PathPlanner": "path_planner",
    "AntiSwayController": "anti_sway_controller",
}
#: The distribution's import namespace (``crane_cosim.fmus`` is the folder ``fmus/``).
NAMESPACE = "crane_cosim"
_FORMAT = "crane-cosim-fmu-1"  # bump when the layout produced here changes
_EPOCH = (1980, 1, 1, 0, 0, 0)
_PYFMU = Path(pythonfmu.__file__).resolve().parent
REQUIREMENTS = "numpy>=1.26,<3\nscipy>=1.11,<2\ncontrol>=0.10,<0.11\n"


# ---- sources -----------------------------------------------------------------------
def _imports(path: Path, package: str) -> set[str]:
    """Dotted names of the project modules imported by the file (``package`` = its package)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([package, *filter(None, [base])]) if base else package
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    out = {m.removeprefix(f"{NAMESPACE}.") for m in out}
    return {m for m in out if m.split(".")[0] in ("crane_components", "fmus")}


def _closure(adapter: str) -> dict[str, Path]:
    """Project source files the adapter needs: ``{"pkg/mod.py": path}`` (packages' __init__ too)."""
    todo, seen = [f"fmus.{adapter}"], {}
    while todo:
        mod = todo.pop()
        parts = mod.split(".")
        for i in range(1, len(parts) + 1):  # a package's __init__ runs on import
            pkg = ROOT.joinpath(*parts[:i])
            for path in (pkg / "__init__.py", pkg.with_suffix(".py")):
                rel = path.relative_to(ROOT).as_posix()
                if path.is_file() and rel not in seen:
                    seen[rel] = path
                    package = ".".join(parts[:i] if path.name == "__init__.py" else parts[: i - 1])
                    todo.extend(_imports(path, package))
    return dict(sorted(seen.items()))


def _rewrite(text: str, names: dict[str, str]) -> str:
    for old, new in names.items():  # ``crane_cosim.<pkg>`` and ``<pkg>`` alike
        pattern = rf"^(\s*(?:from|import)\s+)(?:{NAMESPACE}\.)?{old}\b"
        text = re.sub(pattern, rf"\g<1>{new}", text, flags=re.M)
    return text


# ---- modelDescription.xml ----------------------------------------------------------
def _fmt(value: object, typ: str) -> str:
    if typ == "Real":
        return repr(float(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def _model_description(slave: object, cls: type, guid: str) -> bytes:
    stock = slave.to_xml()  # what pythonfmu writes; completed below
    decl = {v.name: v for v in cls.VARIABLES}
    if len(decl) != len(cls.VARIABLES) or len({v.vr for v in cls.VARIABLES}) != len(decl):
        raise RuntimeError(f"{cls.__name__}: duplicate variable name or value reference")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": cls.__name__,
            "guid": guid,
            "description": cls.DESCRIPTION,
            "version": "0.1.0",
            "generationTool": f"crane-cosim fmus.build (PythonFMU {pythonfmu.__version__})",
            "variableNamingConvention": "structured",
        },
    )
    cs = dict(stock.find("CoSimulation").attrib)
    cs.update(
        modelIdentifier=cls.__name__,
        needsExecutionTool="true",
        canHandleVariableCommunicationStepSize="true",
        canInterpolateInputs="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="true",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
    )
    ET.SubElement(root, "CoSimulation", dict(sorted(cs.items())))
    unit_definitions(root, {v.unit for v in cls.VARIABLES if v.unit})
    root.append(stock.find("LogCategories"))
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime="0.0",
        stopTime=repr(float(cls.STOP_TIME)),
        stepSize=repr(float(cls.STEP_SIZE)),
    )
    mv = ET.SubElement(root, "ModelVariables")
    index: dict[str, int] = {}
    for sv in stock.find("ModelVariables"):
        v = decl[sv.get("name")]
        if int(sv.get("valueReference")) != v.vr:
            raise RuntimeError(f"{cls.__name__}.{v.name}: value reference is not the pinned one")
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description}
        attrs.update(causality=v.causality, variability=v.variability)
        if v.initial:
            attrs["initial"] = v.initial
        el = ET.SubElement(mv, "ScalarVariable", attrs)
        tattrs = {}
        if v.unit:
            tattrs["unit"] = v.unit
        if v.initial != "calculated":
            (stock_type,) = list(sv)
            start = {"Real": slave.get_real, "Integer": slave.get_integer}.get(
                v.type, slave.get_boolean
            )([v.vr])[0]
            if start != v.start or stock_type.get("start") is None:
                raise RuntimeError(f"{cls.__name__}.{v.name}: start {start!r} != {v.start!r}")
            tattrs["start"] = _fmt(start, v.type)
        ET.SubElement(el, v.type, tattrs)
        index[v.name] = len(index) + 1
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in cls.VARIABLES if v.causality == "output"]
    if outs:
        node = ET.SubElement(ms, "Outputs")
        for v in sorted(outs, key=lambda v: index[v.name]):
            # outputs are computed in fmi2DoStep only: no direct feed-through
            ET.SubElement(node, "Unknown", index=str(index[v.name]), dependencies="")
    node = ET.SubElement(ms, "InitialUnknowns")
    for v in sorted(
        (v for v in cls.VARIABLES if v.initial == "calculated"), key=lambda v: index[v.name]
    ):
        ET.SubElement(node, "Unknown", index=str(index[v.name]))
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def unit_definitions(root: ET.Element, units: set[str]) -> None:
    """Append ``<UnitDefinitions>`` with the SI base units of ``units`` (FMI 2.0 and 3.0)."""
    node = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(units):
        ET.SubElement(
            ET.SubElement(node, "Unit", name=name),
            "BaseUnit",
            {k: str(e) for k, e in UNITS[name].items()},
        )


# ---- documentation -----------------------------------------------------------------
def variable_table(cls: type) -> str:
    """Markdown table of an adapter's variables (name, causality, ..., description)."""
    rows = [
        "| name | vr | causality | variability | type | unit | start | description |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v in sorted(cls.VARIABLES, key=lambda v: v.vr):
        start = "" if v.start is None else _fmt(v.start, v.type)
        rows.append(
            f"| `{v.name}` | {v.vr} | {v.causality} | {v.variability} | {v.type} | "
            f"{v.unit or '-'} | {start} | {v.description} |"
        )
    return "\n".join(rows) + "\n"


def _inline(text: str) -> str:
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text, quote=False))


def markdown_to_html(md: str, title: str) -> str:
    """Render the small markdown subset used by the FMU pages (headings, lists, tables, code)."""
    out: list[str] = []
    block: list[str] = []  # paragraph lines, or list items
    kind = ""  # "", "p", "ul", "table"

    def flush() -> None:
        nonlocal kind
        if kind == "p":
            out.append(f"<p>{_inline(' '.join(block))}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in block) + "</ul>")
        elif kind == "table":
            out.append("<table border='1' cellspacing='0' cellpadding='3'>")
            out.extend(block)
            out.append("</table>")
        block.clear()
        kind = ""

    in_code = False
    for line in md.splitlines():
        if line.startswith("```"):
            flush()
            out.append("</pre>" if in_code else "<pre>")
            in_code = not in_code
        elif in_code:
            out.append(html.escape(line, quote=False))
        elif m := re.match(r"(#{1,4}) (.*)", line):
            flush()
            n = len(m.group(1))
            out.append(f"<h{n}>{_inline(m.group(2))}</h{n}>")
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if kind != "table":
                flush()
                kind = "table"
            if not all(set(c) <= set("-: ") for c in cells):
                block.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in cells) + "</tr>")
        elif line.startswith(("- ", "* ")):
            if kind != "ul":
                flush()
                kind = "ul"
            block.append(line[2:].strip())
        elif not line.strip():
            flush()
        elif kind == "ul" and line.startswith(" "):
            block[-1] += " " + line.strip()
        else:
            if kind != "p":
                flush()
                kind = "p"
            block.append(line.strip())
    flush()
    body = "\n".join(out)
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title></head>\n<body>\n{body}\n</body></html>\n"
    )


def _doc_page(cls: type) -> str:
    page = (HERE / "doc" / f"{cls.__name__}.md").read_text(encoding="utf-8")
    return (
        page.rstrip()
        + "\n\n## Variables\n\n"
        + variable_table(cls)
        + "\n## Requirements of the machine that runs it\n\n"
        "- Python >= 3.11 (the FMU runs inside the host's interpreter; a non-Python host"
        " needs libpython preloaded)\n"
        "- numpy, scipy, control 0.10 (`resources/requirements.txt`)\n"
        "- the pythonfmu 0.7.0 runtime is bundled in `resources/pythonfmu`\n"
    )


# ---- assembly ----------------------------------------------------------------------
def build_fmu(name: str, out_dir: Path) -> Path:
    """Build one FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    name : str
        One of :data:`ADAPTERS` (``"CranePlant"``, ``"UltrasonicSensor"``, ...).
    out_dir : Path
        Destination folder (created if needed); the file is ``out_dir / f"{name}.fmu"``.
    """
    if name not in ADAPTERS:
        raise ValueError(f"unknown FMU {name!r}; known: {', '.join(ADAPTERS)}")
    adapter = ADAPTERS[name]
    sources = _closure(adapter)
    h = _digest(f"{_FORMAT}\0{pythonfmu.__version__}\0{name}\0", name, sources)
    tag = f"{name.lower()}_{h[:8]}"
    names = {"crane_components": f"crane_components_{tag}", "fmus": f"fmus_{tag}"}
    module = f"{tag}"  # the slave script's module name
    files = bundle_sources(sources, names, {f"fmus/{adapter}.py": f"resources/{module}.py"})
    for p in sorted(_PYFMU.glob("*.py")):
        files[f"resources/pythonfmu/{p.name}"] = p.read_bytes()
    files["resources/slavemodule.txt"] = module.encode()
    files["resources/requirements.txt"] = REQUIREMENTS.encode()
    for lib, arch, ext in (("libpythonfmu-export.so", "linux64", ".so"),):
        files[f"binaries/{arch}/{name}{ext}"] = (
            _PYFMU / "resources/binaries" / arch / lib
        ).read_bytes()
    dll = _PYFMU / "resources/binaries/win64/pythonfmu-export.dll"
    if dll.is_file():
        files[f"binaries/win64/{name}.dll"] = dll.read_bytes()

    with staged_class(files, module, name) as (cls, res):
        slave = cls(instance_name="build", resources=str(res))
        guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/{name}/{h}")) + "}"
        files["modelDescription.xml"] = _model_description(slave, cls, guid)
        page = _doc_page(cls)
    files[f"documentation/{name}.md"] = page.encode()
    files["documentation/index.html"] = markdown_to_html(page, name).encode()
    return write_archive(files, Path(out_dir), name)


# ---- helpers shared with the FMI 3.0 build (crane_cosim.fmus.build3) ---------------------------
def _digest(prefix: str, name: str, sources: dict[str, Path]) -> str:
    """sha256 (hex) of ``prefix``, the bundled sources and the FMU page ``fmus/doc/<name>.md``."""
    digest = hashlib.sha256(prefix.encode())
    doc_md = HERE / "doc" / f"{name}.md"
    for rel, path in [*sources.items(), (f"fmus/doc/{name}.md", doc_md)]:
        digest.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def bundle_sources(
    sources: dict[str, Path], names: dict[str, str], renamed: dict[str, str]
) -> dict[str, bytes]:
    """The archive entries of the project sources, imports rewritten to the unique names.

    Parameters
    ----------
    sources : dict
        ``{"pkg/mod.py": path}`` (see ``_closure``).
    names : dict
        Package renames, e.g. ``{"fmus": "fmus_<tag>"}``; also applied to the imports.
    renamed : dict
        Sources stored under another archive name (the slave script).
    """
    files: dict[str, bytes] = {}
    for rel, path in sources.items():
        text = _rewrite(path.read_text(encoding="utf-8"), names)
        if rel in renamed:
            files[renamed[rel]] = text.encode()
        else:
            pkg, _, rest = rel.partition("/")
            files[f"resources/{names[pkg]}/{rest}"] = text.encode()
    return files


@contextlib.contextmanager
def staged_class(files: dict[str, bytes], module: str, name: str) -> Iterator[tuple[type, Path]]:
    """Write the ``resources/`` entries to a temporary folder and import the slave class.

    Yields ``(class, resources folder)``; the folder is on ``sys.path`` meanwhile.
    """
    with tempfile.TemporaryDirectory(prefix="crane_fmu_") as tmp:
        res = Path(tmp) / "resources"
        for arc, data in files.items():
            if arc.startswith("resources/"):
                dest = Path(tmp) / arc
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(data)
        sys.path.insert(0, str(res))
        try:
            spec = importlib.util.spec_from_file_location(module, res / f"{module}.py")
            mod = sys.modules.get(module) or importlib.util.module_from_spec(spec)
            if module not in sys.modules:
                sys.modules[module] = mod
                spec.loader.exec_module(mod)
            yield getattr(mod, name), res
        finally:
            sys.path.remove(str(res))


def write_archive(files: dict[str, bytes], out_dir: Path, name: str) -> Path:
    """Write ``out_dir/<name>.fmu`` reproducibly (sorted entries, fixed dates), atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.fmu"
    partial = out_dir / f".{name}.fmu.{os.getpid()}.partial"  # concurrent builds never collide
    with zipfile.ZipFile(partial, "w") as zf:
        for arc in sorted(files, key=lambda a: (a != "modelDescription.xml", a)):
            info = zipfile.ZipInfo(arc, date_time=_EPOCH)
            info.create_system = 3
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if arc.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, files[arc], compresslevel=9)
    os.replace(partial, target)
    return target


def build_all(
    out_dir: Path | None = None, names: list[str] | None = None, fmi: int = 2
) -> list[Path]:
    """Build the FMUs ``names`` (default: all four) into ``out_dir``.

    Parameters
    ----------
    out_dir : Path, optional
        Default ``fmus/build`` (FMI 2.0) or ``fmus/build/fmi3`` (FMI 3.0).
    names : list of str, optional
    fmi : {2, 3}
        FMI version: 2 through pythonfmu, 3 through pythonfmu3 (:mod:`crane_cosim.fmus.build3`).

    Returns
    -------
    list of Path
        The FMU files, in the order of ``names``.
    """
    if fmi == 3:
        from crane_cosim.fmus.build3 import DEFAULT_OUT3, build_fmu3

        build, default = build_fmu3, DEFAULT_OUT3
    elif fmi == 2:
        build, default = build_fmu, DEFAULT_OUT
    else:
        raise ValueError(f"fmi = {fmi!r}: must be 2 or 3")
    out = Path(out_dir) if out_dir is not None else default
    return [build(n, out) for n in (names or list(ADAPTERS))]


if __name__ == "__main__":  # python -m crane_cosim.fmus.build [OUT_DIR]
    for p in build_all(Path(sys.argv[1]) if len(sys.argv) > 1 else None):
        print(p)
