"""Read, validate and write SSP 1.0 system descriptions (SSD / SSV / .ssp archives).

The layer follows *parse, validate, then build*:

1. :func:`load_system` reads an ``.ssp`` archive, a folder holding
   ``SystemStructure.ssd`` or an ``.ssd`` file into a frozen
   :class:`~crane_cosim.master.system.SystemSpec`. Only a file that cannot be read at all
   (missing, not XML, unsafe archive) raises :class:`~crane_cosim.master.errors.SystemFileError`;
   every other problem is collected in :attr:`LoadedSystem.problems`.
2. :func:`apply_overrides` returns a new spec with command-line overrides
   (stop time, base step, algorithm, swapped FMUs).
3. :func:`validate_system` reads each FMU's ``modelDescription.xml`` and returns
   *every* problem as one line naming the file, the component and the variable.
   :meth:`LoadedSystem.check` raises :class:`~crane_cosim.master.errors.ValidationError` with
   the parse problems and the validation problems together.

:func:`write_ssd` / :func:`write_ssp` produce SSD files (and packed ``.ssp``
archives with the FMUs) from a spec. They write the step sizes three times: in
our own ``org.crane-cosim`` annotation and in the ``com.opensimulationplatform``
annotations that libcosim (OSP) and Ecos read, and the parameters as one
parameter set per component with the same set name, which is what both of those
masters apply. See ``docs/ssp.md``.

Times are in seconds [s] throughout.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
import tempfile
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path, PurePosixPath
from typing import Any

from lxml import etree

from .errors import ConfigError, SystemFileError, ValidationError
from .numbers import xs_double, xs_int
from .safezip import MAX_TOTAL_BYTES, archive_problem
from .system import Component, Connection, ParameterValue, SystemSpec
from .units import unit_difference, unit_table

__all__ = [
    "ALGORITHMS",
    "ANNOTATION_TYPE",
    "DEFAULT_PARAMETER_SET",
    "OSP_ANNOTATION_TYPE",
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

# --------------------------------------------------------------------------- constants

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS_CC = "https://crane-cosim.org/SSP/annotations"

#: ``type`` of our own ``ssc:Annotation`` (base step, algorithm, component step).
ANNOTATION_TYPE = "org.crane-cosim"
#: ``type`` of the OSP annotation read by libcosim and Ecos.
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
#: Name of the parameter set written for every component (Ecos applies sets by name).
DEFAULT_PARAMETER_SET = "default"
#: Orchestration algorithms the engine knows.
ALGORITHMS = ("jacobi", "gauss-seidel")

FMU_MIME = "application/x-fmu-sharedlibrary"
SSV_MIME = "application/x-ssp-parameter-set"
SSD_NAME = "SystemStructure.ssd"

#: Relative tolerance of the step-multiple test (integer tick arithmetic).
STEP_RTOL = 1e-9
#: Largest total uncompressed size of an archive that is extracted [bytes] (master.safezip).
MAX_ARCHIVE_BYTES = MAX_TOTAL_BYTES
#: Largest number of base ticks in a run or a component step (a signed 64-bit count).
MAX_TICK_COUNT = 2**63 - 1

_INT32 = (-(2**31), 2**31 - 1)
_NSMAP = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP, "cc": NS_CC}


def _local(el: Any) -> str:
    """Local name of an element (namespace URI and any literal prefix stripped)."""
    tag = el.tag
    if not isinstance(tag, str):  # comments, processing instructions
        return ""
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def _children(el: Any, name: str) -> list[Any]:
    return [c for c in el if _local(c) == name]


def _child(el: Any, name: str) -> Any | None:
    found = _children(el, name)
    return found[0] if found else None


# --------------------------------------------------------------------------- XML + zip safety

#: Folder of the SSP 1.0 XML schemas (BSD-2, Modelica Association; see its LICENSE.txt).
SCHEMA_DIR = Path(__file__).resolve().parent / "schemas" / "ssp1"
#: Largest number of schema errors reported per file (the rest are counted).
MAX_SCHEMA_ERRORS = 5
_SCHEMAS: dict[str, Any] = {}
_SCHEMA_FILES = {
    NS_SSD: "SystemStructureDescription.xsd",
    NS_SSV: "SystemStructureParameterValues.xsd",
}


def _schema(ns: str) -> Any | None:
    """The compiled SSP 1.0 schema of namespace ``ns`` (None if we have none)."""
    if ns not in _SCHEMA_FILES:
        return None
    if ns not in _SCHEMAS:
        parser = etree.XMLParser(resolve_entities=False, no_network=True)
        doc = etree.parse(str(SCHEMA_DIR / _SCHEMA_FILES[ns]), parser)
        _SCHEMAS[ns] = etree.XMLSchema(doc)
    return _SCHEMAS[ns]


def schema_problems(root: Any, label: str) -> list[str]:
    """Violations of the SSP 1.0 XML schema by the document of ``root``, one line each.

    Only documents whose root is in the SSD or SSV namespace are checked (a
    file read without namespace declarations has nothing to check against).

    Parameters
    ----------
    root : lxml element
        Root of the parsed document.
    label : str
        File name used in the messages.

    Returns
    -------
    list of str
        ``"<label>:<line>: SSP 1.0 schema: <message>"``; at most
        :data:`MAX_SCHEMA_ERRORS`, then one line counting the rest.
    """
    tag = root.tag if isinstance(root.tag, str) else ""
    ns = tag[1:].split("}", 1)[0] if tag.startswith("{") else ""
    schema = _schema(ns)
    if schema is None:
        return []
    try:
        if schema.validate(root.getroottree()):
            return []
    except etree.Error as exc:  # libxml2 gives up, e.g. on an entity in element-only content
        ent = next(root.iter(etree.Entity), None)
        if ent is not None:  # never expanded (resolve_entities=False), so never valid content
            return [
                f"{label}:{ent.sourceline}: SSP 1.0 schema: entity reference {ent.text} cannot "
                "be validated (entities are never expanded: write out what it stands for)"
            ]
        return [f"{label}: SSP 1.0 schema: cannot validate ({' '.join(str(exc).split())})"]
    errors = list(schema.error_log)
    out = [
        f"{label}:{e.line}: SSP 1.0 schema: {' '.join(e.message.split())}"
        for e in errors[:MAX_SCHEMA_ERRORS]
    ]
    if len(errors) > MAX_SCHEMA_ERRORS:
        out.append(f"{label}: SSP 1.0 schema: {len(errors) - MAX_SCHEMA_ERRORS} more error(s)")
    return out


def _parse_xml(path: Path) -> Any:
    """Parse an XML file safely (no entities, no network); SystemFileError if unreadable."""
    if not path.is_file():
        raise SystemFileError(path, "file not found")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SystemFileError(path, f"cannot read: {exc.strerror or exc}") from None
    strict = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        root = etree.fromstring(data, strict)
    except etree.XMLSyntaxError as exc:
        if "Namespace prefix" not in str(exc):
            raise SystemFileError(path, f"not well-formed XML: {exc}") from None
        # Files written without xmlns declarations (seen in the wild, e.g. the .ssv files
        # of Ecos' examples): accept the literal prefixes.
        lenient = etree.XMLParser(
            resolve_entities=False, no_network=True, huge_tree=False, recover=True
        )
        try:
            root = etree.fromstring(data, lenient)
        except (etree.XMLSyntaxError, ValueError) as exc2:
            raise SystemFileError(path, f"not well-formed XML: {exc2}") from None
        # recover=True would also repair real syntax errors: only the prefixes are forgiven
        other = [
            e
            for e in lenient.error_log
            if e.level >= etree.ErrorLevels.ERROR
            and e.type != etree.ErrorTypes.NS_ERR_UNDEFINED_NAMESPACE
        ]
        if other:
            e = other[0]
            raise SystemFileError(
                path, f"not well-formed XML: {e.message} (line {e.line})"
            ) from None
    except ValueError as exc:  # e.g. an encoding declaration lxml refuses
        raise SystemFileError(path, f"not well-formed XML: {exc}") from None
    if root is None:
        raise SystemFileError(path, "not well-formed XML")
    return root


def _unsafe_entry(zf: zipfile.ZipFile) -> str | None:
    """Why ``zf`` is refused by the zip policy of :mod:`crane_cosim.master.safezip` (None: safe)."""
    return archive_problem(zf)


def safe_extract(archive: str | os.PathLike[str], dest: str | os.PathLike[str]) -> Path:
    """Extract a zip archive (an ``.ssp`` or an ``.fmu``) into ``dest``, refusing unsafe entries.

    Refused by the policy of :mod:`crane_cosim.master.safezip`: absolute paths, drive
    letters, ``..`` components, symbolic links, too many entries, more than
    :data:`MAX_ARCHIVE_BYTES` uncompressed, zip bombs; also a file that is
    not a zip archive or is truncated.

    Returns
    -------
    Path
        ``dest``.

    Raises
    ------
    SystemFileError
        Naming the archive and the offending entry.
    """
    _safe_extract(Path(archive), Path(dest))
    return Path(dest)


def _safe_extract(archive: Path, dest: Path, max_bytes: int = MAX_ARCHIVE_BYTES) -> None:
    """Extract ``archive`` into ``dest``, refusing entries that could escape it.

    Rejected: absolute paths, drive letters, ``..`` components, symbolic links and
    archives larger than ``max_bytes`` uncompressed.
    """
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SystemFileError(archive, f"not a zip archive: {exc}") from None
    root = dest.resolve()
    with zf:
        infos = zf.infolist()
        problem = archive_problem(zf, max_bytes)  # the one zip policy (crane_cosim.master.safezip)
        if problem:
            raise SystemFileError(archive, problem)
        for info in infos:  # defence in depth: resolve every target inside dest
            parts = PurePosixPath(info.filename.replace("\\", "/")).parts
            target = (root / Path(*parts)).resolve() if parts else root
            if target != root and root not in target.parents:
                raise SystemFileError(
                    archive, f"unsafe entry {info.filename!r} escapes the extraction folder"
                )
        for info in infos:
            parts = PurePosixPath(info.filename.replace("\\", "/")).parts
            if not parts:
                continue
            target = root.joinpath(*parts)
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                with zf.open(info) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst)
            except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as exc:
                raise SystemFileError(archive, f"cannot extract {info.filename!r}: {exc}") from None


# --------------------------------------------------------------------------- loaded system


@dataclass
class LoadedSystem:
    """A parsed system plus the temporary folder its files live in.

    Use as a context manager (or call :meth:`close`): an ``.ssp`` archive is
    extracted into a temporary folder that holds the FMUs the spec points to, and
    that folder is removed on close.

    Attributes
    ----------
    spec : SystemSpec
        The parsed system (after :meth:`with_overrides`, the overridden one).
    problems : list of str
        Problems found while parsing (one line each); empty if none.
    parameter_units : dict
        ``{(component, variable): unit}`` for SSV values that declared a unit.
    directory : Path
        Folder of the SSD (inside the temporary folder for archives).
    schema_problems : list of str
        Violations of the SSP 1.0 XML schema by the SSD and its ``.ssv``
        files (:func:`schema_problems`); part of :meth:`validate`.
    """

    spec: SystemSpec
    problems: list[str] = field(default_factory=list)
    parameter_units: dict[tuple[str, str], str] = field(default_factory=dict)
    directory: Path | None = None
    schema_problems: list[str] = field(default_factory=list)
    _tmp: tempfile.TemporaryDirectory[str] | None = field(default=None, repr=False)

    def close(self) -> None:
        """Remove the temporary folder (idempotent)."""
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    @property
    def closed(self) -> bool:
        """True once the temporary folder (if any) has been removed."""
        return self._tmp is None

    def __enter__(self) -> LoadedSystem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def resolve_defaults(self, *, steps: bool = True) -> None:
        """Fill a missing base step and stop time from the FMUs' ``DefaultExperiment``.

        See :mod:`crane_cosim.master.default_experiment`; a refusal (steps that are not
        commensurable) is added to :attr:`problems`. ``steps=False``: only the
        stop time (``--step`` gives the base step).
        """
        from .default_experiment import resolve_default_experiment

        self.spec, problems = resolve_default_experiment(self.spec, steps=steps)
        self.problems.extend(problems)

    def validate(self, spec: SystemSpec | None = None) -> list[str]:
        """Return schema and parse problems plus :func:`validate_system` problems of ``spec``."""
        spec = self.spec if spec is None else spec
        return [
            *self.schema_problems,
            *self.problems,
            *validate_system(spec, parameter_units=self.parameter_units),
        ]

    def check(self, spec: SystemSpec | None = None) -> SystemSpec:
        """Return ``spec`` (default: :attr:`spec`) or raise ValidationError with all problems."""
        spec = self.spec if spec is None else spec
        problems = self.validate(spec)
        if problems:
            raise ValidationError(problems, spec.source)
        return spec


def load_system(path: str | os.PathLike[str]) -> LoadedSystem:
    """Read an SSP system into plain data (no FMU is loaded or validated).

    Parameters
    ----------
    path : str or Path
        An ``.ssp`` archive, a folder holding ``SystemStructure.ssd``, or an
        ``.ssd`` file.

    Returns
    -------
    LoadedSystem
        Context manager holding the spec, the parse problems and the temporary
        folder of an extracted archive.

    Raises
    ------
    SystemFileError
        The file is missing, not XML, not an SSD, or an unsafe/corrupt archive.
    """
    p = Path(path)
    tmp: tempfile.TemporaryDirectory[str] | None = None
    if p.is_dir():
        ssd = p / SSD_NAME
    elif p.is_file() and (p.suffix.lower() == ".ssp" or zipfile.is_zipfile(p)):
        tmp = tempfile.TemporaryDirectory(prefix="crane-ssp-")
        try:
            _safe_extract(p, Path(tmp.name))
        except BaseException:
            tmp.cleanup()
            raise
        ssd = Path(tmp.name) / SSD_NAME
        if not ssd.is_file():
            tmp.cleanup()
            raise SystemFileError(p, f"archive holds no {SSD_NAME} at its root")
    elif p.is_file():
        ssd = p
    else:
        raise SystemFileError(p, "no such file or folder")
    try:
        reader = _SsdReader(ssd, archive=p if tmp is not None else None, sandbox=tmp)
        spec = reader.read()
    except BaseException:
        if tmp is not None:
            tmp.cleanup()
        raise
    return LoadedSystem(
        spec=spec,
        problems=reader.problems,
        schema_problems=reader.schema,
        parameter_units=reader.units,
        directory=ssd.parent.resolve(),
        _tmp=tmp,
    )


def open_system(
    path: str | os.PathLike[str],
    *,
    stop_time: float | None = None,
    base_step: float | None = None,
    algorithm: str | None = None,
    swaps: Mapping[str, str | os.PathLike[str]] | Iterable[str] | None = None,
) -> LoadedSystem:
    """Load, override and validate a system in one call; raise on any problem.

    Parameters are those of :func:`load_system` and :func:`apply_overrides`.
    On success the returned :class:`LoadedSystem` holds the overridden spec and
    must be closed by the caller; on failure its folder is already removed.

    Raises
    ------
    SystemFileError, ConfigError, ValidationError
    """
    loaded = load_system(path)
    try:
        loaded.resolve_defaults(steps=base_step is None)  # the FMUs' DefaultExperiment
        spec = apply_overrides(
            loaded.spec,
            stop_time=stop_time,
            base_step=base_step,
            algorithm=algorithm,
            swaps=swaps,
            parameter_units=loaded.parameter_units,
        )
        loaded.spec = loaded.check(spec)
    except BaseException:
        loaded.close()
        raise
    return loaded


# --------------------------------------------------------------------------- SSD reader


def _fmt_num(x: float) -> str:
    return repr(float(x))


class _SsdReader:
    """One pass over an SSD; collects problems instead of stopping at the first."""

    def __init__(
        self,
        ssd: Path,
        archive: Path | None,
        sandbox: tempfile.TemporaryDirectory[str] | None,
    ) -> None:
        self.ssd = ssd
        self.dir = ssd.parent.resolve()
        self.archive = archive
        self.sandbox = Path(sandbox.name).resolve() if sandbox is not None else None
        # Name files as the user knows them: "x.ssp!SystemStructure.ssd".
        self.label = f"{archive}!{SSD_NAME}" if archive is not None else str(ssd)
        self.problems: list[str] = []
        self.schema: list[str] = []
        self.units: dict[tuple[str, str], str] = {}

    def bad(self, msg: str, where: str | None = None) -> None:
        self.problems.append(f"{where or self.label}: {msg}")

    # -- numbers -------------------------------------------------------------
    def _float(self, el: Any, attr: str, what: str) -> float | None:
        raw = el.get(attr)
        if raw is None:
            return None
        try:
            val = xs_double(raw)  # XML Schema grammar, not Python's float()
        except ValueError:
            self.bad(f"{what}: {attr}={raw!r} is not a number")
            return None
        if not math.isfinite(val):
            self.bad(f"{what}: {attr}={raw!r} is not finite")
            return None
        return val

    # -- top level -----------------------------------------------------------
    def read(self) -> SystemSpec:
        root = _parse_xml(self.ssd)
        if _local(root) != "SystemStructureDescription":
            raise SystemFileError(self.label, f"root element is <{_local(root)}>, not an SSD")
        self.schema.extend(schema_problems(root, self.label))
        version = root.get("version")
        if version is not None and version != "1.0":
            self.bad(f"SSP version {version!r} is not 1.0")
        system = _child(root, "System")
        if system is None:
            raise SystemFileError(self.label, "no ssd:System element")
        sys_name = system.get("name") or root.get("name") or self.ssd.stem
        for conns in _children(system, "Connectors"):
            for c in _children(conns, "Connector"):
                self.bad(
                    f"system connector {c.get('name')!r}: system-level connectors are not "
                    "supported (connect components directly)"
                )

        components = self._elements(system)
        names = [c[0] for c in components]
        connections = self._connections(system, set(names))
        sys_params = self._bindings(system, "system", None, names)

        start, stop, base, algo = self._experiment(root)

        comps = []
        for name, fmu, params, step in components:
            merged = dict(params)
            merged.update(sys_params.get(name, {}))
            comps.append(Component(name=name, fmu=fmu, parameters=merged, step_size=step))
        return SystemSpec(
            name=sys_name,
            components=tuple(comps),
            connections=tuple(connections),
            start_time=start,
            stop_time=stop,
            base_step=base,
            algorithm=algo,
            source=Path(self.label) if self.archive is None else self.archive,
        )

    # -- experiment ----------------------------------------------------------
    def _experiment(self, root: Any) -> tuple[float, float, float, str]:
        start, stop, base, algo = 0.0, math.nan, math.nan, "jacobi"
        exp = _child(root, "DefaultExperiment")
        osp_base: float | None = None
        cc_base: float | None = None
        if exp is not None:
            s = self._float(exp, "startTime", "DefaultExperiment")
            start = 0.0 if s is None else s
            e = self._float(exp, "stopTime", "DefaultExperiment")
            stop = math.nan if e is None else e
            for ann in self._annotations(exp):
                typ = ann.get("type")
                if typ == OSP_ANNOTATION_TYPE:
                    alg = _child(ann, "Algorithm")
                    fixed = _child(alg, "FixedStepAlgorithm") if alg is not None else None
                    if fixed is not None:
                        osp_base = self._float(fixed, "baseStepSize", "osp:FixedStepAlgorithm")
                elif typ == ANNOTATION_TYPE:
                    ex = _child(ann, "Experiment")
                    if ex is None:
                        self.bad(f"annotation {ANNOTATION_TYPE!r}: no cc:Experiment element")
                        continue
                    cc_base = self._float(ex, "baseStepSize", "cc:Experiment")
                    a = ex.get("algorithm")
                    if a is not None:
                        algo = a
        if cc_base is not None and osp_base is not None and not _close(cc_base, osp_base):
            self.bad(
                f"base step: {ANNOTATION_TYPE} says {cc_base!r} s but {OSP_ANNOTATION_TYPE} "
                f"says {osp_base!r} s"
            )
        chosen = cc_base if cc_base is not None else osp_base
        if chosen is not None:
            base = chosen
        return start, stop, base, algo

    def _annotations(self, el: Any) -> list[Any]:
        out = []
        for anns in _children(el, "Annotations"):
            out.extend(_children(anns, "Annotation"))
        return out

    # -- components ----------------------------------------------------------
    def _elements(
        self, system: Any
    ) -> list[tuple[str, Path, dict[str, ParameterValue], float | None]]:
        out: list[tuple[str, Path, dict[str, ParameterValue], float | None]] = []
        seen: set[str] = set()
        elements = _child(system, "Elements")
        if elements is None:
            self.bad("system has no ssd:Elements (no components)")
            return out
        for el in elements:
            kind = _local(el)
            if not kind:
                continue
            name = el.get("name") or ""
            if kind != "Component":
                self.bad(f"element {name!r}: <{kind}> is not supported (only FMU components)")
                continue
            where = f"component {name!r}"
            if not name:
                self.bad("component without a name")
                continue
            if name in seen:
                self.bad(f"{where}: duplicate component name")
                continue
            seen.add(name)
            typ = el.get("type")
            if typ is not None and typ != FMU_MIME:
                self.bad(f"{where}: type {typ!r} is not supported (only {FMU_MIME})")
                continue
            src = el.get("source")
            if not src:
                self.bad(f"{where}: no source attribute")
                continue
            fmu = self._resolve(src, where)
            if fmu is None:
                continue
            params = self._bindings(el, where, name, None).get(name, {})
            step = self._component_step(el, where)
            out.append((name, fmu, params, step))
        return out

    def _resolve(self, src: str, where: str) -> Path | None:
        """Resolve a source URI reference against the SSD folder."""
        parsed = urllib.parse.urlparse(src)
        if parsed.scheme == "file":
            path = Path(urllib.request.url2pathname(parsed.path))
        elif parsed.scheme and len(parsed.scheme) > 1:
            self.bad(f"{where}: source {src!r}: URI scheme {parsed.scheme!r} is not supported")
            return None
        else:
            path = Path(urllib.parse.unquote(src))
            if not path.is_absolute():
                path = self.dir / path
        if "\x00" in str(path):
            self.bad(f"{where}: source {src!r} contains a NUL character")
            return None
        path = Path(os.path.normpath(path.absolute()))
        if self.sandbox is not None and self.sandbox not in path.resolve().parents:
            self.bad(f"{where}: source {src!r} points outside the archive")
            return None
        return path

    def _component_step(self, el: Any, where: str) -> float | None:
        cc: float | None = None
        osp: float | None = None
        for ann in self._annotations(el):
            typ = ann.get("type")
            if typ == ANNOTATION_TYPE:
                c = _child(ann, "Component")
                if c is not None:
                    cc = self._float(c, "stepSize", f"{where}: cc:Component")
            elif typ == OSP_ANNOTATION_TYPE:
                h = _child(ann, "StepSizeHint")
                if h is not None:
                    osp = self._float(h, "value", f"{where}: osp:StepSizeHint")
        if cc is not None and osp is not None and not _close(cc, osp):
            self.bad(
                f"{where}: step size: {ANNOTATION_TYPE} says {cc!r} s but "
                f"{OSP_ANNOTATION_TYPE} StepSizeHint says {osp!r} s"
            )
        return cc if cc is not None else osp

    # -- connections ---------------------------------------------------------
    def _connections(self, system: Any, names: set[str]) -> list[Connection]:
        out: list[Connection] = []
        declared = self._declared_connectors(system)
        conns = _child(system, "Connections")
        if conns is None:
            return out
        for c in _children(conns, "Connection"):
            se, sc = c.get("startElement") or "", c.get("startConnector") or ""
            ee, ec = c.get("endElement") or "", c.get("endConnector") or ""
            text = f"connection {se or '<system>'}.{sc} -> {ee or '<system>'}.{ec}"
            if not sc or not ec:
                self.bad(f"{text}: startConnector and endConnector are required")
                continue
            if not se or not ee:
                self.bad(
                    f"{text}: connects a connector of the system itself; only "
                    "component-to-component connections are supported"
                )
                continue
            ok = True
            for elem, conn in ((se, sc), (ee, ec)):
                if elem not in names:
                    self.bad(f"{text}: no component named {elem!r}")
                    ok = False
                elif elem in declared and conn not in declared[elem]:
                    self.bad(
                        f"{text}: component {elem!r} declares no connector {conn!r} "
                        "(libcosim and Ecos reject this)"
                    )
            for tr in (
                "LinearTransformation",
                "BooleanMappingTransformation",
                "IntegerMappingTransformation",
                "EnumerationMappingTransformation",
            ):
                if _child(c, tr) is not None:
                    self.bad(f"{text}: ssc:{tr} is not supported")
                    ok = False
            if ok:
                out.append(Connection(se, sc, ee, ec))
        return out

    def _declared_connectors(self, system: Any) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        elements = _child(system, "Elements")
        if elements is None:
            return out
        for el in _children(elements, "Component"):
            conns = _child(el, "Connectors")
            if conns is not None:
                out[el.get("name") or ""] = {
                    c.get("name") or "" for c in _children(conns, "Connector")
                }
        return out

    # -- parameters ----------------------------------------------------------
    def _bindings(
        self,
        owner: Any,
        where: str,
        component: str | None,
        component_names: list[str] | None,
    ) -> dict[str, dict[str, ParameterValue]]:
        """Parameter values of ``owner``'s bindings, ``{component: {var: value}}``.

        For a component (``component`` given) names are bare variable names; for
        the system (``component_names`` given) they are hierarchical
        ``<component>.<variable>`` names.
        Later bindings override earlier ones (SSP 1.0 rule).
        """
        result: dict[str, dict[str, ParameterValue]] = {}
        bindings = _child(owner, "ParameterBindings")
        if bindings is None:
            return result
        for b in _children(bindings, "ParameterBinding"):
            btype = b.get("type")
            if btype is not None and btype != SSV_MIME:
                self.bad(f"{where}: parameter binding type {btype!r} is not supported")
                continue
            if _child(b, "ParameterMapping") is not None:
                self.bad(f"{where}: ssd:ParameterMapping is not supported")
                continue
            prefix = b.get("prefix") or ""
            src = b.get("source")
            values = _child(b, "ParameterValues")
            if src and values is not None:
                self.bad(f"{where}: parameter binding has both source and ParameterValues")
                continue
            if src:
                if (b.get("sourceBase") or "SSD") != "SSD":
                    self.bad(f"{where}: sourceBase={b.get('sourceBase')!r} is not supported")
                    continue
                path = self._resolve(src, where)
                if path is None:
                    continue
                file_label = str(path) if self.archive is None else f"{self.archive}!{src}"
                if not path.is_file():
                    self.bad(f"{where}: parameter file {src!r} not found")
                    continue
                try:
                    pset = _parse_xml(path)
                except SystemFileError as exc:
                    self.problems.append(f"{file_label}: {where}: {exc.reason}")
                    continue
                self.schema.extend(schema_problems(pset, file_label))
            elif values is not None:
                pset = _child(values, "ParameterSet")
                file_label = self.label
                if pset is None:
                    self.bad(f"{where}: ssd:ParameterValues holds no ssv:ParameterSet")
                    continue
            else:
                self.bad(f"{where}: parameter binding has neither source nor ParameterValues")
                continue
            if _local(pset) != "ParameterSet":
                self.problems.append(f"{file_label}: {where}: root is not ssv:ParameterSet")
                continue
            for full, value, unit in self._parameter_set(pset, file_label, where):
                name = prefix + full
                if component is not None:
                    result.setdefault(component, {})[name] = value
                    key = (component, name)
                else:
                    comp = _split_component(name, component_names or [])
                    if comp is None:
                        self.problems.append(
                            f"{file_label}: system parameter {name!r}: names no component "
                            "(expected '<component>.<variable>')"
                        )
                        continue
                    var = name[len(comp) + 1 :]
                    result.setdefault(comp, {})[var] = value
                    key = (comp, var)
                if unit:
                    self.units[key] = unit
                else:
                    self.units.pop(key, None)
        return result

    def _parameter_set(
        self, pset: Any, file_label: str, where: str
    ) -> Iterable[tuple[str, ParameterValue, str | None]]:
        params = _child(pset, "Parameters")
        if params is None:
            self.problems.append(f"{file_label}: {where}: ssv:ParameterSet has no ssv:Parameters")
            return
        for p in _children(params, "Parameter"):
            name = p.get("name") or ""
            ctx = f"{file_label}: {where}: parameter {name!r}"
            if not name:
                self.problems.append(f"{file_label}: {where}: parameter without a name")
                continue
            typed = [c for c in p if _local(c) in _SSV_TYPES]
            if len(typed) != 1:
                others = [_local(c) for c in p if _local(c) and _local(c) != "Annotations"]
                self.problems.append(
                    f"{ctx}: needs exactly one of ssv:Real/Integer/Boolean/String/Enumeration"
                    + (f" (found {', '.join(others)})" if others else "")
                )
                continue
            tel = typed[0]
            kind = _local(tel)
            raw = tel.get("value")
            if raw is None:
                self.problems.append(f"{ctx}: ssv:{kind} has no value attribute")
                continue
            try:
                value = _SSV_TYPES[kind](raw)
            except ValueError as exc:
                self.problems.append(f"{ctx}: {exc}")
                continue
            yield name, value, tel.get("unit") if kind == "Real" else None


def _ssv_real(raw: str) -> float:
    try:
        return xs_double(raw)
    except ValueError:
        raise ValueError(f"ssv:Real value {raw!r} is not a number") from None


def _ssv_int(raw: str) -> int:
    try:
        v = xs_int(raw)
    except ValueError:
        raise ValueError(f"ssv:Integer value {raw!r} is not an integer") from None
    if not _INT32[0] <= v <= _INT32[1]:
        raise ValueError(f"ssv:Integer value {raw!r} is outside the 32-bit range")
    return v


def _ssv_bool(raw: str) -> bool:
    s = raw.strip()
    if s in ("true", "1"):
        return True
    if s in ("false", "0"):
        return False
    raise ValueError(f"ssv:Boolean value {raw!r} is not true/false/1/0")


def _ssv_str(raw: str) -> str:
    return raw


_SSV_TYPES = {
    "Real": _ssv_real,
    "Integer": _ssv_int,
    "Boolean": _ssv_bool,
    "String": _ssv_str,
    "Enumeration": _ssv_str,
}


def _split_component(name: str, components: Iterable[str]) -> str | None:
    """The longest component name ``c`` with ``name`` starting ``c + "."``."""
    best = None
    for c in components:
        if name.startswith(c + ".") and len(name) > len(c) + 1:
            if best is None or len(c) > len(best):
                best = c
    return best


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= STEP_RTOL * max(abs(a), abs(b))


# --------------------------------------------------------------------------- timing


def timing_problems(spec: SystemSpec) -> list[str]:
    """Problems of the experiment and step sizes (no FMU needed).

    Checks: start/stop finite and stop > start; base step finite and > 0; each
    component step finite, > 0 and an integer multiple of the base step
    (relative tolerance :data:`STEP_RTOL`); the interval a whole number of base
    steps; a known algorithm.

    Returns
    -------
    list of str
        One line per problem, naming the file and component.
    """
    src = spec.source or spec.name
    out: list[str] = []
    if not math.isfinite(spec.start_time):
        out.append(f"{src}: start time {spec.start_time!r} s is not finite")
    if math.isnan(spec.stop_time):
        out.append(f"{src}: no stop time (set DefaultExperiment stopTime or --stop-time)")
    elif not math.isfinite(spec.stop_time):
        out.append(f"{src}: stop time {spec.stop_time!r} s is not finite")
    elif math.isfinite(spec.start_time) and spec.stop_time <= spec.start_time:
        out.append(
            f"{src}: stop time {spec.stop_time!r} s is not after start time {spec.start_time!r} s"
        )
    base = spec.base_step
    base_ok = math.isfinite(base) and base > 0
    if math.isnan(base):
        out.append(
            f"{src}: no base step (set the {ANNOTATION_TYPE} or {OSP_ANNOTATION_TYPE} "
            "annotation, a DefaultExperiment stepSize in the FMUs, or --step)"
        )
    elif not base_ok:
        out.append(f"{src}: base step {base!r} s must be finite and > 0")
    if spec.algorithm not in ALGORITHMS:
        out.append(f"{src}: algorithm {spec.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    if base_ok and math.isfinite(spec.start_time) and math.isfinite(spec.stop_time):
        span = spec.stop_time - spec.start_time
        exact_span = _exact(spec.stop_time) - _exact(spec.start_time)
        too_many = _tick_range(exact_span, base) if exact_span > 0 else ""
        if too_many:
            out.append(
                f"{src}: stop time {spec.stop_time!r} s is {too_many} after the start time "
                f"{spec.start_time!r} s, more than the limit of {MAX_TICK_COUNT} ticks"
            )
        elif span > 0 and _ticks(span, base) is None:
            out.append(f"{src}: interval {span!r} s is not a whole number of base steps {base!r} s")
    for c in spec.components:
        h = c.step_size
        if h is None:
            continue
        where = f"{src}: component {c.name!r}"
        if not (math.isfinite(h) and h > 0):
            out.append(f"{where}: step size {h!r} s must be finite and > 0")
        elif base_ok and _tick_range(h, base):
            out.append(
                f"{where}: step size {h!r} s is {_tick_range(h, base)}, more than the limit "
                f"of {MAX_TICK_COUNT} ticks"
            )
        elif base_ok and _ticks(h, base) is None:
            out.append(
                f"{where}: step size {h!r} s is not an integer multiple of the base step {base!r} s"
            )
    return out


def _exact(x: float) -> Fraction:
    """``x`` as the exact decimal it prints as (``repr``), as the tick arithmetic reads it."""
    return Fraction(repr(float(x)))


def _tick_range(duration: float | Fraction, base: float) -> str:
    """``"<n> base steps of <base> s"`` if ``duration / base`` exceeds
    :data:`MAX_TICK_COUNT` (a signed 64-bit count), else ``""``.

    ``duration`` (> 0) may be an exact Fraction (a span whose float overflows).
    """
    d = duration if isinstance(duration, Fraction) else _exact(duration)
    ratio = d / _exact(base)
    if ratio <= MAX_TICK_COUNT:
        return ""
    digits = str(int(ratio))  # no float: the count may exceed the float range
    return f"{digits[0]}.{digits[1:3]}e+{len(digits) - 1} base steps of {base!r} s"


def _ticks(duration: float, base: float) -> int | None:
    """``duration / base`` as a positive integer, or None if not a whole multiple.

    Both numbers are read as the exact decimals they print as (``repr``), and
    the quotient may miss an integer ``n`` by ``STEP_RTOL * max(1, n)`` ticks:
    the same rule as the engine's clock (``crane_cosim.master.engine.schedule``).
    """
    q = _exact(duration) / _exact(base)
    n = round(q)
    if n < 1 or n > MAX_TICK_COUNT or abs(q - n) > STEP_RTOL * max(1, n):
        return None
    return int(n)


def step_factors(spec: SystemSpec) -> dict[str, dict[str, int | None]]:
    """Decimation factor (component step / base step) as each master computes it.

    Reproduces, in the same floating-point arithmetic, how our engine (integer
    ticks, rounding with :data:`STEP_RTOL`), libcosim (times truncated to integer
    nanoseconds, then integer division) and Ecos 0.7 (``ceil(hint / base)``)
    turn the written step sizes into a factor.

    Returns
    -------
    dict
        ``{component: {"crane": k, "libcosim": k, "ecos": k}}``; None where the
        factor is undefined (no positive finite step).
    """
    out: dict[str, dict[str, int | None]] = {}
    base = spec.base_step
    for c in spec.components:
        h = base if c.step_size is None else c.step_size
        if not (math.isfinite(base) and base > 0 and math.isfinite(h) and h > 0):
            out[c.name] = {"crane": None, "libcosim": None, "ecos": None}
            continue
        ours = 1 if c.step_size is None else _ticks(h, base)
        base_ns = int(base * 1e9)  # std::chrono::duration_cast truncates toward zero
        h_ns = int(h * 1e9)
        if c.step_size is None:
            lib = 1
        elif base_ns <= 0:
            lib = None
        else:
            lib = max(1, h_ns // base_ns) if h_ns % base_ns == 0 else None
        ecos = 1 if c.step_size is None else max(1, math.ceil(h / base))
        out[c.name] = {"crane": ours, "libcosim": lib, "ecos": ecos}
    return out


# --------------------------------------------------------------------------- validation


_CAUSALITY_SETTABLE = {"parameter", "input"}


@dataclass
class _Md:
    variables: dict[str, Any]
    enum_items: dict[str, dict[str, int]]
    units: dict[str, Any] = field(default_factory=dict)  # name -> master.units.UnitMeaning


def _read_md(fmu: Path, name: str, cache: dict[Path, _Md | str]) -> _Md | str:
    """The FMU's variables, or a one-line problem (never raises)."""
    if fmu in cache:
        return cache[fmu]
    res: _Md | str
    if not fmu.exists():
        res = f"{fmu}: component {name!r}: FMU not found"
    elif not fmu.is_file():
        res = f"{fmu}: component {name!r}: FMU is not a file"
    elif not zipfile.is_zipfile(fmu):
        res = f"{fmu}: component {name!r}: FMU is not a zip archive (or it is truncated)"
    else:
        res = _read_md_zip(fmu, name)
    cache[fmu] = res
    return res


