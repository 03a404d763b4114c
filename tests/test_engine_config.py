"""ExecutionConfig: one validated set of run options, handed on whole."""

from __future__ import annotations

from pathlib import Path

import pytest
from crane_cosim.master.engine import ALGORITHMS, Execution, ExecutionConfig
from crane_cosim.master.engine.algorithms import make_algorithm
from crane_cosim.master.engine.slave import MockSlave
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.system import Component, SystemSpec


def _spec() -> SystemSpec:
    return SystemSpec(
        name="s",
        components=(Component("a", Path("a.fmu"), {"k": 2.0}, 0.2),),
        connections=(),
        start_time=0.0,
        stop_time=1.0,
        base_step=0.1,
        algorithm="gauss-seidel",
    )


def test_from_spec_takes_the_spec_and_applies_overrides():
    cfg = ExecutionConfig.from_spec(_spec(), on_discard="continue", algorithm=None)
    assert (cfg.stop_time, cfg.base_step, cfg.algorithm) == (1.0, 0.1, "gauss-seidel")
    assert cfg.step_sizes == {"a": 0.2} and cfg.parameters == {"a": {"k": 2.0}}
    assert cfg.on_discard == "continue"
    assert ExecutionConfig.from_spec(_spec(), algorithm="Jacobi").algorithm == "jacobi"


@pytest.mark.parametrize(
    "bad",
    [
        {"algorithm": "newton"},
        {"on_discard": "retry"},
        {"max_init_rounds": 0},
        {"init_tolerance": -1.0},
        {"init_tolerance": float("nan")},
    ],
)
def test_bad_options_are_config_errors(bad):
    with pytest.raises(ConfigError):
        ExecutionConfig(**bad)


def test_unknown_option_is_named():
    with pytest.raises(ConfigError, match="stop_tim"):
        ExecutionConfig().with_options(stop_tim=2.0)


def test_config_is_frozen_and_an_execution_keeps_it():
    cfg = ExecutionConfig(stop_time=0.5, base_step=0.1)
    with pytest.raises(AttributeError):
        cfg.stop_time = 1.0  # type: ignore[misc]
    with Execution([MockSlave("a", outputs={"y": 0.0})], [], cfg, algorithm="gauss-seidel") as ex:
        assert ex.config.algorithm == "gauss-seidel" and ex.config.stop_time == 0.5
        assert ex.run().ticks == 5
    assert cfg.algorithm == "jacobi"  # the given config is not changed


def test_every_algorithm_name_has_an_implementation_of_that_name():
    assert {make_algorithm(name).name for name in ALGORITHMS} == set(ALGORITHMS)
