"""Writing SSP 1.0 files: ``SystemStructure.ssd``, ``.ssv`` parameter sets, ``.ssp`` archives.

The step sizes are written three times (our ``org.crane-cosim`` annotation and
the ``com.opensimulationplatform`` annotations that libcosim and Ecos read,
:mod:`.annotations`), and the parameters as one parameter set per component
with the same set name, which is what both of those masters apply. See
``docs/ssp.md``.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import urllib.parse
import zipfile
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Any

from lxml import etree

from ..errors import ConfigError
from ..system import ParameterValue, SystemSpec
from .annotations import (
    DEFAULT_PARAMETER_SET,
    _fmt_num,
    add_component_step,
    add_experiment_step,
)
from .names import FMU_MIME, NS_SSC, NS_SSD, NS_SSV, NSMAP, SSD_NAME, q
from .timing import _check_compat
from .validate import _Md, _read_md

__all__ = ["write_ssd", "write_ssp"]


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
    pset = etree.Element(q(NS_SSV, "ParameterSet"), nsmap={"ssv": NS_SSV})
    pset.set("version", "1.0")
    pset.set("name", name)
    plist = etree.SubElement(pset, q(NS_SSV, "Parameters"))
    for var, value in params.items():
        p = etree.SubElement(plist, q(NS_SSV, "Parameter"), name=var)
        v = md.variables.get(var) if md is not None else None
        kind = _ssv_type(value, v)
        el = etree.SubElement(p, q(NS_SSV, kind))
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

    root = etree.Element(q(NS_SSD, "SystemStructureDescription"), nsmap=NSMAP)
    root.set("version", "1.0")
    root.set("name", spec.name)
    system = etree.SubElement(root, q(NS_SSD, "System"), name=spec.name)
    elements = etree.SubElement(system, q(NS_SSD, "Elements"))
    connectors: dict[str, dict[str, str]] = {c.name: {} for c in spec.components}
    for conn in spec.connections:
        connectors.setdefault(conn.start_component, {})[conn.start_variable] = "output"
        connectors.setdefault(conn.end_component, {})[conn.end_variable] = "input"
    extra_files: list[tuple[Path, Any]] = []
    for c in spec.components:
        md = _md_or_none(Path(c.fmu))
        comp = etree.SubElement(elements, q(NS_SSD, "Component"), name=c.name)
        comp.set("type", FMU_MIME)
        comp.set("source", sources.get(c.name) or _uri_ref(Path(c.fmu), base_dir))
        if connectors[c.name]:
            conns_el = etree.SubElement(comp, q(NS_SSD, "Connectors"))
            for var, kind in connectors[c.name].items():
                cel = etree.SubElement(conns_el, q(NS_SSD, "Connector"), name=var, kind=kind)
                etree.SubElement(cel, q(NS_SSC, _connector_type(md, var)))
        if c.parameters:
            pb = etree.SubElement(
                etree.SubElement(comp, q(NS_SSD, "ParameterBindings")),
                q(NS_SSD, "ParameterBinding"),
            )
            pset = _parameter_set_el(parameter_set, c.parameters, md)
            if c.name in pfiles:
                pb.set("source", pfiles[c.name])
                extra_files.append((base_dir / pfiles[c.name], pset))
            else:
                etree.SubElement(pb, q(NS_SSD, "ParameterValues")).append(pset)
        if c.step_size is not None:
            add_component_step(comp, c.step_size)
    if spec.connections:
        conns_el = etree.SubElement(system, q(NS_SSD, "Connections"))
        for conn in spec.connections:
            etree.SubElement(
                conns_el,
                q(NS_SSD, "Connection"),
                startElement=conn.start_component,
                startConnector=conn.start_variable,
                endElement=conn.end_component,
                endConnector=conn.end_variable,
            )
    exp = etree.SubElement(root, q(NS_SSD, "DefaultExperiment"))
    exp.set("startTime", _fmt_num(spec.start_time))
    if not math.isnan(spec.stop_time):
        exp.set("stopTime", _fmt_num(spec.stop_time))
    add_experiment_step(exp, spec.base_step, spec.algorithm)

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