def _read_md_zip(fmu: Path, name: str) -> _Md | str:
    import fmpy  # local import: fmpy is only needed for validation

    where = f"{fmu}: component {name!r}"
    try:
        with zipfile.ZipFile(fmu) as zf:
            unsafe = _unsafe_entry(zf)
            if unsafe:
                return f"{where}: FMU {unsafe}"
            if "modelDescription.xml" not in zf.namelist():
                return f"{where}: FMU has no modelDescription.xml"
            zf.getinfo("modelDescription.xml")
            raw = zf.read("modelDescription.xml")  # CRC check: truncated archives fail here
        parser = etree.XMLParser(resolve_entities=False, no_network=True)
        version = etree.fromstring(raw, parser).get("fmiVersion")
        if version not in _FMI_VERSIONS:
            return f"{where}: FMI version {version!r} is not 2.0 or 3.0"
        md = fmpy.read_model_description(str(fmu), validate=False)
    except Exception as exc:  # any failure reading a foreign file is a problem
        msg = " ".join(str(exc).split()) or type(exc).__name__
        return f"{where}: cannot read modelDescription.xml: {msg}"
    if md.fmiVersion not in _FMI_VERSIONS:
        return f"{where}: FMI version {md.fmiVersion!r} is not 2.0 or 3.0"
    if md.coSimulation is None:
        return f"{where}: FMU does not support co-simulation"
    variables = {v.name: _as_fmi2_type(v) for v in md.modelVariables}
    enums: dict[str, dict[str, int]] = {}
    for t in getattr(md, "typeDefinitions", []) or []:
        items = getattr(t, "items", None)
        if items:
            enums[t.name] = {i.name: int(i.value) for i in items}
    return _Md(variables, enums, unit_table(md))


