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
* ``documentation/index.html`` (the FMI 2.0 entry point, so the HTML is kept) is
  rendered by markdown-it-py (CommonMark and tables; raw HTML escaped) from
  ``fmus/doc/<Name>.md`` plus the variable table generated from the declarations;
  the Markdown itself ships beside it.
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
from collections.abc import Callable, Iterator
from pathlib import Path

import pythonfmu
from crane_cosim.fmus.model_description import (
    adapter_description,
    format_start,
    model_description,
)

__all__ = [
    "ADAPTERS",
    "DEFAULT_OUT",
    "build_all",
    "build_fmu",
    "doc_page",
    "markdown_to_html",
    "variable_table",
    "write_archive",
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
def _model_description(slave: object, cls: type, guid: str) -> bytes:
    """The XML of :mod:`crane_cosim.fmus.model_description`, checked against the staged adapter:
    pythonfmu's own description (``to_xml``) has the pinned value references and
    the instance reports the declared start values."""
    stock = slave.to_xml()
    decl = {v.name: v for v in cls.VARIABLES}
    if len(decl) != len(cls.VARIABLES):
        raise RuntimeError(f"{cls.__name__}: duplicate variable name")
    getters = {"Real": slave.get_real, "Integer": slave.get_integer, "Boolean": slave.get_boolean}
    if {sv.get("name") for sv in stock.find("ModelVariables")} != set(decl):
        raise RuntimeError(f"{cls.__name__}: pythonfmu registered other variables than declared")
    for sv in stock.find("ModelVariables"):
        v = decl[sv.get("name")]
        if int(sv.get("valueReference")) != v.vr:
            raise RuntimeError(f"{cls.__name__}.{v.name}: value reference is not the pinned one")
        if v.initial != "calculated":
            start = getters[v.type]([v.vr])[0]
            if start != v.start or next(iter(sv)).get("start") is None:
                raise RuntimeError(f"{cls.__name__}.{v.name}: start {start!r} != {v.start!r}")
    cosim = dict(stock.find("CoSimulation").attrib)
    cosim.pop("modelIdentifier", None)
    cosim.update(
        needsExecutionTool="true",
        canHandleVariableCommunicationStepSize="true",
        canInterpolateInputs="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="true",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
    )
    tool = f"crane-cosim fmus.build (PythonFMU {pythonfmu.__version__})"
    # pythonfmu's order of the variables (registration), which the FMUs have always had
    order = [decl[sv.get("name")] for sv in stock.find("ModelVariables")]
    return model_description(
        adapter_description(
            cls,
            fmi=2,
            token=guid,
            generation_tool=tool,
            cosimulation=dict(sorted(cosim.items())),
            variables=order,
        )
    )


# ---- documentation -----------------------------------------------------------------
def variable_table(cls: type) -> str:
    """Markdown table of an adapter's variables (name, causality, ..., description)."""
    rows = [
        "| name | vr | causality | variability | type | unit | start | description |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v in sorted(cls.VARIABLES, key=lambda v: v.vr):
        start = "" if v.start is None else format_start(v.start, v.type)
        rows.append(
            f"| `{v.name}` | {v.vr} | {v.causality} | {v.variability} | {v.type} | "
            f"{v.unit or '-'} | {start} | {v.description} |"
        )
    return "\n".join(rows) + "\n"


def markdown_to_html(md: str, title: str) -> str:
    """The FMU page as a standalone HTML document (CommonMark plus tables, by markdown-it-py).

    Raw HTML in the Markdown is escaped, not passed through.
    """
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark", {"html": False}).enable("table").render(md)
    return (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title></head>\n<body>\n{body}</body></html>\n"
    )


#: What a machine needs to run a Python FMU (its documentation page says so).
PYTHON_REQUIREMENTS = (
    "Python >= 3.11 (the FMU runs inside the host's interpreter; a non-Python host"
    " needs libpython preloaded)",
    "numpy, scipy, control 0.10 (`resources/requirements.txt`)",
    "the pythonfmu 0.7.0 runtime is bundled in `resources/pythonfmu`",
)


def doc_page(intro: Path, cls: type, requirements: tuple[str, ...]) -> str:
    """An FMU's documentation page (Markdown).

    Parameters
    ----------
    intro : Path
        The hand-written part (a Markdown file).
    cls : type
        Anything with the FMU's ``VARIABLES`` (their table is appended).
    requirements : tuple of str
        What the machine that runs the FMU needs, one bullet each.
    """
    return (
        intro.read_text(encoding="utf-8").rstrip()
        + "\n\n## Variables\n\n"
        + variable_table(cls)
        + "\n## Requirements of the machine that runs it\n\n"
        + "".join(f"- {r}\n" for r in requirements)
    )


def _doc_page(cls: type) -> str:
    return doc_page(HERE / "doc" / f"{cls.__name__}.md", cls, PYTHON_REQUIREMENTS)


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

    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/{name}/{h}")) + "}"
    return finish_archive(files, module, name, out_dir, guid, _model_description, _doc_page)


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


def finish_archive(
    files: dict[str, bytes],
    module: str,
    name: str,
    out_dir: Path,
    token: str,
    describe: Callable[[object, type, str], bytes],
    document: Callable[[type], str],
) -> Path:
    """Stage and instantiate the slave, add its description and pages, write the FMU.

    Parameters
    ----------
    files : dict
        The archive entries so far (sources, runtime, binaries).
    module, name : str
        The slave script's module and the class (= FMU) name.
    out_dir : Path
        Destination folder.
    token : str
        GUID or instantiation token.
    describe : callable
        ``(slave, cls, token) -> modelDescription.xml``.
    document : callable
        ``cls -> Markdown page``.
    """
    with staged_class(files, module, name) as (cls, res):
        slave = cls(instance_name="build", resources=str(res))
        files["modelDescription.xml"] = describe(slave, cls, token)
        page = document(cls)
    files[f"documentation/{name}.md"] = page.encode()
    files["documentation/index.html"] = markdown_to_html(page, name).encode()
    return write_archive(files, Path(out_dir), name)


@contextlib.contextmanager
def staged_class(files: dict[str, bytes], module: str, name: str) -> Iterator[tuple[type, Path]]:
    """Write the ``resources/`` entries to a temporary folder and import the slave class.

    Yields ``(class, resources folder)``. The bundled packages of ``resources/``
    (``crane_components_<tag>``, ``fmus_<tag>``: unique names) are loaded from
    their folders by importlib, as the FMU's host would find them there; the
    module search path is not changed. A name already loaded (the same sources,
    or ``pythonfmu``) is reused.
    """
    with tempfile.TemporaryDirectory(prefix="crane_fmu_") as tmp:
        res = Path(tmp) / "resources"
        for arc, data in files.items():
            if arc.startswith("resources/"):
                dest = Path(tmp) / arc
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(data)
        new = []  # register every package first, then run them: they import each other
        for pkg in sorted(d.name for d in res.iterdir() if (d / "__init__.py").is_file()):
            if pkg not in sys.modules:
                init = res / pkg / "__init__.py"
                spec = importlib.util.spec_from_file_location(
                    pkg, init, submodule_search_locations=[str(res / pkg)]
                )
                sys.modules[pkg] = importlib.util.module_from_spec(spec)
                new.append((pkg, spec))
        for pkg, spec in new:  # crane_components_* before fmus_* (the layers' order)
            spec.loader.exec_module(sys.modules[pkg])
        spec = importlib.util.spec_from_file_location(module, res / f"{module}.py")
        mod = sys.modules.get(module) or importlib.util.module_from_spec(spec)
        if module not in sys.modules:
            sys.modules[module] = mod
            spec.loader.exec_module(mod)
        yield getattr(mod, name), res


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
