"""Small FMI 2.0 co-simulation FMUs written in C here, not made by our adapters.

:func:`build_c_fmu` compiles ``tiny_fmi2.c`` with one model file (``vanderpol.c``,
``gain.c``) against the FMI 2.0 headers FMPy ships (``fmpy/c-code``) with gcc,
and zips the shared library with a ``modelDescription.xml`` whose
``DefaultExperiment`` states the given step and stop time. Used by
``tests/test_generic_system.py``.
"""

from __future__ import annotations

import platform
import shutil
import subprocess
import uuid
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: model -> [(name, causality, variability, initial, start, description)], value reference = index
MODELS: dict[str, list[tuple[str, str, str, str | None, float, str]]] = {
    "vanderpol": [
        ("x0", "output", "continuous", "exact", 2.0, "first state"),
        ("x1", "output", "continuous", "exact", 0.0, "second state, der(x0)"),
        ("mu", "parameter", "fixed", "exact", 1.0, "damping"),
    ],
    "gain": [
        ("u", "input", "continuous", None, 0.0, "input"),
        ("y", "output", "continuous", "calculated", 0.0, "k u"),
        ("k", "parameter", "fixed", "exact", 1.0, "gain"),
    ],
}


def gcc_available() -> bool:
    """True if gcc is on PATH and FMPy ships the FMI 2.0 headers."""
    return shutil.which("gcc") is not None and (_headers() / "fmi2Functions.h").is_file()


def _headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def _model_description(model: str, step: float | None, stop: float | None) -> str:
    rows, outputs, initial = [], [], []
    for i, (name, caus, var, init, start, desc) in enumerate(MODELS[model]):
        init_attr = f' initial="{init}"' if init else ""
        start_attr = "" if init == "calculated" else f' start="{start!r}"'
        rows.append(
            f'    <ScalarVariable name="{name}" valueReference="{i}" causality="{caus}" '
            f'variability="{var}"{init_attr} description="{desc}"><Real{start_attr}/>'
            "</ScalarVariable>"
        )
        if caus == "output":
            deps = ' dependencies="1"' if model == "gain" else ' dependencies=""'
            outputs.append(f'      <Unknown index="{i + 1}"{deps}/>')
            if init == "calculated":
                initial.append(outputs[-1])
    exp = ""
    if step is not None or stop is not None:
        attrs = (f' stepSize="{step!r}"' if step is not None else "") + (
            f' stopTime="{stop!r}"' if stop is not None else ""
        )
        exp = f'  <DefaultExperiment startTime="0.0"{attrs}/>\n'
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="{model}" '
        f'guid="{{{uuid.uuid4()}}}" generationTool="tests/c_fmus" '
        'variableNamingConvention="flat" numberOfEventIndicators="0">\n'
        f'  <CoSimulation modelIdentifier="{model}" '
        'canHandleVariableCommunicationStepSize="true"/>\n'
        f"{exp}"
        "  <ModelVariables>\n" + "\n".join(rows) + "\n  </ModelVariables>\n"
        "  <ModelStructure>\n    <Outputs>\n"
        + "\n".join(outputs)
        + "\n    </Outputs>\n"
        + (
            "    <InitialUnknowns>\n" + "\n".join(initial) + "\n    </InitialUnknowns>\n"
            if initial
            else ""
        )
        + "  </ModelStructure>\n</fmiModelDescription>\n"
    )


def build_c_fmu(
    model: str, out_dir: Path, *, step: float | None = 0.01, stop: float | None = None
) -> Path:
    """Compile ``model`` into ``out_dir/<model>.fmu`` (linux64 binary) and return its path.

    Parameters
    ----------
    model : {"vanderpol", "gain"}
    out_dir : Path
    step, stop : float, optional
        ``DefaultExperiment`` ``stepSize`` and ``stopTime`` [s]; None: not stated.
    """
    if platform.system() != "Linux":
        raise RuntimeError("build_c_fmu builds linux64 binaries only")
    out_dir = Path(out_dir)
    work = out_dir / f"{model}.build"
    work.mkdir(parents=True, exist_ok=True)
    lib = work / f"{model}.so"
    subprocess.run(
        [
            "gcc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-std=c99",
            f"-I{_headers()}", str(HERE / "tiny_fmi2.c"), str(HERE / f"{model}.c"),
            "-o", str(lib), "-lm",
        ],
        check=True,
        capture_output=True,
    )  # fmt: skip
    fmu = out_dir / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", _model_description(model, step, stop))
        zf.write(lib, f"binaries/linux64/{model}.so")
    return fmu