_FMI_VERSIONS = ("2.0", "3.0")
#: FMI 3.0 variable types -> the FMI 2.0 type the checks compare (Real, Integer, ...).
_FMI3_AS_FMI2 = {
    **dict.fromkeys(("Float32", "Float64"), "Real"),
    **dict.fromkeys(
        ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"), "Integer"
    ),
}


def _as_fmi2_type(v: Any) -> Any:
    """The variable itself (FMI 2.0), or a copy typed Real / Integer (FMI 3.0 Float64 ...)."""
    if v.type not in _FMI3_AS_FMI2:
        return v
    out = copy.copy(v)
    out.type = _FMI3_AS_FMI2[v.type]
    return out


def _unit(v: Any) -> str | None:
    u = getattr(v, "unit", None)
    if not u and getattr(v, "declaredType", None) is not None:
        u = getattr(v.declaredType, "unit", None)
    return u or None


def _bound(v: Any, attr: str) -> float | None:
    """The variable's ``min`` / ``max`` (or its declared type's) as a float, if declared."""
    raw = getattr(v, attr, None)
    if raw is None and getattr(v, "declaredType", None) is not None:
        raw = getattr(v.declaredType, attr, None)
    try:
        return None if raw is None else float(raw)
    except (TypeError, ValueError):
        return None


