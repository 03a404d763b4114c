"""Tests of the SSP layer (master.ssp) and the master's exceptions (master.errors).

Most tests use fake FMUs: zip files holding only a hand-written
``modelDescription.xml`` (validation reads nothing else). One session fixture
builds a real pythonfmu FMU in a subprocess to check that genuine pythonfmu
output validates. The SSD files under test are written by hand (as text) so
that the reader is checked against the SSP standard, not against our writer.
"""

from __future__ import annotations

import math
import stat
import textwrap
import zipfile
from dataclasses import replace
from pathlib import Path

import pytest
from crane_cosim.master.errors import (
    ConfigError,
    FmuError,
    MasterError,
    SystemFileError,
    ValidationError,
)
from crane_cosim.master.ssp import (
    ANNOTATION_TYPE,
    DEFAULT_PARAMETER_SET,
    OSP_ANNOTATION_TYPE,
    apply_overrides,
    load_system,
    open_system,
    parse_swaps,
    step_factors,
    timing_problems,
    validate_system,
    write_ssd,
    write_ssp,
)
from crane_cosim.master.system import Component, Connection, SystemSpec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"'
)
SSV_NS = 'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'

# --------------------------------------------------------------------------- fake FMUs


def _sv(name, causality, typ="Real", variability=None, unit=None, start=None, vr=0):
    attrs = f'name="{name}" valueReference="{vr}" causality="{causality}"'
    if variability:
        attrs += f' variability="{variability}"'
    if causality == "calculatedParameter":
        attrs += ' initial="calculated"'
    inner = ""
    if unit:
        inner += f' unit="{unit}"'
    if start is not None:
        inner += f' start="{start}"'
    return f"<ScalarVariable {attrs}><{typ}{inner}/></ScalarVariable>"


def fake_fmu(path: Path, variables: list[tuple], *, version="2.0", cosim=True) -> Path:
    """Write a zip holding only a modelDescription.xml with ``variables``."""
    svs = "\n".join(
        _sv(*v[:3], **(v[3] if len(v) > 3 else {}), vr=i) for i, v in enumerate(variables)
    )
    cs = '<CoSimulation modelIdentifier="m"/>' if cosim else '<ModelExchange modelIdentifier="m"/>'
    md = (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="{version}" '
        f'modelName="m" guid="{{00000000-0000-0000-0000-000000000000}}">{cs}'
        f"<ModelVariables>{svs}</ModelVariables><ModelStructure/></fmiModelDescription>"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", md)
    return path


PLANT_VARS = [
    ("u_x", "input", "Real", {"unit": "V"}),
    ("x_t", "output", "Real", {"unit": "m"}),
    ("status", "output", "Integer"),
    ("L0", "parameter", "Real", {"variability": "fixed", "unit": "m", "start": "0.65"}),
    ("linear", "parameter", "Boolean", {"variability": "fixed", "start": "true"}),
    ("seed", "parameter", "Integer", {"variability": "fixed", "start": "0"}),
    ("label", "parameter", "String", {"variability": "fixed"}),
    ("F", "calculatedParameter", "Real", {"variability": "fixed"}),
]
SENSOR_VARS = [
    ("x_t", "input", "Real", {"unit": "m"}),
    ("count", "input", "Real"),
    ("r", "output", "Real", {"unit": "m"}),
    ("u", "output", "Real", {"unit": "V"}),
    ("noise_std", "parameter", "Real", {"variability": "fixed", "unit": "m"}),
    ("seed", "parameter", "Integer", {"variability": "tunable"}),
    ("obstacle[1].x_min", "parameter", "Real", {"variability": "fixed", "unit": "m"}),
]


@pytest.fixture
def fmus(tmp_path: Path) -> dict[str, Path]:
    return {
        "plant": fake_fmu(tmp_path / "fmus" / "Plant.fmu", PLANT_VARS),
        "sensor": fake_fmu(tmp_path / "fmus" / "Sensor.fmu", SENSOR_VARS),
    }


def ssd_text(body: str, experiment: str = "") -> str:
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<ssd:SystemStructureDescription {NS} name="t" version="1.0">'
        f'<ssd:System name="sys">{body}</ssd:System>{experiment}'
        "</ssd:SystemStructureDescription>"
    )


def experiment(start="0", stop="2", base="0.001", algo="jacobi") -> str:
    return (
        f'<ssd:DefaultExperiment startTime="{start}" stopTime="{stop}"><ssd:Annotations>'
        f'<ssc:Annotation type="{ANNOTATION_TYPE}"><cc:Experiment '
        f'xmlns:cc="https://crane-cosim.org/SSP/annotations" baseStepSize="{base}" '
        f'algorithm="{algo}"/></ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>'
    )


OSP_HINT = (
    f'<ssc:Annotation type="{OSP_ANNOTATION_TYPE}">'
    '<osp:StepSizeHint value="0.05"/></ssc:Annotation>'
)


