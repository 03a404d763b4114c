"""Build the fault-injection FMU, write hand-made SSD files and run the CLI (test helpers)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from tests.helpers import cli  # noqa: F401 (the fault tests import it from here)

ROOT = Path(__file__).resolve().parents[2]
FAULT_SCRIPT = Path(__file__).with_name("crane_errtest_fault.py")
NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:cc="https://crane-cosim.org/SSP/annotations"'
)


def build_fault_fmu(dest: Path) -> Path:
    """Build ``crane_errtest_fault.fmu`` into ``dest`` with pythonfmu, in a subprocess."""
    dest.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(FAULT_SCRIPT), "-d", str(dest)],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return dest / "crane_errtest_fault.fmu"


def _value(v: object) -> str:
    if isinstance(v, bool):
        return f'<ssv:Boolean value="{str(v).lower()}"/>'
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    if isinstance(v, float):
        return f'<ssv:Real value="{v!r}"/>'
    return f'<ssv:String value="{v}"/>'


def ssd_text(
    components: dict[str, str],
    connections: list[tuple[str, str, str, str]] = (),
    *,
    params: dict[str, dict[str, object]] | None = None,
    steps: dict[str, float] | None = None,
    start: float = 0.0,
    stop: float | None = 0.5,
    base: float | None = 0.1,
    algorithm: str = "jacobi",
    version: str | None = "1.0",
) -> str:
    """An SSP 1.0 SSD (text): ``components`` is ``{name: source}``."""
    params = params or {}
    steps = steps or {}
    comps = []
    for name, src in components.items():
        inner = ""
        if params.get(name):
            plist = "".join(
                f'<ssv:Parameter name="{k}">{_value(v)}</ssv:Parameter>'
                for k, v in params[name].items()
            )
            inner += (
                "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
                f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{plist}'
                "</ssv:Parameters></ssv:ParameterSet>"
                "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
            )
        if name in steps:
            inner += (
                '<ssd:Annotations><ssc:Annotation type="org.crane-cosim">'
                f'<cc:Component stepSize="{steps[name]!r}"/></ssc:Annotation></ssd:Annotations>'
            )
        comps.append(
            f'<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
            f'source="{src}">{inner}</ssd:Component>'
        )
    conns = "".join(
        f'<ssd:Connection startElement="{a}" startConnector="{av}" endElement="{b}" '
        f'endConnector="{bv}"/>'
        for a, av, b, bv in connections
    )
    conns = f"<ssd:Connections>{conns}</ssd:Connections>" if conns else ""
    stop_attr = "" if stop is None else f' stopTime="{stop!r}"'
    base_attr = "" if base is None else f' baseStepSize="{base!r}"'
    ver = "" if version is None else f' version="{version}"'
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS}{ver} '
        f'name="t"><ssd:System name="t"><ssd:Elements>{"".join(comps)}</ssd:Elements>{conns}'
        f'</ssd:System><ssd:DefaultExperiment startTime="{start!r}"{stop_attr}>'
        '<ssd:Annotations><ssc:Annotation type="org.crane-cosim">'
        f'<cc:Experiment{base_attr} algorithm="{algorithm}"/></ssc:Annotation>'
        "</ssd:Annotations></ssd:DefaultExperiment></ssd:SystemStructureDescription>\n"
    )


def write_scenario(folder: Path, text: str) -> Path:
    """Write ``folder/SystemStructure.ssd`` and return the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(text, encoding="utf-8")
    return folder


def fake_fmu(
    path: Path,
    variables: list[tuple[str, str, str, dict]],
    *,
    version: str = "2.0",
    cosim: bool = True,
    extra: list[tuple[str, bytes]] = (),
) -> Path:
    """A zip holding only a modelDescription.xml (enough for validation)."""
    svs = []
    for i, (name, causality, typ, attrs) in enumerate(variables):
        var_attrs = {k: v for k, v in attrs.items() if k == "variability"}
        type_attrs = {k: v for k, v in attrs.items() if k != "variability"}
        a = "".join(f' {k}="{v}"' for k, v in var_attrs.items())
        t = "".join(f' {k}="{v}"' for k, v in type_attrs.items())
        svs.append(
            f'<ScalarVariable name="{name}" valueReference="{i}" causality="{causality}"{a}>'
            f"<{typ}{t}/></ScalarVariable>"
        )
    kind = "CoSimulation" if cosim else "ModelExchange"
    md = (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="{version}" '
        'modelName="m" guid="{00000000-0000-0000-0000-000000000000}">'
        f'<{kind} modelIdentifier="m"/><ModelVariables>{"".join(svs)}</ModelVariables>'
        "<ModelStructure/></fmiModelDescription>"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", md)
        for name, data in extra:
            zf.writestr(name, data)
    return path


def error_line(r: subprocess.CompletedProcess, command: str = "run") -> str:
    """The one error line on stderr (asserts there is exactly one and no traceback)."""
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith(f"crane-cosim {command}: error: ")]
    assert len(errors) == 1, r.stderr
    assert len(lines) == 1, r.stderr
    return errors[0]