def _range_problem(v: Any, value: float) -> str | None:
    lo, hi = _bound(v, "min"), _bound(v, "max")
    if lo is not None and value < lo:
        return f"value {value!r} is below the variable's min {lo!r}"
    if hi is not None and value > hi:
        return f"value {value!r} is above the variable's max {hi!r}"
    return None


def _value_problem(v: Any, value: ParameterValue, md: _Md) -> str | None:
    bad = _type_problem(v, value, md)
    if bad is None and v.type in ("Real", "Integer"):
        bad = _range_problem(v, float(value))
    return bad


def _type_problem(v: Any, value: ParameterValue, md: _Md) -> str | None:
    t = v.type
    if t == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{_kind(value)} value {value!r} for a Real variable"
        if not math.isfinite(float(value)):
            return f"value {value!r} is not finite"
    elif t == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            return f"{_kind(value)} value {value!r} for an Integer variable"
    elif t == "Boolean":
        if not isinstance(value, bool):
            return f"{_kind(value)} value {value!r} for a Boolean variable"
    elif t == "String":
        if not isinstance(value, str):
            return f"{_kind(value)} value {value!r} for a String variable"
    elif t == "Enumeration":
        dt = getattr(v, "declaredType", None)
        items = md.enum_items.get(getattr(dt, "name", ""), {})
        if isinstance(value, bool) or not isinstance(value, int | str):
            return f"{_kind(value)} value {value!r} for an Enumeration variable"
        if items and isinstance(value, str) and value not in items:
            return f"{value!r} is not an item of enumeration {dt.name!r}"
        if items and isinstance(value, int) and value not in items.values():
            return f"{value!r} is not a value of enumeration {dt.name!r}"
    return None