def good_body(plant_src="fmus/Plant.fmu", sensor_src="fmus/Sensor.fmu") -> str:
    return f"""
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="{plant_src}">
        <ssd:Connectors>
          <ssd:Connector name="x_t" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="u_x" kind="input"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="sensor" source="{sensor_src}">
        <ssd:Connectors>
          <ssd:Connector name="x_t" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="u" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:Annotations>
          {OSP_HINT}
        </ssd:Annotations>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="plant" startConnector="x_t"
                      endElement="sensor" endConnector="x_t"/>
      <ssd:Connection startElement="sensor" startConnector="u"
                      endElement="plant" endConnector="u_x"/>
    </ssd:Connections>"""


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- errors


def test_errors_are_one_line_builtin_subclasses():
    e = FmuError("plant", 1.25, "fmi2Error", "division\nby zero", call="fmi2DoStep")
    assert isinstance(e, MasterError) and isinstance(e, RuntimeError)
    assert (e.component, e.time, e.status, e.log) == (
        "plant",
        1.25,
        "fmi2Error",
        "division by zero",
    )
    assert "\n" not in str(e) and "plant" in str(e) and "1.25" in str(e)
    v = ValidationError(["a: x", "b: y", "c: z"], "s.ssp")
    assert isinstance(v, ValueError) and v.problems == ["a: x", "b: y", "c: z"]
    assert str(v) == "s.ssp: 3 problem(s): a: x (+2 more)"
    f = SystemFileError("x.ssd", "bad\nthing")
    assert isinstance(f, ValueError) and str(f) == "x.ssd: bad thing" and f.file == "x.ssd"
    assert isinstance(ConfigError("step <= 0"), ValueError)


# --------------------------------------------------------------------------- reading


def test_reads_components_connections_experiment_and_osp_steps(tmp_path, fmus):
    osp_exp = (
        '<ssd:DefaultExperiment startTime="0.5" stopTime="3.5"><ssd:Annotations>'
        f'<ssc:Annotation type="{OSP_ANNOTATION_TYPE}"><osp:Algorithm>'
        '<osp:FixedStepAlgorithm baseStepSize="1e-3"/></osp:Algorithm></ssc:Annotation>'
        "</ssd:Annotations></ssd:DefaultExperiment>"
    )
    ssd = write(tmp_path / "SystemStructure.ssd", ssd_text(good_body(), osp_exp))
    for path in (ssd, tmp_path):  # an .ssd file or the folder holding it
        with load_system(path) as loaded:
            spec = loaded.spec
            assert loaded.problems == []
            assert [c.name for c in spec.components] == ["plant", "sensor"]
            assert spec.component("plant").fmu == fmus["plant"].resolve()
            assert spec.component("plant").step_size is None
            assert spec.component("sensor").step_size == 0.05
            assert spec.connections == (
                Connection("plant", "x_t", "sensor", "x_t"),
                Connection("sensor", "u", "plant", "u_x"),
            )
            assert (spec.start_time, spec.stop_time, spec.base_step) == (0.5, 3.5, 1e-3)
            assert spec.algorithm == "jacobi" and spec.name == "sys"
            assert validate_system(spec) == []


def test_parameter_bindings_inline_ssv_and_system_prefixed(tmp_path, fmus):
    write(
        tmp_path / "params" / "sensor.ssv",
        f"""<?xml version="1.0"?>
        <ssv:ParameterSet {SSV_NS} version="1.0" name="initial"><ssv:Parameters>
          <ssv:Parameter name="noise_std"><ssv:Real value="0.002" unit="m"/></ssv:Parameter>
          <ssv:Parameter name="seed"><ssv:Integer value="7"/></ssv:Parameter>
        </ssv:Parameters></ssv:ParameterSet>""",
    )
    write(  # a component parameter set applied at system level through a prefix
        tmp_path / "params" / "plant_sys.ssv",
        f"""<?xml version="1.0"?>
        <ssv:ParameterSet {SSV_NS} version="1.0" name="x"><ssv:Parameters>
          <ssv:Parameter name="L0"><ssv:Real value="0.97"/></ssv:Parameter>
        </ssv:Parameters></ssv:ParameterSet>""",
    )
    body = good_body().replace(
        '</ssd:Connectors>\n      </ssd:Component>\n      <ssd:Component name="sensor"',
        """</ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding><ssd:ParameterValues>
            <ssv:ParameterSet version="1.0" name="initial"><ssv:Parameters>
              <ssv:Parameter name="L0"><ssv:Real value="0.65"/></ssv:Parameter>
              <ssv:Parameter name="linear"><ssv:Boolean value="false"/></ssv:Parameter>
              <ssv:Parameter name="seed"><ssv:Integer value="3"/></ssv:Parameter>
              <ssv:Parameter name="label"><ssv:String value="crane A"/></ssv:Parameter>
            </ssv:Parameters></ssv:ParameterSet>
          </ssd:ParameterValues></ssd:ParameterBinding>
          <ssd:ParameterBinding><ssd:ParameterValues>
            <ssv:ParameterSet version="1.0" name="later"><ssv:Parameters>
              <ssv:Parameter name="seed"><ssv:Integer value="4"/></ssv:Parameter>
            </ssv:Parameters></ssv:ParameterSet>
          </ssd:ParameterValues></ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="sensor\"""",
    )
    body = body.replace(
        "</ssd:Connectors>\n        <ssd:Annotations>",
        """</ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="params/sensor.ssv"/>
        </ssd:ParameterBindings>
        <ssd:Annotations>""",
    )
    # SSP 1.0 schema order: the system's ParameterBindings come before its Elements
    body = (
        """
    <ssd:ParameterBindings>
      <ssd:ParameterBinding><ssd:ParameterValues>
        <ssv:ParameterSet version="1.0" name="sys"><ssv:Parameters>
          <ssv:Parameter name="sensor.seed"><ssv:Integer value="11"/></ssv:Parameter>
          <ssv:Parameter name="sensor.obstacle[1].x_min"><ssv:Real value="0.4"/></ssv:Parameter>
        </ssv:Parameters></ssv:ParameterSet>
      </ssd:ParameterValues></ssd:ParameterBinding>
      <ssd:ParameterBinding prefix="plant." source="params/plant_sys.ssv"/>
    </ssd:ParameterBindings>"""
        + body
    )
    write(tmp_path / "SystemStructure.ssd", ssd_text(body, experiment()))
    with load_system(tmp_path) as loaded:
        assert loaded.problems == []
        plant = loaded.spec.component("plant").parameters
        sensor = loaded.spec.component("sensor").parameters
        # later binding wins at the same level; the system level wins over the component
        assert plant == {"L0": 0.97, "linear": False, "seed": 4, "label": "crane A"}
        assert sensor == {"noise_std": 0.002, "seed": 11, "obstacle[1].x_min": 0.4}
        assert type(plant["linear"]) is bool and type(plant["seed"]) is int
        assert type(sensor["noise_std"]) is float
        assert loaded.parameter_units == {("sensor", "noise_std"): "m"}
        assert loaded.validate() == []


