"""Reading SSP 1.0 systems (``.ssp`` archives, folders, ``.ssd`` files) into plain data.

The layer follows *parse, validate, then build*: :func:`load_system` reads a
system into a frozen :class:`~crane_cosim.master.system.SystemSpec` and collects every
problem in :attr:`LoadedSystem.problems` (only a file that cannot be read at
all raises :class:`~crane_cosim.master.errors.SystemFileError`); :func:`open_system` also
applies the overrides and validates. Times are in seconds [s].
"""

from __future__ import annotations

import math
import os
import tempfile
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import SystemFileError, ValidationError
from ..numbers import xs_double, xs_int
from ..system import Component, Connection, ParameterValue, SystemSpec
from .annotations import read_component_step, read_experiment_step
from .files import _parse_xml, _safe_extract, schema_problems
from .names import FMU_MIME, SSD_NAME, SSV_MIME, child, children, local
from .overrides import apply_overrides
from .validate import validate_system

__all__ = ["LoadedSystem", "load_system", "open_system"]

_INT32 = (-(2**31), 2**31 - 1)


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
        from ..default_experiment import resolve_default_experiment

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
        if local(root) != "SystemStructureDescription":
            raise SystemFileError(self.label, f"root element is <{local(root)}>, not an SSD")
        self.schema.extend(schema_problems(root, self.label))
        version = root.get("version")
        if version is not None and version != "1.0":
            self.bad(f"SSP version {version!r} is not 1.0")
        system = child(root, "System")
        if system is None:
            raise SystemFileError(self.label, "no ssd:System element")
        sys_name = system.get("name") or root.get("name") or self.ssd.stem
        for conns in children(system, "Connectors"):
            for c in children(conns, "Connector"):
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
        exp = child(root, "DefaultExperiment")
        if exp is not None:
            s = self._float(exp, "startTime", "DefaultExperiment")
            start = 0.0 if s is None else s
            e = self._float(exp, "stopTime", "DefaultExperiment")
            stop = math.nan if e is None else e
            chosen, a = read_experiment_step(exp, self._float, self.bad)
            if chosen is not None:
                base = chosen
            if a is not None:
                algo = a
        return start, stop, base, algo

    # -- components ----------------------------------------------------------
    def _elements(
        self, system: Any
    ) -> list[tuple[str, Path, dict[str, ParameterValue], float | None]]:
        out: list[tuple[str, Path, dict[str, ParameterValue], float | None]] = []
        seen: set[str] = set()
        elements = child(system, "Elements")
        if elements is None:
            self.bad("system has no ssd:Elements (no components)")
            return out
        for el in elements:
            kind = local(el)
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
        return read_component_step(el, where, self._float, self.bad)

    # -- connections ---------------------------------------------------------
    def _connections(self, system: Any, names: set[str]) -> list[Connection]:
        out: list[Connection] = []
        declared = self._declared_connectors(system)
        conns = child(system, "Connections")
        if conns is None:
            return out
        for c in children(conns, "Connection"):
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
                if child(c, tr) is not None:
                    self.bad(f"{text}: ssc:{tr} is not supported")
                    ok = False
            if ok:
                out.append(Connection(se, sc, ee, ec))
        return out

    def _declared_connectors(self, system: Any) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {}
        elements = child(system, "Elements")
        if elements is None:
            return out
        for el in children(elements, "Component"):
            conns = child(el, "Connectors")
            if conns is not None:
                out[el.get("name") or ""] = {
                    c.get("name") or "" for c in children(conns, "Connector")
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
        bindings = child(owner, "ParameterBindings")
        if bindings is None:
            return result
        for b in children(bindings, "ParameterBinding"):
            btype = b.get("type")
            if btype is not None and btype != SSV_MIME:
                self.bad(f"{where}: parameter binding type {btype!r} is not supported")
                continue
            if child(b, "ParameterMapping") is not None:
                self.bad(f"{where}: ssd:ParameterMapping is not supported")
                continue
            prefix = b.get("prefix") or ""
            src = b.get("source")
            values = child(b, "ParameterValues")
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
                pset = child(values, "ParameterSet")
                file_label = self.label
                if pset is None:
                    self.bad(f"{where}: ssd:ParameterValues holds no ssv:ParameterSet")
                    continue
            else:
                self.bad(f"{where}: parameter binding has neither source nor ParameterValues")
                continue
            if local(pset) != "ParameterSet":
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
        params = child(pset, "Parameters")
        if params is None:
            self.problems.append(f"{file_label}: {where}: ssv:ParameterSet has no ssv:Parameters")
            return
        for p in children(params, "Parameter"):
            name = p.get("name") or ""
            ctx = f"{file_label}: {where}: parameter {name!r}"
            if not name:
                self.problems.append(f"{file_label}: {where}: parameter without a name")
                continue
            typed = [c for c in p if local(c) in _SSV_TYPES]
            if len(typed) != 1:
                others = [local(c) for c in p if local(c) and local(c) != "Annotations"]
                self.problems.append(
                    f"{ctx}: needs exactly one of ssv:Real/Integer/Boolean/String/Enumeration"
                    + (f" (found {', '.join(others)})" if others else "")
                )
                continue
            tel = typed[0]
            kind = local(tel)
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