def _kind(value: object) -> str:
    return {bool: "Boolean", int: "Integer", float: "Real", str: "String"}.get(
        type(value), type(value).__name__
    )


def validate_system(
    spec: SystemSpec,
    *,
    parameter_units: Mapping[tuple[str, str], str] | None = None,
    components: Iterable[str] | None = None,
) -> list[str]:
    """Check a system against its FMUs and return every problem found.

    Reads each FMU's ``modelDescription.xml`` (nothing is instantiated) and
    checks: the FMU exists, is a readable FMI 2.0 or 3.0 co-simulation FMU; every
    connection names known components and variables, starts at an ``output``
    and ends at an ``input`` of the same type (no Integer->Real conversion,
    as in libcosim and Ecos), with equal units where both declare one; no
    input has two sources; every parameter names a variable of causality
    ``parameter`` (variability fixed or tunable) or ``input`` (a start value),
    with a value of the variable's type and, where the SSV declared a unit, the
    variable's unit; plus :func:`timing_problems`.

    Parameters
    ----------
    spec : SystemSpec
    parameter_units : mapping, optional
        ``{(component, variable): unit}`` declared in SSV files
        (:attr:`LoadedSystem.parameter_units`).
    components : iterable of str, optional
        Restrict the FMU checks to connections and parameters touching these
        components (used to check a swapped FMU); default: all.

    Returns
    -------
    list of str
        One line per problem, naming the file, component and variable; empty
        if the system is valid.
    """
    units = dict(parameter_units or {})
    focus = None if components is None else set(components)
    src = spec.source or spec.name
    problems: list[str] = [] if focus is not None else timing_problems(spec)
    cache: dict[Path, _Md | str] = {}
    by_name: dict[str, Component] = {}
    for c in spec.components:
        if c.name in by_name:
            problems.append(f"{src}: component {c.name!r}: duplicate component name")
        by_name[c.name] = c
    mds: dict[str, _Md | None] = {}
    for c in spec.components:
        if focus is not None and c.name not in focus:
            continue
        md = _read_md(Path(c.fmu), c.name, cache)
        if isinstance(md, str):
            problems.append(md)
            mds[c.name] = None
        else:
            mds[c.name] = md

    def md_of(name: str) -> _Md | None:
        if name not in mds:
            c = by_name.get(name)
            if c is None:
                return None
            md = _read_md(Path(c.fmu), name, cache)
            mds[name] = None if isinstance(md, str) else md
        return mds[name]

    sources: dict[tuple[str, str], list[Connection]] = {}
    for conn in spec.connections:
        touched = {conn.start_component, conn.end_component}
        sources.setdefault((conn.end_component, conn.end_variable), []).append(conn)
        if focus is not None and not touched & focus:
            continue
        where = f"{src}: connection {conn}"
        ends = []
        for comp, var, want in (
            (conn.start_component, conn.start_variable, "output"),
            (conn.end_component, conn.end_variable, "input"),
        ):
            if comp not in by_name:
                problems.append(f"{where}: no component named {comp!r}")
                ends.append(None)
                continue
            md = md_of(comp)
            if md is None:
                ends.append(None)  # already reported as an FMU problem
                continue
            v = md.variables.get(var)
            if v is None:
                problems.append(
                    f"{where}: component {comp!r} ({Path(by_name[comp].fmu).name}) has no "
                    f"variable {var!r}"
                )
                ends.append(None)
                continue
            if v.causality != want:
                problems.append(
                    f"{where}: component {comp!r} variable {var!r} has causality "
                    f"{v.causality!r}, needs {want!r}"
                )
            ends.append(v)
        a, b = ends
        if a is not None and b is not None:
            if a.type != b.type:
                problems.append(
                    f"{where}: type mismatch {a.type} -> {b.type} (component "
                    f"{conn.end_component!r} variable {conn.end_variable!r})"
                )
            ua, ub = _unit(a), _unit(b)
            ma, mb = md_of(conn.start_component), md_of(conn.end_component)
            why = ua and ub and ma and mb and unit_difference(ua, ma.units, ub, mb.units)
            if why:  # compared by base units, factor and offset, not by spelling
                problems.append(
                    f"{where}: unit mismatch {ua!r} -> {ub!r}: {why} (component "
                    f"{conn.end_component!r} variable {conn.end_variable!r})"
                )
    for (comp, var), conns in sources.items():
        if len(conns) > 1 and (focus is None or comp in focus):
            srcs = ", ".join(f"{c.start_component}.{c.start_variable}" for c in conns)
            problems.append(
                f"{src}: component {comp!r} variable {var!r}: input has {len(conns)} sources "
                f"({srcs})"
            )

    for c in spec.components:
        if focus is not None and c.name not in focus:
            continue
        md = mds.get(c.name)
        if md is None:
            continue
        for var, value in c.parameters.items():
            where = f"{src}: component {c.name!r} parameter {var!r}"
            v = md.variables.get(var)
            if v is None:
                problems.append(f"{where}: {Path(c.fmu).name} has no such variable")
                continue
            if v.causality not in _CAUSALITY_SETTABLE:
                problems.append(
                    f"{where}: causality {v.causality!r} cannot be set (needs 'parameter' "
                    "or 'input')"
                )
                continue
            if v.variability not in ("fixed", "tunable") and v.causality == "parameter":
                problems.append(f"{where}: variability {v.variability!r} cannot be set")
                continue
            bad = _value_problem(v, value, md)
            if bad:
                problems.append(f"{where}: {bad}")
                continue
            pu, vu = units.get((c.name, var)), _unit(v)
            if pu and vu and pu != vu:
                problems.append(f"{where}: value given in {pu!r} but the variable is in {vu!r}")
    return problems