def test_crane_annotation_wins_and_disagreement_is_reported(tmp_path, fmus):
    body = good_body().replace(
        OSP_HINT,
        f'<ssc:Annotation type="{ANNOTATION_TYPE}"><cc:Component '
        'xmlns:cc="https://crane-cosim.org/SSP/annotations" stepSize="0.01"/></ssc:Annotation>'
        + OSP_HINT,
    )
    write(tmp_path / "SystemStructure.ssd", ssd_text(body, experiment(algo="gauss-seidel")))
    with load_system(tmp_path) as loaded:
        assert loaded.spec.component("sensor").step_size == 0.01
        assert loaded.spec.algorithm == "gauss-seidel"
        assert len(loaded.problems) == 1
        assert "'sensor'" in loaded.problems[0] and "0.05" in loaded.problems[0]


def test_missing_stop_time_and_base_step_are_problems_until_overridden(tmp_path, fmus):
    write(tmp_path / "SystemStructure.ssd", ssd_text(good_body()))
    with load_system(tmp_path) as loaded:
        problems = loaded.validate()
        assert any("no stop time" in p for p in problems)
        assert any("no base step" in p for p in problems)
        spec = apply_overrides(loaded.spec, stop_time=4.0, base_step=0.001)
        assert loaded.validate(spec) == []
        assert spec.stop_time == 4.0 and math.isnan(loaded.spec.stop_time)


def test_parse_problems_are_collected_together(tmp_path, fmus):
    body = """
    <ssd:Elements>
      <ssd:Component name="plant" source="fmus/Plant.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="L0"><ssv:Real value="abc"/></ssv:Parameter>
            <ssv:Parameter name="seed"><ssv:Integer value="1.5"/></ssv:Parameter>
            <ssv:Parameter name="linear"><ssv:Boolean value="yes"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="sub" type="application/x-ssp-definition" source="sub.ssd"/>
      <ssd:System name="nested"/>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="" startConnector="cmd" endElement="plant" endConnector="u_x"/>
      <ssd:Connection startElement="plant" startConnector="x_t"
                      endElement="plant" endConnector="u_x">
        <ssc:LinearTransformation factor="2" offset="0"/>
      </ssd:Connection>
    </ssd:Connections>
    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
      <ssv:ParameterSet version="1.0" name="s"><ssv:Parameters>
        <ssv:Parameter name="crane.L0"><ssv:Real value="1"/></ssv:Parameter>
      </ssv:Parameters></ssv:ParameterSet>
    </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"""
    write(tmp_path / "SystemStructure.ssd", ssd_text(body, experiment()))
    with load_system(tmp_path) as loaded:
        probs = loaded.problems
    expected = [
        "'L0'",  # not a number
        "'seed'",  # not an integer
        "'linear'",  # not a boolean
        "application/x-ssp-definition",
        "<System>",
        "system itself",
        "LinearTransformation",
        "'crane.L0'",
    ]
    for token in expected:
        assert sum(token in p for p in probs) == 1, (token, probs)
    assert len(probs) == len(expected)
    assert all("\n" not in p and p.startswith(str(tmp_path)) for p in probs)


