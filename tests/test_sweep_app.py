"""The generic sweep machinery with a non-crane application, the crane defaults, the settle rule.

The toy application below (this module's ``APP``) knows one parameter ``k``
and one figure ``y``; a sweep of it must neither accept nor report anything of
the crane's.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from crane_cosim.master.errors import ConfigError

from crane_cosim.app import crane_sweep, resources
from crane_cosim.app.outcome import REST_WAIT_S, settled
from crane_cosim.app.sweep import RunTask, execute_run, expand, parse_sweep
from crane_cosim.app.sweep_app import SweepApp, get_app

TOY = __name__  # the import name of this module: the toy application


def _check_name(name: str, where: str) -> None:
    if name != "k":
        raise ConfigError(f"{where}unknown parameter {name!r}: the toy knows only 'k'")


def _prepare(params: Any, run_id: str, layout: Any, run_dir: Path, fmu_dir: Path) -> dict:
    (run_dir / "toy.json").write_text(json.dumps({"k": params["k"]}))
    return {"twice_k": 2 * params["k"]}


APP = SweepApp(
    name="toy",
    check_name=_check_name,
    check_base=lambda base, where: None,
    layout_keys=frozenset(),
    prepare=_prepare,
    fmu_dir=lambda given: Path(given or "."),
    ensure_fmus=lambda folder: None,
    figures=("y", "success", "twice_k"),
    success=lambda s: s["y"] > 0,
    default_plots=lambda varied, rows: [],
    settle_after_s=None,
)

#: A run "simulation": y = k - 1 from the prepared folder.
TOY_RUN = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    run = Path(sys.argv[1])
    k = json.loads((run / "toy.json").read_text())["k"]
    (run / "summary.json").write_text(json.dumps({"ended": "completed", "y": k - 1.0}))
    """
)


def test_a_sweep_of_another_application_uses_its_names_columns_and_rule(tmp_path: Path) -> None:
    spec = parse_sweep({"grid": {"k": [0, 1, 2, 3]}}, app=TOY)
    assert spec.app == TOY and spec.settle_after_s is None  # the toy's default: none
    with pytest.raises(ConfigError, match="the toy knows only 'k'"):
        parse_sweep({"base": {"variant": "paper_2dof_case2"}}, app=TOY)
    with pytest.raises(ConfigError, match="unknown parameter 'k'"):
        parse_sweep({"grid": {"k": [1]}})  # the crane application does not know it
    script = tmp_path / "toy_run.py"
    script.write_text(TOY_RUN)
    rows = []
    for p in expand(spec):
        task = RunTask(
            point=p,
            run_dir=str(tmp_path / "runs" / p.run_id),
            command=(sys.executable, str(script)),
            app=spec.app,
        )
        rows.append(execute_run(task))
    assert [r["status"] for r in rows] == ["ok"] * 4, rows
    assert [r["y"] for r in rows] == [-1.0, 0.0, 1.0, 2.0]
    assert [r["success"] for r in rows] == [False, False, True, True]
    assert [r["twice_k"] for r in rows] == [0, 2, 4, 6]
    assert not any(k in r for r in rows for k in ("transport_time_s", "n_obstacles"))


def test_crane_defaults_settle_and_fmu_folder(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    assert get_app() is crane_sweep.APP
    spec = parse_sweep({})
    assert spec.settle_after_s == crane_sweep.SETTLE_AFTER_S >= 3.0
    assert parse_sweep({"settle_after_s": False}).settle_after_s is None
    # the FMU folder is the one `crane-cosim run` builds into: fmus/build here ...
    assert crane_sweep.fmu_dir(None) == resources.build_dir() == resources.ROOT / "fmus" / "build"
    # ... and the user cache of an installed package
    monkeypatch.setattr(resources, "is_source_checkout", lambda: False)
    monkeypatch.setenv("CRANE_COSIM_CACHE", str(tmp_path / "cache"))
    assert crane_sweep.fmu_dir(None) == tmp_path / "cache" / "fmus" / "build"
    assert crane_sweep.fmu_dir("/x/y") == Path("/x/y")


class _Ex:
    """Just enough of an Execution for the settle rule: a time and the trolley speed."""

    def __init__(self, time: float, vx: float | None, vy: float = 0.0) -> None:
        self.time, self.vx, self.vy = time, vx, vy

    def get(self, instance: str, variable: str) -> float:
        if self.vx is None:
            raise KeyError(f"{instance}.{variable}")
        return {"vx_t": self.vx, "vy_t": self.vy}[variable]


def test_settle_rule_waits_for_the_trolley_to_rest() -> None:
    from crane_cosim.app.outcome import REST_SPEED

    due = 10.0
    assert not settled(_Ex(9.99, 0.0), due)  # not yet due, even at rest
    assert settled(_Ex(10.0, 0.0), due)  # due and at rest
    # 0.8 mm/s on each axis is 1.13 mm/s in the plane: still moving
    assert not settled(_Ex(12.0, 0.8 * REST_SPEED, 0.8 * REST_SPEED), due)
    assert settled(_Ex(12.0, 0.5 * REST_SPEED, 0.5 * REST_SPEED), due)
    assert not settled(_Ex(due + REST_WAIT_S - 0.05, 1.0), due)
    assert settled(_Ex(due + REST_WAIT_S, 1.0), due)  # waited long enough: stop anyway
    assert settled(_Ex(10.0, None), due)  # no trolley speed: the time alone