# --------------------------------------------------------------------------- overrides


def apply_overrides(
    spec: SystemSpec,
    *,
    stop_time: float | None = None,
    base_step: float | None = None,
    algorithm: str | None = None,
    swaps: Mapping[str, str | os.PathLike[str]] | Iterable[str] | None = None,
    parameter_units: Mapping[tuple[str, str], str] | None = None,
) -> SystemSpec:
    """Return a copy of ``spec`` with command-line overrides applied.

    Parameters
    ----------
    spec : SystemSpec
    stop_time : float, optional
        New stop time [s] (``--stop-time``).
    base_step : float, optional
        New base step [s] (``--step``); component steps are kept.
    algorithm : {"jacobi", "gauss-seidel"}, optional
        New orchestration algorithm (``--algorithm``).
    swaps : mapping or iterable of str, optional
        ``{instance: fmu_path}`` or ``["INSTANCE=FILE.fmu", ...]`` (``--swap``):
        replace the FMU of a component. The new FMU is checked at once against the connections
        and parameters of that component.
    parameter_units : mapping, optional
        SSV units, passed on to the swap check.

    Returns
    -------
    SystemSpec

    Raises
    ------
    ConfigError
        A value is invalid (non-finite, <= 0, unknown algorithm or instance)
        or the resulting timing is inconsistent (steps not multiples, stop
        before start).
    ValidationError
        A swapped FMU does not fit; the message gives the first reason, and
        ``problems`` all of them.
    """
    changes: dict[str, Any] = {}
    if stop_time is not None:
        st = _finite("--stop-time", stop_time)
        changes["stop_time"] = st
    if base_step is not None:
        h = _finite("--step", base_step)
        if h <= 0:
            raise ConfigError(f"--step {base_step!r}: base step must be > 0 s")
        changes["base_step"] = h
    if algorithm is not None:
        if algorithm not in ALGORITHMS:
            raise ConfigError(f"--algorithm {algorithm!r}: must be one of {', '.join(ALGORITHMS)}")
        changes["algorithm"] = algorithm
    swapped: list[str] = []
    swap_map = parse_swaps(swaps)
    if swap_map:
        names = {c.name for c in spec.components}
        comps = list(spec.components)
        for inst, fmu in swap_map.items():
            if inst not in names:
                raise ConfigError(
                    f"--swap {inst}={fmu}: no component named {inst!r} "
                    f"(known: {', '.join(sorted(names))})"
                )
            path = Path(fmu).absolute()
            if not path.is_file():
                raise ConfigError(f"--swap {inst}={fmu}: file not found")
            comps = [replace(c, fmu=path) if c.name == inst else c for c in comps]
            swapped.append(inst)
        changes["components"] = tuple(comps)
    new = replace(spec, **changes)
    timing = timing_problems(new)
    if timing and changes.keys() & {"stop_time", "base_step", "algorithm"}:
        given = ", ".join(
            f"{opt} {changes[key]!r}" if key != "algorithm" else f"{opt} {changes[key]}"
            for key, opt in (
                ("stop_time", "--stop-time"),
                ("base_step", "--step"),
                ("algorithm", "--algorithm"),
            )
            if key in changes
        )
        raise ConfigError(
            f"after {given}: {timing[0]}"
            + (f" (+{len(timing) - 1} more)" if len(timing) > 1 else ""),
            timing,
        )
    if swapped:
        problems = validate_system(new, parameter_units=parameter_units, components=swapped)
        if problems:
            inst = swapped[0] if len(swapped) == 1 else ",".join(swapped)
            err = ValidationError(problems, new.source)
            err.message = f"--swap {inst} refused: {problems[0]}" + (
                f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
            )
            err.args = (err.message,)
            raise err
    return new