@pytest.mark.parametrize(
    "text, reason",
    [
        ("<not xml", "not well-formed"),
        ('<?xml version="1.0"?><ssv:ParameterSet ' + SSV_NS + ' name="x"/>', "not an SSD"),
        (ssd_text("").replace('<ssd:System name="sys"></ssd:System>', ""), "no ssd:System"),
    ],
)
def test_unreadable_ssd_raises_system_file_error(tmp_path, text, reason):
    path = write(tmp_path / "x.ssd", text)
    with pytest.raises(SystemFileError, match=reason) as info:
        load_system(path)
    assert str(path) in str(info.value)
    with pytest.raises(SystemFileError, match="no such file"):
        load_system(tmp_path / "missing.ssp")


def test_ssv_without_namespace_declaration_is_read(tmp_path, fmus):
    # Files like Ecos' quarter_truck example use the ssv: prefix without xmlns.
    write(
        tmp_path / "p.ssv",
        '<?xml version="1.0"?><ssv:ParameterSet version="1.0" name="v"><ssv:Parameters>'
        '<ssv:Parameter name="L0"><ssv:Real value="0.8"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>",
    )
    body = good_body().replace(
        "</ssd:Connectors>\n      </ssd:Component>",
        '</ssd:Connectors><ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/>'
        "</ssd:ParameterBindings></ssd:Component>",
        1,
    )
    write(tmp_path / "SystemStructure.ssd", ssd_text(body, experiment()))
    with load_system(tmp_path) as loaded:
        assert loaded.problems == []
        assert loaded.spec.component("plant").parameters == {"L0": 0.8}


# --------------------------------------------------------------------------- validation


def test_broken_system_reports_every_problem_at_once(tmp_path, fmus):
    fake_fmu(tmp_path / "fmus" / "Plant1.fmu", PLANT_VARS, version="1.0")
    spec = SystemSpec(
        name="broken",
        components=(
            Component(
                "plant",
                fmus["plant"],
                {
                    "L0": True,
                    "F": 1.0,
                    "x_t": 2.0,
                    "nope": 1,
                    "linear": 1,
                    "seed": 2.5,
                    "label": "ok",
                },
            ),
            Component("sensor", fmus["sensor"], {"noise_std": 0.01}, step_size=0.0015),
            Component("ghost", tmp_path / "fmus" / "Missing.fmu"),
            Component("old", tmp_path / "fmus" / "Plant1.fmu"),
        ),
        connections=(
            Connection("plant", "x_t", "sensor", "x_t"),  # fine
            Connection("plant", "status", "sensor", "count"),  # Integer -> Real
            Connection("sensor", "u", "plant", "u_x"),  # fine
            Connection("sensor", "r", "plant", "u_x"),  # second source, unit m -> V
            Connection("plant", "u_x", "sensor", "x_t"),  # start is an input; 2nd source
            Connection("nobody", "y", "plant", "L0"),  # unknown component; end not input
            Connection("plant", "zzz", "sensor", "www"),  # unknown variables
        ),
        start_time=1.0,
        stop_time=1.0,
        base_step=0.001,
        source=tmp_path / "broken.ssd",
    )
    problems = validate_system(spec, parameter_units={("sensor", "noise_std"): "mm"})
    src = str(tmp_path / "broken.ssd")
    expected = {
        "stop time": "stop time 1.0 s is not after start time",
        "step": "component 'sensor': step size 0.0015 s is not an integer multiple",
        "missing": "component 'ghost': FMU not found",
        "fmi1": "component 'old': FMI version '1.0' is not 2.0",
        "int->real": "connection plant.status -> sensor.count: type mismatch Integer -> Real",
        "unit": "connection sensor.r -> plant.u_x: unit mismatch 'm' -> 'V'",
        "unit 2": "connection plant.u_x -> sensor.x_t: unit mismatch 'V' -> 'm'",
        "start causality": "component 'plant' variable 'u_x' has causality 'input', needs 'output'",
        "end causality": "component 'plant' variable 'L0' has causality 'parameter', needs 'input'",
        "unknown comp": "connection nobody.y -> plant.L0: no component named 'nobody'",
        "unknown start var": "component 'plant' (Plant.fmu) has no variable 'zzz'",
        "unknown end var": "component 'sensor' (Sensor.fmu) has no variable 'www'",
        "two sources u_x": "component 'plant' variable 'u_x': input has 2 sources",
        "two sources x_t": "component 'sensor' variable 'x_t': input has 2 sources",
        "bool for real": "component 'plant' parameter 'L0': Boolean value True for a Real",
        "calculated": "component 'plant' parameter 'F': causality 'calculatedParameter'",
        "output param": "component 'plant' parameter 'x_t': causality 'output'",
        "unknown param": "component 'plant' parameter 'nope': Plant.fmu has no such variable",
        "int for bool": "component 'plant' parameter 'linear': Integer value 1 for a Boolean",
        "real for int": "component 'plant' parameter 'seed': Real value 2.5 for an Integer",
        "param unit": "component 'sensor' parameter 'noise_std': value given in 'mm'",
    }
    for key, text in expected.items():
        hits = [p for p in problems if text in p]
        assert len(hits) == 1, (key, text, problems)
    assert len(problems) == len(expected), problems
    for p in problems:
        assert "\n" not in p
        assert p.startswith(src) or p.startswith(str(tmp_path / "fmus")), p


