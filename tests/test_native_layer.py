"""The one FMI 2.0 layer of the native FMUs (native/fmi2_layer.c) and the one generator.

Both native FMUs are built once per module. References: FMPy's and fmutool's
validation of the archives, the FMI 2.0 standard
headers that FMPy ships (the function names a co-simulation FMU exports), and the
files named in each archive's own ``SourceFiles`` (what another platform compiles).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from native import generate
from native.build import (
    CONTROLLER_IDENTIFIER,
    MODEL_IDENTIFIER,
    fmi_include_dir,
)

ROOT = Path(__file__).resolve().parents[1]
#: Model-exchange-only functions of fmi2Functions.h (not exported by a CS-only FMU).
ME_ONLY = {
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
}

pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None or shutil.which("nm") is None, reason="gcc or nm not available"
)


@pytest.fixture(scope="module")
def fmus(native_fmus: dict[str, Path]) -> dict[str, Path]:
    return {
        MODEL_IDENTIFIER: native_fmus["plant"],
        CONTROLLER_IDENTIFIER: native_fmus["controller"],
    }


@pytest.mark.parametrize("identifier", [MODEL_IDENTIFIER, CONTROLLER_IDENTIFIER])
def test_fmpy_validation_clean(fmus, identifier):
    assert validate_fmu(str(fmus[identifier])) == []


@pytest.mark.parametrize("identifier", [MODEL_IDENTIFIER, CONTROLLER_IDENTIFIER])
def test_fmutool_check_clean(fmus, identifier):
    """fmu-manipulation-toolbox's checker (its own reading of the FMI 2.0 schema)."""
    exe = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(exe).is_file():
        pytest.skip("fmutool (fmu-manipulation-toolbox) not installed")
    r = subprocess.run(
        [exe, "-input", str(fmus[identifier]), "-check"], capture_output=True, text=True
    )
    text = r.stdout + r.stderr
    assert r.returncode == 0, text
    assert "seems to be compliant with FMI-2.0" in text, text
    assert "No semantic error" in text, text
    assert "ERROR" not in text.upper().replace("NO SEMANTIC ERROR", ""), text


def standard_cs_functions() -> set[str]:
    """Names of the FMI 2.0 common and co-simulation functions (fmi2Functions.h)."""
    text = (fmi_include_dir() / "fmi2Functions.h").read_text()
    names = set(re.findall(r"#define\s+(fmi2\w+)\s+fmi2FullName\(", text))
    assert ME_ONLY <= names and len(names) > len(ME_ONLY)
    return names - ME_ONLY


def exported(lib: Path) -> set[str]:
    r = subprocess.run(
        ["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True
    )
    return {line.split()[-1] for line in r.stdout.splitlines() if line.split()[1:2] == ["T"]}


def test_both_fmus_ship_the_same_layer(fmus):
    """One layer: the FMI functions are the same file in both, the models differ."""
    a, b = (zipfile.ZipFile(f) for f in fmus.values())
    for name in ("sources/fmi2_layer.c", "sources/fmi2_layer.h"):
        assert a.read(name) == b.read(name) == (ROOT / "native" / Path(name).name).read_bytes()
    assert a.read("sources/fmu_variables.h") != b.read("sources/fmu_variables.h")
    for z in (a, b):
        layer = z.read("sources/fmi2_layer.c").decode()
        assert "fmi2DoStep" in layer and "FMU_MODEL_IDENTIFIER" in layer
        model_parts = [n for n in z.namelist() if n.endswith("_fmu.c")]
        assert len(model_parts) == 1
        assert "fmi2DoStep(" not in z.read(model_parts[0]).decode()  # no second FMI layer


@pytest.mark.parametrize("identifier", [MODEL_IDENTIFIER, CONTROLLER_IDENTIFIER])
def test_shipped_sources_compile_alone_and_export_the_cs_functions(fmus, identifier, tmp_path):
    """sources/ as listed in SourceFiles compile on their own (what another platform
    does), and the library exports exactly the FMI 2.0 common + co-simulation
    functions of the standard header, no model-exchange one and no helper."""
    fmu = fmus[identifier]
    with zipfile.ZipFile(fmu) as z:
        xml = ET.fromstring(z.read("modelDescription.xml"))
        for n in z.namelist():
            if n.startswith("sources/"):
                (tmp_path / Path(n).name).write_bytes(z.read(n))
        z.extract(f"binaries/linux64/{identifier}.so", tmp_path)
    c_files = [f.get("name") for f in xml.iterfind("CoSimulation/SourceFiles/File")]
    assert c_files and all((tmp_path / f).is_file() for f in c_files)
    lib = tmp_path / "again.so"
    cmd = ["gcc", "-std=c99", "-O2", "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra"]
    cmd += ["-Werror", "-shared", "-I", str(fmi_include_dir()), "-I", ".", "-o", lib.name]
    r = subprocess.run([*cmd, *c_files, "-lm"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    expected = standard_cs_functions()
    assert exported(lib) == expected
    assert exported(tmp_path / "binaries" / "linux64" / f"{identifier}.so") == expected


def test_generator_command_line(tmp_path, capsys):
    """native/generate.py MODEL OUT writes the header and the XML; a bad model name is
    a usage error (exit 2), not a traceback."""
    gen = generate
    assert gen.main([CONTROLLER_IDENTIFIER, str(tmp_path)]) == 0
    header = (tmp_path / "fmu_variables.h").read_text()
    assert '#include "controller_fmu.h"' in header and "FMU_I_mode = 0," in header
    assert "FMU_R_Q_1 =" in header and "FMU_CALCULATED" in header
    xml = read_model_description(str(tmp_path / "modelDescription.xml"))
    assert xml.coSimulation.modelIdentifier == CONTROLLER_IDENTIFIER
    assert gen.main(["NoSuchModel"]) == 2
    assert "usage" in capsys.readouterr().err
