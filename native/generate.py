"""Generate the variable table (C header) and modelDescription.xml of a native FMU.

One generator for every native FMU (:data:`MODELS`: ``CranePlantNative``,
``AntiSwayControllerNative``). Both files come from ONE declaration list, the
Python FMU's own ``VARIABLES`` (``crane_cosim.fmus.crane_plant.CranePlant``,
``crane_cosim.fmus.anti_sway_controller.AntiSwayController``), so a native FMU's names, value
references, types, causalities, variabilities, initials, units, descriptions and
start values cannot drift from the Python FMU's. The C sources refer to the
variables only through the generated indices ``FMU_R_<name>`` / ``FMU_I_<name>`` /
``FMU_B_<name>`` (``[``, ``]``, ``.`` of structured names become ``_``: ``Q[1]`` ->
``FMU_R_Q_1``), so a renamed or removed variable is a compile error, not a silent
mismatch.

The generated ``fmu_variables.h`` is what the shared FMI 2.0 layer
(``native/fmi2_layer.c``) needs of a model besides its model part: identifier,
GUID, the magic number of its saved state, the tables and value-reference lookups,
and the ``#include`` of the model's header (its ``FmuModelState``).

Usage (normally called by ``native.build``)::

    python -m native.generate MODEL OUT_DIR   # writes fmu_variables.h, modelDescription.xml
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from crane_cosim.fmus._slave import UNITS, Var
from crane_cosim.fmus.anti_sway_controller import AntiSwayController
from crane_cosim.fmus.crane_plant import CranePlant
from crane_cosim.fmus.model_description import adapter_description
from crane_cosim.fmus.model_description import model_description as write_model_description

__all__ = [
    "CONTROLLER",
    "HEADER",
    "MODELS",
    "PLANT",
    "NativeModel",
    "c_header",
    "c_name",
    "main",
    "model_description",
]

#: File name of the generated variable header (the same in every native FMU).
HEADER = "fmu_variables.h"
#: The shared FMI 2.0 layer, compiled into every native FMU.
LAYER_SOURCES: tuple[str, ...] = ("fmi2_layer.c",)
LAYER_HEADERS: tuple[str, ...] = ("fmi2_layer.h",)
_CAUSALITY = {
    "input": "FMU_INPUT",
    "output": "FMU_OUTPUT",
    "parameter": "FMU_PARAMETER",
    "calculatedParameter": "FMU_CALCULATED",
}
_COSIMULATION = {  # what native/fmi2_layer.c implements
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
_PREFIX = {"Real": "R", "Integer": "I", "Boolean": "B"}
_TABLE = {"Real": "FMU_REAL_VARS", "Integer": "FMU_INT_VARS", "Boolean": "FMU_BOOL_VARS"}
_LOOKUP = {"Real": "fmu_real_index", "Integer": "fmu_int_index", "Boolean": "fmu_bool_index"}


@dataclass(frozen=True)
class NativeModel:
    """What the generator and the build need to know of one native FMU.

    Attributes
    ----------
    identifier : str
        Model identifier (library and archive name).
    slave : type
        The Python adapter it replaces (description, default experiment).
    variables : tuple of Var
        The declarations it implements (the adapter's, possibly a subset).
    declared_in : str
        Where the declarations are (for the generated header's comment).
    model_header : str
        The model's header that defines ``FmuModelState``.
    magic : int
        Magic number of its saved FMU state (32 bit).
    sources : tuple of str
        The model's own C files (besides the shared layer), compiled and shipped.
    headers : tuple of str
        The headers they need (besides the layer's and the generated one).
    doc : str
        The FMU's documentation page (Markdown, in ``native/``).
    """

    identifier: str
    slave: type
    variables: tuple[Var, ...]
    declared_in: str
    model_header: str
    magic: int
    sources: tuple[str, ...]
    headers: tuple[str, ...]
    doc: str

    @property
    def description(self) -> str:
        """The modelDescription's ``description``."""
        return self.slave.DESCRIPTION + " - native C implementation"

    @property
    def c_sources(self) -> tuple[str, ...]:
        """Every translation unit: the shared layer, then the model's files."""
        return (*LAYER_SOURCES, *self.sources)

    @property
    def all_headers(self) -> tuple[str, ...]:
        """Every hand-written header (the generated one not included)."""
        return (*LAYER_HEADERS, *self.headers)


PLANT = NativeModel(
    identifier="CranePlantNative",
    slave=CranePlant,
    variables=CranePlant.VARIABLES,
    declared_in="fmus/crane_plant.py CranePlant.VARIABLES",
    model_header="plant_fmu.h",
    magic=0x43504E31,  # "CPN1"
    sources=("plant_fmu.c", "crane_model.c"),
    headers=("plant_fmu.h", "crane_model.h"),
    doc="CranePlantNative.md",
)
#: The controller with every parameter of the Python FMU (the options beyond the paper
#: are controller_ext.c).
CONTROLLER = NativeModel(
    identifier="AntiSwayControllerNative",
    slave=AntiSwayController,
    variables=AntiSwayController.VARIABLES,
    declared_in="fmus/anti_sway_controller.py AntiSwayController.VARIABLES",
    model_header="controller_fmu.h",
    magic=0x41434E31,  # "ACN1"
    # crane_model: cm_expm
    sources=("controller_fmu.c", "controller_core.c", "controller_ext.c", "crane_model.c"),
    headers=("controller_fmu.h", "controller_core.h", "controller_ext.h", "crane_model.h"),
    doc="AntiSwayControllerNative.md",
)
MODELS: dict[str, NativeModel] = {m.identifier: m for m in (PLANT, CONTROLLER)}


def c_name(name: str) -> str:
    """C identifier part of a structured FMI name (``"Q[1]"`` -> ``"Q_1"``).

    Parameters
    ----------
    name : str
        FMI variable name.

    Returns
    -------
    str
        The name with ``[``, ``]`` and ``.`` replaced by ``_`` (trailing ``_`` removed).
    """
    ident = re.sub(r"[\[\].]", "_", name).rstrip("_")
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", ident):
        raise ValueError(f"variable {name!r} does not map to a C identifier")
    return ident


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _check(variables: Sequence[Var]) -> None:
    names = [v.name for v in variables]
    vrs = [v.vr for v in variables]
    idents = [c_name(n) for n in names]
    if len(set(names)) != len(names) or len(set(vrs)) != len(vrs):
        raise ValueError("duplicate variable name or value reference")
    if len(set(idents)) != len(idents):
        raise ValueError("two variable names map to the same C identifier")
    for v in variables:
        if v.type not in _PREFIX:
            raise ValueError(f"{v.name}: type {v.type} is not supported by the native FMU")
        if v.causality not in _CAUSALITY:
            raise ValueError(f"{v.name}: causality {v.causality} is not supported")
        if v.unit and v.unit not in UNITS:
            raise ValueError(f"{v.name}: unknown unit {v.unit!r}")


def c_header(model: NativeModel, guid: str) -> str:
    """The C variable table ``fmu_variables.h`` of a native FMU.

    Parameters
    ----------
    model : NativeModel
        The FMU (its declarations: Real, Integer, Boolean; inputs, outputs,
        parameters, calculated parameters).
    guid : str
        The FMU's GUID (also written into ``modelDescription.xml``).

    Returns
    -------
    str
        C source: ``FMU_MODEL_IDENTIFIER``, ``FMU_GUID``, ``FMU_MAGIC``, the counts
        ``FMU_NR`` / ``FMU_NI`` / ``FMU_NB``, index enums ``FMU_R_<name>``,
        ``FMU_I_<name>``, ``FMU_B_<name>``, the tables ``FMU_REAL_VARS`` /
        ``FMU_INT_VARS`` / ``FMU_BOOL_VARS`` (value reference, name, causality,
        start) and the lookups ``fmu_real_index`` / ``fmu_int_index`` /
        ``fmu_bool_index`` (value reference -> index, -1 if unknown).
    """
    variables = model.variables
    _check(variables)
    groups = {t: [v for v in variables if v.type == t] for t in _PREFIX}
    out = [
        f"/* {HEADER} -- GENERATED by native/generate.py for {model.identifier} from",
        f" * {model.declared_in}; do not edit. */",
        "#ifndef FMU_VARIABLES_H",
        "#define FMU_VARIABLES_H",
        "",
        f'#include "{model.model_header}" /* FmuModelState */',
        "",
        f"#define FMU_MODEL_IDENTIFIER {_c_string(model.identifier)}",
        f"#define FMU_GUID {_c_string(guid)}",
        f"#define FMU_MAGIC 0x{model.magic:08x}u",
        f"#define FMU_NR {len(groups['Real'])}",
        f"#define FMU_NI {len(groups['Integer'])}",
        f"#define FMU_NB {len(groups['Boolean'])}",
        "",
        "enum { FMU_INPUT = 0, FMU_OUTPUT = 1, FMU_PARAMETER = 2, FMU_CALCULATED = 3 };",
        "",
        "/* One variable; the start value of an Integer or Boolean is an exact double. */",
        "typedef struct { unsigned int vr; const char *name; int causality; double start; }"
        " FmuVar;",
        "",
    ]
    for typ, vs in groups.items():
        p = _PREFIX[typ]
        out += ["enum {", *(f"    FMU_{p}_{c_name(v.name)} = {i}," for i, v in enumerate(vs))]
        out += [f"    FMU_{p}_COUNT_ = {len(vs)}", "};"]
    out.append("")
    for typ, vs in groups.items():
        out.append(f"static const FmuVar {_TABLE[typ]}[{max(len(vs), 1)}] = {{")
        for v in vs:
            if typ == "Real":
                start = "0.0" if v.start is None else repr(float(v.start))
            else:
                start = str(int(v.start or 0))
            cause = _CAUSALITY[v.causality]
            out.append(f"    {{{v.vr}u, {_c_string(v.name)}, {cause}, {start}}},")
        if not vs:
            out.append('    {0u, "", 0, 0},')
        out += ["};", ""]
    for typ, vs in groups.items():
        out += [f"static inline int {_LOOKUP[typ]}(unsigned int vr) {{", "    switch (vr) {"]
        out += [f"    case {v.vr}u: return {i};" for i, v in enumerate(vs)]
        out += ["    default: return -1;", "    }", "}", ""]
    out += ["#endif", ""]
    return "\n".join(out)


def model_description(
    model: NativeModel,
    guid: str,
    *,
    source_files: Sequence[str] = (),
    generation_tool: str = "crane-cosim native/generate.py",
) -> bytes:
    """The FMI 2.0 ``modelDescription.xml`` of a native FMU.

    Written by :mod:`crane_cosim.fmus.model_description`.

    The writer of the Python FMUs, with ``needsExecutionTool="false"``, the
    flags of the C layer and ``SourceFiles``.

    Parameters
    ----------
    model : NativeModel
        The FMU (identifier, declarations, Python adapter for the description and
        the default experiment).
    guid : str
        GUID, ``{...}``.
    source_files : sequence of str
        C files shipped under ``sources/`` (listed in ``SourceFiles``).
    generation_tool : str
        Value of ``generationTool``.

    Returns
    -------
    bytes
        UTF-8 XML.
    """
    _check(model.variables)
    return write_model_description(
        adapter_description(
            model.slave,
            fmi=2,
            token=guid,
            generation_tool=generation_tool,
            cosimulation=_COSIMULATION,
            name=model.identifier,
            description=model.description,
            variables=model.variables,
            source_files=tuple(source_files),
            root_extra={"numberOfEventIndicators": "0"},
        )
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``fmu_variables.h`` and ``modelDescription.xml`` of ``argv[0]`` into ``argv[1]``.

    For inspection (the GUID is all zeros); the build is ``native.build``.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in MODELS:
        print(f"usage: generate.py {{{','.join(MODELS)}}} [OUT_DIR]", file=sys.stderr)
        return 2
    model = MODELS[args[0]]
    out = Path(args[1] if len(args) > 1 else ".")
    out.mkdir(parents=True, exist_ok=True)
    guid = "{00000000-0000-0000-0000-000000000000}"
    (out / HEADER).write_text(c_header(model, guid), encoding="utf-8")
    (out / "modelDescription.xml").write_bytes(model_description(model, guid))
    print(out / HEADER)
    print(out / "modelDescription.xml")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