@pytest.mark.parametrize(
    "kind, reason",
    [
        ("not_zip", "not a zip archive"),
        ("truncated", "cannot read modelDescription.xml"),
        ("no_md", "no modelDescription.xml"),
        ("bad_xml", "cannot read modelDescription.xml"),
        ("fmi4", "FMI version '4.0' is not 2.0 or 3.0"),  # (FMI 3.0 is run: test_fmi3.py)
        ("me_only", "does not support co-simulation"),
    ],
)
def test_bad_fmus_are_problems_not_tracebacks(tmp_path, kind, reason):
    path = tmp_path / f"{kind}.fmu"
    if kind == "not_zip":
        path.write_bytes(b"this is no zip file")
    elif kind == "truncated":
        good = fake_fmu(tmp_path / "good.fmu", PLANT_VARS).read_bytes()
        path.write_bytes(good[: len(good) // 2])
        if not zipfile.is_zipfile(path):
            reason = "not a zip archive"
    elif kind == "no_md":
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("binaries/x.so", b"\0")
    elif kind == "bad_xml":
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion=")
    elif kind == "fmi4":
        fake_fmu(path, PLANT_VARS, version="4.0")
    else:
        fake_fmu(path, PLANT_VARS, cosim=False)
    spec = SystemSpec("s", (Component("plant", path),), (), stop_time=1.0, source=tmp_path / "s")
    problems = validate_system(spec)
    assert len(problems) == 1 and reason in problems[0] and "'plant'" in problems[0]
    assert problems[0].startswith(str(path))


def test_check_raises_validation_error_with_parse_and_fmu_problems(tmp_path, fmus):
    body = good_body(plant_src="fmus/Nope.fmu").replace(
        'endConnector="u_x"/>',
        'endConnector="u_x"/><ssd:Connection startElement="" startConnector="a" '
        'endElement="sensor" endConnector="count"/>',
    )
    write(tmp_path / "SystemStructure.ssd", ssd_text(body, experiment()))
    with load_system(tmp_path) as loaded, pytest.raises(ValidationError) as info:
        loaded.check()
    probs = info.value.problems
    assert len(probs) == 2
    assert "system itself" in probs[0] and "FMU not found" in probs[1]
    assert "\n" not in str(info.value)
    with pytest.raises(ValidationError):
        open_system(tmp_path)


def test_real_pythonfmu_fmu_validates(fault_fmu, tmp_path):
    spec = SystemSpec(
        "gains",
        (Component("a", fault_fmu, {"k": 3.0}), Component("b", fault_fmu, {"k": 0.5}, 0.01)),
        (Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")),
        stop_time=1.0,
        base_step=0.001,
    )
    assert validate_system(spec) == []
    archive = write_ssp(spec, tmp_path / "gains.ssp")
    with zipfile.ZipFile(archive) as zf:
        assert sorted(zf.namelist()) == [
            "SystemStructure.ssd",
            "resources/a.ssv",
            "resources/b.ssv",
            f"resources/{fault_fmu.name}",
        ]
    with open_system(archive, stop_time=2.0) as loaded:
        assert loaded.spec.stop_time == 2.0
        assert loaded.spec.component("b").parameters == {"k": 0.5}


# --------------------------------------------------------------------------- steps


@pytest.mark.parametrize(
    "base, step, ok",
    [
        (0.001, 0.05, True),
        (0.1, 0.3, True),  # 0.3 / 0.1 = 2.9999999999999996 in binary
        (0.001, 0.001, True),
        (0.001, 0.0015, False),
        (0.001, 0.0005, False),  # smaller than the base step
        (0.001, 0.05 * (1 + 1e-7), False),
        (0.001, 0.05 * (1 + 1e-12), True),  # within the 1e-9 relative tolerance
        (0.001, -0.05, False),
        (0.001, 0.0, False),
    ],
)
def test_step_multiples(base, step, ok):
    spec = SystemSpec(
        "s", (Component("c", Path("c.fmu"), step_size=step),), (), stop_time=1.0, base_step=base
    )
    assert (timing_problems(spec) == []) == ok


def test_step_multiples_are_judged_by_the_engine_clock(monkeypatch):
    """One tick rule: the SSP check asks the engine's Clock (its tolerance decides)."""
    from crane_cosim.master import clock

    spec = SystemSpec(
        "s", (Component("c", Path("c.fmu"), step_size=0.3003),), (), stop_time=6.006, base_step=0.1
    )
    assert any("integer multiple" in p for p in timing_problems(spec))
    monkeypatch.setattr(clock, "TICK_TOLERANCE", 1e-3)  # 3.003 ticks: within 1e-3 * 3
    assert not any("integer multiple" in p for p in timing_problems(spec))


@given(k=st.integers(1, 5000), base=st.sampled_from([1e-4, 1e-3, 2e-3, 5e-3, 0.01, 0.1]))
def test_integer_multiples_always_accepted(k, base):
    spec = SystemSpec(
        "s", (Component("c", Path("c.fmu"), step_size=k * base),), (), stop_time=1.0, base_step=base
    )
    assert timing_problems(spec) == []
    off = replace(spec, components=(Component("c", Path("c.fmu"), step_size=(k + 0.5) * base),))
    assert len(timing_problems(off)) == 1


@pytest.mark.parametrize(
    "start, stop, base, algo, expect",
    [
        (0.0, 1.0, 0.001, "jacobi", None),
        (0.0, 0.0, 0.001, "jacobi", "is not after start time"),
        (2.0, 1.0, 0.001, "jacobi", "is not after start time"),
        (0.0, 1.0, 0.0, "jacobi", "base step 0.0 s must be finite and > 0"),
        (0.0, 1.0, -1e-3, "jacobi", "must be finite and > 0"),
        (0.0, 1.0005, 0.001, "jacobi", "not a whole number of base steps"),
        (0.0, 1.0, 0.001, "newton", "algorithm 'newton'"),
    ],
)
def test_timing_problems(start, stop, base, algo, expect):
    spec = SystemSpec("s", (), (), start, stop, base, algo)
    probs = timing_problems(spec)
    assert probs == [] if expect is None else (len(probs) == 1 and expect in probs[0])


def test_step_factors_reproduce_libcosim_and_ecos_arithmetic():
    def spec(base, step):
        return SystemSpec(
            "s", (Component("c", Path("c.fmu"), step_size=step),), (), stop_time=1.0, base_step=base
        )

    # Hand-checked: 0.05 / 0.001 is exact in both tools.
    assert step_factors(spec(0.001, 0.05))["c"] == {"ours": 50, "libcosim": 50, "ecos": 50}
    # 0.07 / 0.01 = 7.000000000000001: Ecos' ceil() gives 8 (a 0.08 s step).
    assert step_factors(spec(0.01, 0.07))["c"] == {"ours": 7, "libcosim": 7, "ecos": 8}
    # 0.0157 s truncates to 15699999 ns in libcosim: no longer a multiple of 100000 ns.
    assert step_factors(spec(1e-4, 0.0157))["c"] == {"ours": 157, "libcosim": None, "ecos": 157}
    with pytest.raises(ConfigError, match="ecos=8"):
        write_ssd(spec(0.01, 0.07), Path("/nonexistent/x.ssd"))


# --------------------------------------------------------------------------- writing


def _spec(fmus: dict[str, Path], source: Path | None = None) -> SystemSpec:
    return SystemSpec(
        name="crane",
        components=(
            Component(
                "plant",
                fmus["plant"].resolve(),
                {"L0": 0.65, "linear": False, "seed": 3, "label": "A & <B>"},
            ),
            Component(
                "sensor",
                fmus["sensor"].resolve(),
                {"noise_std": 0.1 + 0.2, "obstacle[1].x_min": 1e-17},
                step_size=0.05,
            ),
        ),
        connections=(
            Connection("plant", "x_t", "sensor", "x_t"),
            Connection("sensor", "u", "plant", "u_x"),
        ),
        start_time=0.0,
        stop_time=12.5,
        base_step=0.001,
        algorithm="gauss-seidel",
        source=source,
    )


def test_round_trip_ssd(tmp_path, fmus):
    out = tmp_path / "scen" / "SystemStructure.ssd"
    spec = _spec(fmus)
    write_ssd(spec, out, parameter_files={"sensor": "ssv/sensor.ssv"})
    assert (tmp_path / "scen" / "ssv" / "sensor.ssv").is_file()
    with load_system(out) as loaded:
        assert loaded.problems == []
        assert loaded.spec == replace(spec, source=out)
        assert validate_system(loaded.spec) == []


def test_round_trip_ssp_and_cleanup(tmp_path, fmus):
    spec = _spec(fmus)
    archive = write_ssp(spec, tmp_path / "crane.ssp")
    with load_system(archive) as loaded:
        folder = loaded.directory
        got = loaded.spec
        assert loaded.problems == [] and validate_system(got) == []
        for c in got.components:
            assert folder in c.fmu.parents
            assert c.fmu.read_bytes() == spec.component(c.name).fmu.read_bytes()
        strip = [replace(c, fmu=Path(c.name)) for c in got.components]
        assert replace(got, components=tuple(strip), source=None) == replace(
            spec, components=tuple(replace(c, fmu=Path(c.name)) for c in spec.components)
        )
        assert got.source == archive
    assert not folder.exists() and loaded.closed


def test_written_ssd_matches_what_libcosim_and_ecos_read(tmp_path, fmus):
    """Check the literal element paths that libcosim's ssp_parser and Ecos' ssp.cpp look up."""
    out = write_ssd(_spec(fmus), tmp_path / "SystemStructure.ssd")
    root = etree.parse(str(out)).getroot()

    def q(el):  # the qualified name as boost::property_tree / pugixml see it
        return f"{el.prefix}:{etree.QName(el).localname}"

    def path(el, *names):
        for n in names:
            found = [c for c in el if isinstance(c.tag, str) and q(c) == n]
            assert len(found) == 1, (n, [q(c) for c in el if isinstance(c.tag, str)])
            el = found[0]
        return el

    assert q(root) == "ssd:SystemStructureDescription" and root.get("version") == "1.0"
    exp = path(root, "ssd:DefaultExperiment")
    assert exp.get("stopTime") == "12.5"
    anns = path(exp, "ssd:Annotations")
    osp = [a for a in anns if a.get("type") == "com.opensimulationplatform"]
    assert len(osp) == 1 and all(a.get("type") for a in anns)
    fixed = path(osp[0], "osp:Algorithm", "osp:FixedStepAlgorithm")
    assert float(fixed.get("baseStepSize")) == 0.001
    assert len(path(osp[0], "osp:Algorithm").attrib) == 0  # libcosim iterates its children
    elements = path(root, "ssd:System", "ssd:Elements")
    sets = set()
    for comp in elements:
        assert q(comp) == "ssd:Component" and comp.get("source").endswith(".fmu")
        for conn in path(comp, "ssd:Connectors"):
            assert conn.get("kind") in ("input", "output")
            assert [q(t) for t in conn] == ["ssc:Real"]
        pset = path(
            comp,
            "ssd:ParameterBindings",
            "ssd:ParameterBinding",
            "ssd:ParameterValues",
            "ssv:ParameterSet",
        )
        sets.add(pset.get("name"))
        for p in path(pset, "ssv:Parameters"):
            assert "." not in p.get("name") or p.get("name").startswith("obstacle[")
            assert len(p) == 1 and q(p[0]) in (
                "ssv:Real",
                "ssv:Integer",
                "ssv:Boolean",
                "ssv:String",
            )
    assert sets == {DEFAULT_PARAMETER_SET}  # Ecos groups sets across components by name
    sensor = next(c for c in elements if c.get("name") == "sensor")
    hints = [a for a in path(sensor, "ssd:Annotations") if a.get("type") == OSP_ANNOTATION_TYPE]
    assert float(path(hints[0], "osp:StepSizeHint").get("value")) == 0.05
    plant = next(c for c in elements if c.get("name") == "plant")
    kinds = {p.get("name"): q(p[0]) for p in plant.iter("{*}Parameter")}
    assert kinds == {
        "L0": "ssv:Real",
        "linear": "ssv:Boolean",
        "seed": "ssv:Integer",
        "label": "ssv:String",
    }


def test_writer_uses_fmu_types_for_integral_real_values(tmp_path, fmus):
    spec = replace(
        _spec(fmus), components=(Component("plant", fmus["plant"], {"L0": 1}),), connections=()
    )
    out = write_ssd(spec, tmp_path / "a.ssd")
    kinds = [etree.QName(e).localname for e in etree.parse(str(out)).iter("{*}Real")]
    assert kinds == ["Real"]  # L0 is Real in the FMU, so an int value is written as ssv:Real
    with load_system(out) as loaded:
        value = loaded.spec.component("plant").parameters["L0"]
        assert value == 1.0 and type(value) is float


# --------------------------------------------------------------------------- archives


def _zip(path: Path, entries: list[tuple[str, bytes]], symlink: str | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries:
            zf.writestr(name, data)
        if symlink:
            info = zipfile.ZipInfo(symlink)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, "/etc/passwd")
    return path


@pytest.mark.parametrize(
    "bad",
    ["../evil.txt", "resources/../../evil.txt", "/tmp/evil.txt", "..\\evil.txt", "C:/evil.txt"],
)
def test_unsafe_zip_entries_rejected(tmp_path, bad):
    ssd = ssd_text(good_body(), experiment()).encode()
    archive = _zip(tmp_path / "x.ssp", [("SystemStructure.ssd", ssd), (bad, b"pwned")])
    before = set(tmp_path.parent.rglob("evil.txt"))
    with pytest.raises(SystemFileError, match="unsafe entry"):
        load_system(archive)
    assert set(tmp_path.parent.rglob("evil.txt")) == before


def test_symlink_entry_rejected_and_temp_folder_removed(tmp_path, monkeypatch):
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    ssd = ssd_text(good_body(), experiment()).encode()
    archive = _zip(tmp_path / "x.ssp", [("SystemStructure.ssd", ssd)], symlink="resources/l")
    with pytest.raises(SystemFileError, match="symbolic link"):
        load_system(archive)
    no_ssd = _zip(tmp_path / "y.ssp", [("other.ssd", ssd)])
    with pytest.raises(SystemFileError, match=r"no SystemStructure\.ssd"):
        load_system(no_ssd)
    (tmp_path / "z.ssp").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(SystemFileError):
        load_system(tmp_path / "z.ssp")
    assert list((tmp_path / "tmp").iterdir()) == []


def test_source_escaping_archive_is_a_problem(tmp_path):
    ssd = ssd_text(good_body(plant_src="../../outside.fmu"), experiment()).encode()
    archive = _zip(tmp_path / "x.ssp", [("SystemStructure.ssd", ssd)])
    with load_system(archive) as loaded:
        assert [c.name for c in loaded.spec.components] == ["sensor"]
        assert any("points outside the archive" in p for p in loaded.problems)


# --------------------------------------------------------------------------- overrides


def test_overrides_return_a_new_spec(fmus):
    spec = _spec(fmus)
    new = apply_overrides(spec, stop_time=3.0, base_step=0.0005, algorithm="jacobi")
    assert (new.stop_time, new.base_step, new.algorithm) == (3.0, 0.0005, "jacobi")
    assert (spec.stop_time, spec.base_step, spec.algorithm) == (12.5, 0.001, "gauss-seidel")
    assert new.component("sensor").step_size == 0.05
    for kwargs, text in [
        ({"base_step": 0.0}, "must be > 0"),
        ({"base_step": float("nan")}, "must be finite"),
        ({"algorithm": "rk4"}, "must be one of"),
        ({"base_step": 0.003}, "'sensor': step size 0.05 s is not an integer multiple"),
        ({"stop_time": -1.0}, "is not after start time"),
        ({"swaps": ["plant"]}, "expected INSTANCE=FILE.fmu"),
        ({"swaps": {"crane": "x.fmu"}}, "no component named 'crane'"),
        ({"swaps": {"plant": "/nonexistent.fmu"}}, "file not found"),
    ]:
        with pytest.raises(ConfigError) as info:
            apply_overrides(spec, **kwargs)
        assert any(text in m for m in [str(info.value), *info.value.problems]), (text, info.value)
        assert "\n" not in str(info.value)


def test_swap_accepted_and_refused(tmp_path, fmus):
    spec = _spec(fmus)
    twin = fake_fmu(tmp_path / "other" / "Plant2.fmu", PLANT_VARS)
    new = apply_overrides(spec, swaps=[f"plant={twin}"])
    assert new.component("plant").fmu == twin.absolute()
    assert new.component("sensor") == spec.component("sensor")
    assert validate_system(new) == []

    lacking = [v for v in PLANT_VARS if v[0] not in ("x_t", "seed")]
    bad = fake_fmu(tmp_path / "other" / "PlantOld.fmu", lacking)
    with pytest.raises(ValidationError) as info:
        apply_overrides(spec, swaps={"plant": bad})
    msg = str(info.value)
    assert msg.startswith("--swap plant refused: ") and "\n" not in msg and "(+1 more)" in msg
    assert len(info.value.problems) == 2
    assert "has no variable 'x_t'" in info.value.problems[0]
    assert "parameter 'seed'" in info.value.problems[1]
    assert parse_swaps(["a=b.fmu", " c = d.fmu "]) == {"a": Path("b.fmu"), "c": Path("d.fmu")}


# --------------------------------------------------------------------------- hypothesis


_MUTATION_BASE: dict[str, object] = {}


def _base_ssd(tmp: Path) -> str:
    if "text" not in _MUTATION_BASE:
        fake_fmu(tmp / "fmus" / "Plant.fmu", PLANT_VARS)
        fake_fmu(tmp / "fmus" / "Sensor.fmu", SENSOR_VARS)
        spec = _spec({"plant": tmp / "fmus" / "Plant.fmu", "sensor": tmp / "fmus" / "Sensor.fmu"})
        out = write_ssd(spec, tmp / "base" / "SystemStructure.ssd")
        _MUTATION_BASE["text"] = out.read_text(encoding="utf-8")
    return str(_MUTATION_BASE["text"])


_JUNK = st.sampled_from(
    [
        "",
        "x",
        "-1",
        "nan",
        "1e400",
        "../..",
        "<",
        "&amp;",
        "0",
        "plant",
        "sensor.L0",
        "true",
        "\u00e9",
        "%00",
        "file:///dev/null",
        "http://x/y.fmu",
        "C:/x.fmu",
    ]
)


@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_mutated_ssd_only_raises_master_errors(tmp_path_factory, data):
    tmp = tmp_path_factory.getbasetemp() / "mutations"
    text = _base_ssd(tmp)
    how = data.draw(st.sampled_from(["bytes", "attr", "drop", "dup"]))
    if how == "bytes":
        raw = bytearray(text.encode())
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(raw) - 1))
            j = data.draw(st.integers(i, min(len(raw), i + 40)))
            raw[i:j] = data.draw(st.binary(max_size=8))
        mutated = bytes(raw)
    else:
        root = etree.fromstring(text.encode())
        els = [e for e in root.iter() if isinstance(e.tag, str)]
        el = data.draw(st.sampled_from(els))
        if how == "attr" and el.attrib:
            key = data.draw(st.sampled_from(sorted(el.attrib)))
            el.set(key, data.draw(_JUNK))
        elif how == "drop" and el.getparent() is not None:
            el.getparent().remove(el)
        elif el.getparent() is not None:
            el.addnext(etree.fromstring(etree.tostring(el)))
        mutated = etree.tostring(root)
    case = tmp / "case"
    case.mkdir(parents=True, exist_ok=True)
    (case / "SystemStructure.ssd").write_bytes(mutated)
    # sources in the base SSD are relative to base/: keep them valid from case/
    try:
        with load_system(case) as loaded:
            problems = loaded.validate()
            assert all(isinstance(p, str) and "\n" not in p for p in problems)
    except MasterError as exc:
        assert "\n" not in str(exc)
