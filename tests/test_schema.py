"""Sweep and layout files are checked against JSON Schemas (master.schema, jsonschema)."""

from __future__ import annotations

import pytest
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.schema import field_name, schema_problems
from jsonschema import Draft202012Validator

from crane_cosim.app.layout_file import LAYOUT_SCHEMA
from crane_cosim.app.sweep_schema import SWEEP_SCHEMA, check_sweep_shape


@pytest.mark.parametrize("schema", [LAYOUT_SCHEMA, SWEEP_SCHEMA])
def test_schemas_are_valid_json_schemas(schema: dict) -> None:
    Draft202012Validator.check_schema(schema)  # raises SchemaError otherwise


def test_field_names_count_sections_from_one_and_items_from_zero() -> None:
    assert field_name(["box", 1, "x", 0], one_based=["box"]) == "box[2].x[0]"
    assert field_name(["start", 2]) == "start[2]"


def test_every_mistake_of_a_sweep_is_listed_in_file_order(tmp_path) -> None:
    src = tmp_path / "s.toml"
    data = {"keep_runs": "yes", "grid": [1], "nosuch": 1, "plot": [{"x": "a", "z": 1}]}
    with pytest.raises(ConfigError) as info:
        check_sweep_shape(data, src)
    fields = [p.split(": ")[1] for p in info.value.problems]
    assert fields == [
        "keep_runs",
        "grid",
        "unknown keys ['nosuch']; allowed",
        "plot[1].y",  # a missing key first in its table
        "plot[1]",
    ]
    first = str(info.value)
    assert first.startswith(f"{src}: keep_runs: expected true or false") and "+4 more" in first


def test_templates_get_the_context_and_the_value() -> None:
    schema = {
        "type": "object",
        "properties": {"h": {"type": "number", "x-expect": "a number [{unit}]"}},
    }
    lines, fields = schema_problems({"h": "tall"}, schema, "f.toml", context={"unit": "mm"})
    assert lines == ["f.toml: h: expected a number [mm], got string 'tall'"] and fields == {"h"}


def test_sweep_command_gets_typed_arguments_from_the_cli(monkeypatch, tmp_path, capsys) -> None:
    import types

    import crane_cosim.app.sweep as sw
    from crane_cosim.app.cli import main

    seen = {}

    def fake(path, out, **kw):
        seen.update(path=path, out=out, **kw)
        rows = [{"status": "ok", "run": "a", "index": 0, "error": None}]
        return types.SimpleNamespace(
            rows=rows, table=tmp_path / "t.csv", parquet=None, plots=[], resumed=0,
            count=lambda s: sum(r["status"] == s for r in rows),
        )  # fmt: skip

    monkeypatch.setattr(sw, "sweep", fake)
    assert main(["sweep", str(tmp_path / "s.toml"), "--workers", "2", "--keep-runs"]) == 0
    assert seen == {
        "path": tmp_path / "s.toml",
        "out": None,
        "scheduler": None,
        "workers": 2,
        "keep_runs": True,
    }
    assert "1 runs: 1 ok, 0 failed, 0 timeout" in capsys.readouterr().out
