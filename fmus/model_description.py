"""The one ``modelDescription.xml`` writer of every FMU this project builds.

The Python FMUs (FMI 2.0, :mod:`crane_cosim.fmus.build`; FMI 3.0,
:mod:`crane_cosim.fmus.build3`) and the native C FMUs (``native/build.py``) all
describe their variables by the same declarations
(:class:`crane_cosim.fmus._slave.Var`); :func:`model_description` turns an
:class:`FmuDescription` made of them into the XML:

* ``fmiModelDescription`` with ``variableNamingConvention="structured"``, the
  GUID (2.0) or ``instantiationToken`` (3.0) and no generation date (the
  archives are reproducible);
* ``CoSimulation`` with the builder's capability flags (and ``SourceFiles``);
* ``UnitDefinitions``: the SI base units of every unit used (3.0: plus ``s`` of
  the independent variable ``time``);
* ``LogCategories``, ``DefaultExperiment`` (start 0, the adapter's stop time and
  step);
* ``ModelVariables`` in declaration order (2.0: ``ScalarVariable`` with a type
  element; 3.0: ``time`` first, then ``Float64`` / ``Int32`` / ``Boolean`` in
  value-reference order), explicit causality / variability / initial, the unit,
  and the exact (``repr``) start value of every variable that is not
  calculated;
* ``ModelStructure``: every output without direct feed-through
  (``dependencies=""``: outputs are computed in the step only) and every
  calculated variable as an initial unknown (empty lists are left out).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from xml.etree import ElementTree as ET

from crane_cosim.fmus._slave import UNITS, Var

__all__ = [
    "FMI3_TYPES",
    "FmuDescription",
    "adapter_description",
    "format_start",
    "model_description",
    "status_log_categories",
]

#: Declared type -> FMI 3.0 element.
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


@dataclass(frozen=True)
class FmuDescription:
    """Everything :func:`model_description` writes.

    Attributes
    ----------
    fmi : {2, 3}
        FMI version.
    model_name, identifier : str
        ``modelName`` and the ``CoSimulation`` ``modelIdentifier``.
    token : str
        GUID (2.0) or instantiation token (3.0), ``{...}``.
    description, generation_tool : str
        ``description`` and ``generationTool`` of the root element.
    variables : sequence of Var
        The declarations, in declaration order.
    stop_time, step_size : float
        ``DefaultExperiment`` [s].
    cosimulation : mapping of str to str
        ``CoSimulation`` attributes besides ``modelIdentifier`` (written in this order).
    log_categories : sequence of (name, description)
        ``LogCategories``.
    source_files : sequence of str
        C files listed in ``CoSimulation/SourceFiles`` (none: no element).
    root_extra : mapping of str to str
        Further attributes of the root element (e.g. ``numberOfEventIndicators``).
    time_vr : int
        FMI 3.0 only: value reference of the independent variable ``time``.
    """

    fmi: int
    model_name: str
    identifier: str
    token: str
    description: str
    generation_tool: str
    variables: Sequence[Var]
    stop_time: float
    step_size: float
    cosimulation: Mapping[str, str]
    log_categories: Sequence[tuple[str, str]]
    source_files: Sequence[str] = ()
    root_extra: Mapping[str, str] = field(default_factory=dict)
    time_vr: int = 0


def adapter_description(
    cls: type,
    *,
    fmi: int,
    token: str,
    generation_tool: str,
    cosimulation: Mapping[str, str],
    name: str | None = None,
    description: str | None = None,
    variables: Sequence[Var] | None = None,
    **extra: object,
) -> FmuDescription:
    """The :class:`FmuDescription` of an FMU built for the adapter class ``cls``.

    ``cls`` gives the name, ``DESCRIPTION``, ``VARIABLES``, ``STOP_TIME`` and
    ``STEP_SIZE`` unless ``name``, ``description`` or ``variables`` say otherwise;
    the log categories are :func:`status_log_categories`; ``extra`` sets further
    fields (``source_files``, ``root_extra``, ``time_vr``).
    """
    name = name or cls.__name__
    return FmuDescription(
        fmi=fmi,
        model_name=name,
        identifier=name,
        token=token,
        description=cls.DESCRIPTION if description is None else description,
        generation_tool=generation_tool,
        variables=cls.VARIABLES if variables is None else variables,
        stop_time=cls.STOP_TIME,
        step_size=cls.STEP_SIZE,
        cosimulation=cosimulation,
        log_categories=status_log_categories(fmi),
        **extra,  # type: ignore[arg-type]
    )


def status_log_categories(fmi: int) -> tuple[tuple[str, str], ...]:
    """The log categories every FMU here declares: one per non-OK status, and ``logAll``."""
    statuses = ("Warning", "Discard", "Error", "Fatal")
    return (
        *((f"logStatus{s}", f"Log messages with fmi{fmi}{s} status.") for s in statuses),
        ("logAll", "Log all messages."),
    )


def format_start(value: object, typ: str) -> str:
    """A start value as written in ``modelDescription.xml`` (Real: ``repr``, exact)."""
    if typ == "Real":
        return repr(float(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(int(value))


def _unit_definitions(root: ET.Element, units: set[str]) -> None:
    node = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(units):
        ET.SubElement(
            ET.SubElement(node, "Unit", name=name),
            "BaseUnit",
            {k: str(e) for k, e in UNITS[name].items()},
        )


def _variable_attrs(v: Var) -> dict[str, str]:
    attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description}
    attrs.update(causality=v.causality, variability=v.variability)
    if v.initial:
        attrs["initial"] = v.initial
    return attrs


def _variables2(root: ET.Element, decl: Sequence[Var]) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: i for i, v in enumerate(decl, start=1)}
    for v in decl:
        tattrs = {"unit": v.unit} if v.unit else {}
        if v.initial != "calculated":
            tattrs["start"] = format_start(v.start, v.type)
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", _variable_attrs(v)), v.type, tattrs)
    ms = ET.SubElement(root, "ModelStructure")
    for tag, chosen, deps in (
        ("Outputs", [v for v in decl if v.causality == "output"], {"dependencies": ""}),
        ("InitialUnknowns", [v for v in decl if v.initial == "calculated"], {}),
    ):
        if chosen:
            node = ET.SubElement(ms, tag)
            for v in chosen:
                ET.SubElement(node, "Unknown", index=str(index[v.name]), **deps)


def _variables3(root: ET.Element, decl: Sequence[Var], time_vr: int) -> None:
    if time_vr in {v.vr for v in decl} or "time" in {v.name for v in decl}:
        raise RuntimeError(f"value reference {time_vr} or name 'time' is taken")
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(
        mv,
        "Float64",
        name="time",
        valueReference=str(time_vr),
        description="simulation time (the end of the last completed step)",
        causality="independent",
        variability="continuous",
        unit="s",
    )
    by_vr = sorted(decl, key=lambda v: v.vr)
    for v in by_vr:
        attrs = _variable_attrs(v)
        if v.initial != "calculated":
            attrs["start"] = format_start(v.start, v.type)
        if v.unit:
            attrs["unit"] = v.unit
        ET.SubElement(mv, FMI3_TYPES[v.type], attrs)
    ms = ET.SubElement(root, "ModelStructure")
    for v in by_vr:
        if v.causality == "output":
            ET.SubElement(ms, "Output", valueReference=str(v.vr), dependencies="")
    for v in by_vr:
        if v.initial == "calculated":
            ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr))


def model_description(d: FmuDescription) -> bytes:
    """The ``modelDescription.xml`` of ``d`` (UTF-8, indented, with the XML declaration).

    Raises
    ------
    RuntimeError
        Two variables with one name or one value reference, or (3.0) a variable
        that takes the name or value reference of ``time``.
    ValueError
        ``d.fmi`` is not 2 or 3.
    """
    decl = list(d.variables)
    if len({v.name for v in decl}) != len(decl) or len({v.vr for v in decl}) != len(decl):
        raise RuntimeError(f"{d.model_name}: duplicate variable name or value reference")
    if d.fmi not in (2, 3):
        raise ValueError(f"fmi = {d.fmi!r}: must be 2 or 3")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": f"{d.fmi}.0",
            "modelName": d.model_name,
            ("guid" if d.fmi == 2 else "instantiationToken"): d.token,
            "description": d.description,
            "version": "0.1.0",
            "generationTool": d.generation_tool,
            "variableNamingConvention": "structured",
            **d.root_extra,
        },
    )
    cs = ET.SubElement(root, "CoSimulation", {"modelIdentifier": d.identifier, **d.cosimulation})
    if d.source_files:
        sf = ET.SubElement(cs, "SourceFiles")
        for name in d.source_files:
            ET.SubElement(sf, "File", name=name)
    units = {v.unit for v in decl if v.unit}
    _unit_definitions(root, units | {"s"} if d.fmi == 3 else units)
    cats = ET.SubElement(root, "LogCategories")
    for name, text in d.log_categories:
        ET.SubElement(cats, "Category", name=name, description=text)
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime="0.0",
        stopTime=repr(float(d.stop_time)),
        stepSize=repr(float(d.step_size)),
    )
    if d.fmi == 2:
        _variables2(root, decl)
    else:
        _variables3(root, decl, d.time_vr)
    ET.indent(root, "  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