def parse_swaps(
    items: Mapping[str, str | os.PathLike[str]] | Iterable[str] | None,
) -> dict[str, Path]:
    """Turn ``--swap INSTANCE=FILE.fmu`` strings (or a mapping) into ``{instance: Path}``.

    Raises
    ------
    ConfigError
        An item is not ``INSTANCE=FILE`` or an instance is given twice.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        return {str(k): Path(v) for k, v in items.items()}
    out: dict[str, Path] = {}
    for item in items:
        inst, sep, file = str(item).partition("=")
        if not sep or not inst.strip() or not file.strip():
            raise ConfigError(f"--swap {item!r}: expected INSTANCE=FILE.fmu")
        if inst.strip() in out:
            raise ConfigError(f"--swap {item!r}: instance {inst.strip()!r} swapped twice")
        out[inst.strip()] = Path(file.strip())
    return out


def _finite(opt: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{opt} {value!r}: not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{opt} {value!r}: must be finite")
    return v


# --------------------------------------------------------------------------- writer


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _md_or_none(fmu: Path) -> _Md | None:
    res = _read_md(Path(fmu), "", {})
    return None if isinstance(res, str) else res


_TYPE_OF_PY = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}


def _ssv_type(value: ParameterValue, var: Any | None) -> str:
    if var is not None and var.type in ("Real", "Integer", "Boolean", "String"):
        if not (var.type == "Real" and isinstance(value, bool)):
            return var.type
    if var is not None and var.type == "Enumeration":
        return (
            "Integer" if isinstance(value, int) and not isinstance(value, bool) else "Enumeration"
        )
    return _TYPE_OF_PY.get(type(value), "String")


def _ssv_text(value: ParameterValue, kind: str) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    return str(value)


def _parameter_set_el(name: str, params: Mapping[str, ParameterValue], md: _Md | None) -> Any:
    pset = etree.Element(_q(NS_SSV, "ParameterSet"), nsmap={"ssv": NS_SSV})
    pset.set("version", "1.0")
    pset.set("name", name)
    plist = etree.SubElement(pset, _q(NS_SSV, "Parameters"))
    for var, value in params.items():
        p = etree.SubElement(plist, _q(NS_SSV, "Parameter"), name=var)
        v = md.variables.get(var) if md is not None else None
        kind = _ssv_type(value, v)
        el = etree.SubElement(p, _q(NS_SSV, kind))
        el.set("value", _ssv_text(value, kind))
    return pset


def _connector_type(md: _Md | None, var: str) -> str:
    v = md.variables.get(var) if md is not None else None
    t = getattr(v, "type", "Real")
    # libcosim cannot read Enumeration connectors; FMI 2.0 enumerations are integers.
    return "Integer" if t == "Enumeration" else (t if t in _TYPE_OF_PY.values() else "Real")


def _uri_ref(target: Path, base: Path) -> str:
    rel = os.path.relpath(Path(target).absolute(), base.absolute())
    return urllib.parse.quote(PurePosixPath(*Path(rel).parts).as_posix(), safe="/._-~")


def write_ssd(
    spec: SystemSpec,
    path: str | os.PathLike[str],
    *,
    sources: Mapping[str, str] | None = None,
    parameter_files: Mapping[str, str] | None = None,
    parameter_set: str = DEFAULT_PARAMETER_SET,
    check_compatibility: bool = True,
) -> Path:
    """Write ``spec`` as an SSP 1.0 ``SystemStructure.ssd``.

    The file carries, for the same steps and parameters:

    - ``ssd:DefaultExperiment`` startTime/stopTime;
    - our ``org.crane-cosim`` annotation (``cc:Experiment baseStepSize algorithm``
      and per component ``cc:Component stepSize``);
    - the OSP annotation read by libcosim and Ecos
      (``osp:FixedStepAlgorithm baseStepSize``, ``osp:StepSizeHint value``);
    - one ``ssd:ParameterBinding`` per component holding an
      ``ssv:ParameterSet`` named ``parameter_set`` with bare variable names
      (inline, or in an ``.ssv`` file if listed in ``parameter_files``).

    Parameters
    ----------
    spec : SystemSpec
    path : str or Path
        The ``.ssd`` file to write (its folder is created).
    sources : mapping, optional
        ``{component: source URI}`` to write instead of the relative path
        from the SSD folder to ``Component.fmu``.
    parameter_files : mapping, optional
        ``{component: "x.ssv"}``: write that component's parameters to this
        file (relative to the SSD folder) and bind it by ``source``.
    parameter_set : str
        Name of every parameter set (Ecos applies a set only when asked for it
        by name; libcosim applies each component's first set by default).
    check_compatibility : bool
        If True, raise :class:`ConfigError` when libcosim or Ecos would derive
        a different step factor from the written numbers than our engine.

    Returns
    -------
    Path
        The written file.
    """
    out = Path(path)
    if check_compatibility:
        _check_compat(spec)
    base_dir = out.parent.absolute()
    sources = dict(sources or {})
    pfiles = dict(parameter_files or {})
    names = {c.name for c in spec.components}
    for key in (*sources, *pfiles):
        if key not in names:
            raise ConfigError(f"write_ssd: no component named {key!r}")

    root = etree.Element(_q(NS_SSD, "SystemStructureDescription"), nsmap=_NSMAP)
    root.set("version", "1.0")
    root.set("name", spec.name)
    system = etree.SubElement(root, _q(NS_SSD, "System"), name=spec.name)
    elements = etree.SubElement(system, _q(NS_SSD, "Elements"))
    connectors: dict[str, dict[str, str]] = {c.name: {} for c in spec.components}
    for conn in spec.connections:
        connectors.setdefault(conn.start_component, {})[conn.start_variable] = "output"
        connectors.setdefault(conn.end_component, {})[conn.end_variable] = "input"
    extra_files: list[tuple[Path, Any]] = []
    for c in spec.components:
        md = _md_or_none(Path(c.fmu))
        comp = etree.SubElement(elements, _q(NS_SSD, "Component"), name=c.name)
        comp.set("type", FMU_MIME)
        comp.set("source", sources.get(c.name) or _uri_ref(Path(c.fmu), base_dir))
        if connectors[c.name]:
            conns_el = etree.SubElement(comp, _q(NS_SSD, "Connectors"))
            for var, kind in connectors[c.name].items():
                cel = etree.SubElement(conns_el, _q(NS_SSD, "Connector"), name=var, kind=kind)
                etree.SubElement(cel, _q(NS_SSC, _connector_type(md, var)))
        if c.parameters:
            pb = etree.SubElement(
                etree.SubElement(comp, _q(NS_SSD, "ParameterBindings")),
                _q(NS_SSD, "ParameterBinding"),
            )
            pset = _parameter_set_el(parameter_set, c.parameters, md)
            if c.name in pfiles:
                pb.set("source", pfiles[c.name])
                extra_files.append((base_dir / pfiles[c.name], pset))
            else:
                etree.SubElement(pb, _q(NS_SSD, "ParameterValues")).append(pset)
        if c.step_size is not None:
            anns = etree.SubElement(comp, _q(NS_SSD, "Annotations"))
            a1 = etree.SubElement(anns, _q(NS_SSC, "Annotation"), type=ANNOTATION_TYPE)
            etree.SubElement(a1, _q(NS_CC, "Component"), stepSize=_fmt_num(c.step_size))
            a2 = etree.SubElement(anns, _q(NS_SSC, "Annotation"), type=OSP_ANNOTATION_TYPE)
            etree.SubElement(a2, _q(NS_OSP, "StepSizeHint"), value=_fmt_num(c.step_size))
    if spec.connections:
        conns_el = etree.SubElement(system, _q(NS_SSD, "Connections"))
        for conn in spec.connections:
            etree.SubElement(
                conns_el,
                _q(NS_SSD, "Connection"),
                startElement=conn.start_component,
                startConnector=conn.start_variable,
                endElement=conn.end_component,
                endConnector=conn.end_variable,
            )
    exp = etree.SubElement(root, _q(NS_SSD, "DefaultExperiment"))
    exp.set("startTime", _fmt_num(spec.start_time))
    if not math.isnan(spec.stop_time):
        exp.set("stopTime", _fmt_num(spec.stop_time))
    anns = etree.SubElement(exp, _q(NS_SSD, "Annotations"))
    if not math.isnan(spec.base_step):
        a = etree.SubElement(anns, _q(NS_SSC, "Annotation"), type=OSP_ANNOTATION_TYPE)
        alg = etree.SubElement(a, _q(NS_OSP, "Algorithm"))
        etree.SubElement(
            alg, _q(NS_OSP, "FixedStepAlgorithm"), baseStepSize=_fmt_num(spec.base_step)
        )
    a = etree.SubElement(anns, _q(NS_SSC, "Annotation"), type=ANNOTATION_TYPE)
    ex = etree.SubElement(a, _q(NS_CC, "Experiment"), algorithm=spec.algorithm)
    if not math.isnan(spec.base_step):
        ex.set("baseStepSize", _fmt_num(spec.base_step))

    out.parent.mkdir(parents=True, exist_ok=True)
    etree.ElementTree(root).write(
        str(out), xml_declaration=True, encoding="UTF-8", pretty_print=True
    )
    for file, pset in extra_files:
        file.parent.mkdir(parents=True, exist_ok=True)
        etree.ElementTree(pset).write(
            str(file), xml_declaration=True, encoding="UTF-8", pretty_print=True
        )
    return out


def _check_compat(spec: SystemSpec) -> None:
    bad = []
    for name, f in step_factors(spec).items():
        if f["crane"] is None:
            continue  # timing_problems reports it at validation
        if f["libcosim"] != f["crane"] or f["ecos"] != f["crane"]:
            bad.append(
                f"component {name!r}: step factor crane={f['crane']} libcosim={f['libcosim']} "
                f"ecos={f['ecos']}"
            )
    if bad:
        raise ConfigError("libcosim/Ecos would run different steps: " + "; ".join(bad), bad)


def write_ssp(
    spec: SystemSpec,
    path: str | os.PathLike[str],
    *,
    parameter_files: bool = True,
    parameter_set: str = DEFAULT_PARAMETER_SET,
    check_compatibility: bool = True,
) -> Path:
    """Pack ``spec`` into an ``.ssp`` archive with its FMUs (and ``.ssv`` files).

    Layout: ``SystemStructure.ssd`` at the root, FMUs in ``resources/``
    (``<file name>.fmu``, made unique when two differ), and with
    ``parameter_files`` one ``resources/<component>.ssv`` per component that has
    parameters.

    Parameters
    ----------
    spec : SystemSpec
    path : str or Path
        The archive to write.
    parameter_files : bool
        True: parameters in ``.ssv`` files; False: inline in the SSD.
    parameter_set, check_compatibility
        As in :func:`write_ssd`.

    Returns
    -------
    Path
        The written archive.

    Raises
    ------
    ConfigError
        An FMU file is missing, or the steps are not portable (see
        :func:`write_ssd`).
    """
    out = Path(path)
    with tempfile.TemporaryDirectory(prefix="crane-ssp-w-") as tmp:
        root = Path(tmp)
        res = root / "resources"
        res.mkdir()
        names: dict[Path, str] = {}
        srcs: dict[str, str] = {}
        for c in spec.components:
            fmu = Path(c.fmu).absolute()
            if fmu not in names:
                if not fmu.is_file():
                    raise ConfigError(f"write_ssp: component {c.name!r}: FMU {fmu} not found")
                stem, n = fmu.stem, 1
                cand = f"{stem}.fmu"
                while cand in names.values():
                    n += 1
                    cand = f"{stem}_{n}.fmu"
                names[fmu] = cand
                shutil.copyfile(fmu, res / cand)
            srcs[c.name] = f"resources/{urllib.parse.quote(names[fmu])}"
        pf = (
            {
                c.name: f"resources/{urllib.parse.quote(c.name)}.ssv"
                for c in spec.components
                if c.parameters
            }
            if parameter_files
            else None
        )
        # Read types from the copies (same content) so the SSD lists correct kinds.
        local = replace(
            spec,
            components=tuple(
                replace(c, fmu=res / names[Path(c.fmu).absolute()]) for c in spec.components
            ),
        )
        write_ssd(
            local,
            root / SSD_NAME,
            sources=srcs,
            parameter_files=pf,
            parameter_set=parameter_set,
            check_compatibility=check_compatibility,
        )
        out.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted(root.rglob("*")):
                if file.is_file():
                    zf.write(file, file.relative_to(root).as_posix())
    return out
