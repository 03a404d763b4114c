"""Layout files (master.layout_file): format, one-line errors, `layout check`, `run --layout`."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.layout import Layout
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray
from crane_cosim.master.errors import ConfigError

from crane_cosim.app.cli import main
from crane_cosim.app.families import FAMILIES, family_layout
from crane_cosim.app.layout_file import (
    EXIT_INFEASIBLE,
    apply_layout,
    layout_toml,
    load_layout,
    parse_layout,
)
from crane_cosim.app.scenario import (
    N_SLOTS,
    PAPER_GOAL,
    PAPER_LAYOUT,
    PAPER_START,
    VARIANTS,
    crane_system,
)
from crane_cosim.app.summary import layout_from_parameters

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenarios" / "layouts"

GOOD = """
version = 1
name = "two"
start = [0.05, 0.10, 0.0]
goal = [1.05, 0.65, 0.32]
[workspace]
size = [1.2, 0.75, 0.35]
[[box]]
x = [0.55, 0.67]
y = [0.05, 0.50]
height = 0.18
[[box]]
x = [0.70, 0.78]
y = [0.20, 0.42]
height = 0.30
"""


def _write(tmp_path: Path, text: str, name: str = "l.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _problems(tmp_path: Path, text: str) -> list[str]:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_layout(path)
    return info.value.problems


def test_the_paper_example_is_the_paper_layout() -> None:
    lay = load_layout(EXAMPLES / "paper.toml")
    assert lay.boxes == PAPER_LAYOUT
    assert lay.start == PAPER_START and lay.goal == PAPER_GOAL
    assert lay.workspace == Workspace()


@pytest.mark.parametrize("family", list(FAMILIES))
def test_each_family_example_reproduces_its_family(family: str) -> None:
    lay = load_layout(EXAMPLES / f"{family}.toml")
    ref = family_layout(family, 1)
    assert lay.boxes == ref.boxes and lay.start == ref.start and lay.goal == ref.goal


def test_round_trip_and_millimetres(tmp_path: Path) -> None:
    ref = family_layout("clutter", 3)
    back = parse_layout(tomllib.loads(layout_toml(ref)), "x.toml")
    assert back == ref
    mm = parse_layout(
        {
            "units": "mm",
            "start": [50, 100, 0],
            "goal": [1050, 650, 320],
            "box": [{"x": [550, 670], "y": [50, 500], "height": 180}],
        }
    )
    assert mm.boxes[0] == pytest.approx(Box(0.55, 0.67, 0.05, 0.50, 0.18))
    assert mm.start == pytest.approx(PAPER_START) and mm.goal == pytest.approx(PAPER_GOAL)


def test_defaults_are_the_paper_world(tmp_path: Path) -> None:
    lay = load_layout(_write(tmp_path, ""))
    assert lay == Layout((), PAPER_START, PAPER_GOAL, Workspace(), "l")


_BOX = "[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.4]\nheight = 0.1\n"


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        ("[[box]]\nx = [1.1, 1.3]\ny = [0.3, 0.4]\nheight = 0.1\n", "box[1].x", "outside"),
        ("[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.8]\nheight = 0.1\n", "box[1].y", "outside"),
        ("[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.4]\nheight = 0.4\n", "box[1].height", "above"),
        ("[[box]]\nx = [0.5, 0.4]\ny = [0.3, 0.4]\nheight = 0.1\n", "box[1].x", "negative"),
        ("[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.4]\nheight = -0.1\n", "box[1].height", "negative"),
        ("[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.4]\nheight = 'tall'\n", "box[1].height", "string"),
        ("[[box]]\nx = [0.4, 0.5]\ny = [0.3, 0.4]\n", "box[1].height", "missing"),
        (_BOX + "colour = 'red'\n", "box[1].colour", "unknown key"),
        ("obstacles = []\n", "obstacles", "unknown key"),
        ("start = [0.0, 0.1]\n", "start", "array of 3"),
        ("start = [true, 0.1, 0.0]\n", "start[0]", "boolean"),
        ("goal = [1.18, 0.65, 0.32]\n", "goal", "reachable"),
        ("units = 'cm'\n", "units", "mm"),
        ("version = 2\n", "version", "not supported"),
        ("[workspace]\nsize = [1.2, 0.0, 0.35]\n", "workspace.size", "> 0"),
        ("[workspace]\nsides = [1.2, 0.75, 0.35]\n", "workspace.sides", "unknown key"),
        ("start = [0.45, 0.35, 0.0]\n" + _BOX, "start", "inside box[1]"),
        ("goal = [0.45, 0.35, 0.05]\n" + _BOX, "goal", "inside box[1]"),
        (_BOX * (N_SLOTS + 1), "box", f"at most {N_SLOTS}"),
    ],
)
def test_every_mistake_is_one_line_naming_file_and_field(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    problems = _problems(tmp_path, text)
    assert len(problems) == 1, problems
    line = problems[0]
    assert "\n" not in line
    assert line.startswith(f"{tmp_path / 'l.toml'}: {field}: "), line
    assert words in line


def test_several_mistakes_give_one_line_each(tmp_path: Path) -> None:
    text = "colour = 1\nstart = [0.45, 0.35, 0.0]\n" + _BOX + "[[box]]\nx = [0.4]\ny = [0, 1]\n"
    problems = _problems(tmp_path, text)
    fields = [p.split(": ")[1] for p in problems]
    assert fields == ["colour", "box[2].height", "box[2].x", "box[2].y", "start"], problems


def test_not_toml_names_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[[box]\nx = 1\n")
    with pytest.raises(ConfigError, match=r"l\.toml: not a valid TOML layout file"):
        load_layout(path)
    with pytest.raises(ConfigError, match="cannot be read"):
        load_layout(tmp_path / "missing.toml")


# --------------------------------------------------------------------------- CLI


def test_layout_check_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["layout", "check", str(EXAMPLES / "paper.toml")]) == 0
    out = capsys.readouterr().out
    assert "narrowest passage" in out and out.strip().splitlines()[-1].startswith("feasible")
    # a wall with a gap 10 mm narrower than load radius + margin on either side
    narrow = _write(
        tmp_path,
        "[[box]]\nx = [0.5, 0.6]\ny = [0.0, 0.3]\nheight = 0.35\n"
        "[[box]]\nx = [0.5, 0.6]\ny = [0.4754, 0.75]\nheight = 0.35\n",
        "narrow.toml",
    )
    assert main(["layout", "check", str(narrow)]) == EXIT_INFEASIBLE
    assert "NOT feasible" in capsys.readouterr().out
    assert main(["layout", "check", str(narrow), "--margin", "0.02"]) == 0
    capsys.readouterr()
    bad = _write(tmp_path, "start = [0.45, 0.35, 0.0]\n" + _BOX + "height2 = 1\n", "bad.toml")
    assert main(["layout", "check", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(
        line.startswith("crane-cosim layout check: error: ") for line in err
    )


def test_layout_family_prints_a_layout_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["layout", "family", "zigzag", "1003"]) == 0
    text = capsys.readouterr().out
    assert parse_layout(tomllib.loads(text)).boxes == family_layout("zigzag", 1003).boxes
    assert main(["layout", "family", "zigzags", "1"]) == 2


# --------------------------------------------------------------------------- run --layout


def test_apply_layout_sets_one_world_for_sensor_planner_and_rating() -> None:
    spec = crane_system(VARIANTS["beyond_paper"])
    lay = family_layout("clutter", 1000)
    assert len(lay.boxes) > len(PAPER_LAYOUT)
    new = apply_layout(spec, lay)
    p = {c.name: dict(c.parameters) for c in new.components}
    rated = layout_from_parameters(p["sensor"], p["planner"], p["plant"])
    assert rated.boxes == lay.boxes and rated.goal == lay.goal
    assert (p["plant"]["x0"], p["plant"]["y0"], p["plant"]["z0"]) == lay.start
    for inst in ("sensor", "planner"):
        assert p[inst]["obstacle_count"] == len(lay.boxes)
    # fewer boxes than the scenario had: the old slots are gone, not left behind
    one = apply_layout(spec, Layout((Box(0.5, 0.6, 0.3, 0.4, 0.1),), PAPER_START, (0.9, 0.4, 0.1)))
    sensor = dict(one.component("sensor").parameters)
    assert "obstacle[2].x_min" not in sensor and sensor["obstacle_count"] == 1
    assert dict(one.component("planner").parameters)["z_g"] == 0.1
    # the rest of the scenario is untouched
    assert dict(one.component("controller").parameters) == dict(
        spec.component("controller").parameters
    )
    with pytest.raises(ConfigError, match="no instance 'sensor'"):
        apply_layout(
            type(spec)(spec.name, tuple(c for c in spec.components if c.name != "sensor"), ()),
            lay,
        )


def test_run_with_a_layout_of_more_than_8_boxes(tmp_path: Path, built_fmus: Path) -> None:
    seed = next(s for s in range(1000, 1100) if len(family_layout("clutter", s).boxes) > 8)
    lay = Layout(
        family_layout("clutter", seed).boxes, (0.08, 0.12, 0.0), (1.0, 0.6, 0.25), Workspace()
    )
    assert len(lay.boxes) > 8
    path = _write(tmp_path, layout_toml(lay), "many.toml")
    out = tmp_path / "out"
    args = ["run", str(ROOT / "scenarios" / "beyond_paper"), "--layout", str(path)]
    code = main([*args, "--stop-time", "0.1", "--out", str(out), "--quiet", "--no-plots"])
    assert code == 3  # EXIT_NO_SUCCESS: 0.1 s is not enough to arrive, and nothing failed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "completed" and summary["outcome"] == "time limit"
    assert summary["layout"] == str(path)
    with (out / "results.csv").open() as f:
        rows = {round(float(r["time"]), 3): r for r in csv.DictReader(f)}
    assert float(rows[0.0]["plant.x_t"]) == pytest.approx(0.08)
    assert float(rows[0.0]["plant.y_t"]) == pytest.approx(0.12)
    # the sensor FMU's reading of the step at 0.05 s (the trolley has moved < 0.1 mm)
    # is that of the core on the layout's boxes at the layout's start. (The reading
    # made at initialisation, held until 0.05 s, sees the paper's start: the plant
    # reports its outputs' default start values during initialisation mode.)
    ref = UltrasonicArray(list(lay.boxes), lay.workspace, SensorConfig()).measure(0.08, 0.12)
    got = np.array([float(rows[0.05][f"sensor.r[{k}]"]) for k in range(1, 8)])
    assert got == pytest.approx(ref, abs=1e-12)
    # a file with a mistake: exit 2, nothing run
    bad = _write(tmp_path, "[[box]]\nx = [0.5, 0.4]\ny = [0.3, 0.4]\nheight = 0.1\n", "bad.toml")
    assert main([*args[:2], "--layout", str(bad), "--out", str(tmp_path / "o2")]) == 2
    assert not (tmp_path / "o2" / "results.csv").exists()
