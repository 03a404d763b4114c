"""Validation of a system against its FMUs' model descriptions.

:func:`validate_system` reads each FMU's ``modelDescription.xml`` (nothing is
instantiated) and returns *every* problem as one line naming the file, the
component and the variable.
"""

from __future__ import annotations

import copy
import math
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from ..safezip import archive_problem
from ..system import Component, Connection, ParameterValue, SystemSpec
from ..units import unit_difference, unit_table
from .timing import timing_problems

__all__ = ["validate_system"]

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
            unsafe = archive_problem(zf)  # the zip policy of crane_cosim.master.safezip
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
