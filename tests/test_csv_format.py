"""The CSV writer's block formatting against ``repr`` of every value, row by row.

:class:`CsvObserver` formats a block of rows in one pass and formats a held
column (one that changes in fewer than a quarter of the rows) once per change;
the text must be what ``repr`` of each float and each integer gives, whatever
the values: ``-0.0`` next to ``0.0``, NaN, infinities, subnormals, integers
and booleans, held and changing columns, blocks of any length.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from crane_cosim.master.engine.observers import CsvObserver
from crane_cosim.master.engine.results import Probe

_SPECIAL = [0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 1e16, 0.1, 1 / 3, -2.5e-300]


class _Published:
    """An execution's outputs as an observer sees them: real and integer buffers."""

    def __init__(self, kinds: list[str]) -> None:
        self.names = [f"c.v{i}" for i in range(len(kinds))]
        self.kinds = kinds
        self.buffers = {
            "real": np.zeros(kinds.count("real")),
            "integer": np.zeros(kinds.count("integer"), np.int32),
            "boolean": np.zeros(kinds.count("boolean"), np.int32),
        }
        seen = dict.fromkeys(self.buffers, 0)
        self.located = []
        for k in kinds:
            self.located.append((k, seen[k]))
            seen[k] += 1

    def output_names(self) -> list[str]:
        return list(self.names)

    def probe(self, names: list[str]) -> Probe:
        return Probe.over(self.buffers, names, self.located)

    def put(self, row: list) -> None:
        for (kind, j), v in zip(self.located, row, strict=True):
            self.buffers[kind][j] = v


def _rows(rng: np.random.Generator, kinds: list[str], n: int) -> list[list]:
    """``n`` rows: per column either held (a few changes) or changing, drawn with specials."""
    cols = []
    for kind in kinds:
        held = rng.random() < 0.5
        changes = rng.random(n) < (0.05 if held else 1.0)
        values, v = [], None
        for i in range(n):
            if v is None or changes[i]:
                if kind == "real":
                    v = (
                        float(rng.choice(_SPECIAL))
                        if rng.random() < 0.3
                        else rng.normal() * 10.0 ** rng.integers(-8, 9)
                    )
                elif kind == "integer":
                    v = int(rng.integers(-(2**31), 2**31))
                else:
                    v = int(rng.integers(0, 2))
            values.append(v)
        cols.append(values)
    return [list(r) for r in zip(*cols, strict=True)]


def _reference(times: list[float], rows: list[list], kinds: list[str]) -> str:
    """Row by row: ``repr`` of each float, ``repr(int(...))`` of each integer or boolean."""
    out = []
    for t, row in zip(times, rows, strict=True):
        cells = [
            repr(float(v)) if k == "real" else repr(int(v)) for v, k in zip(row, kinds, strict=True)
        ]
        out.append(",".join([repr(t), *cells]) + "\n")
    return "".join(out)


@pytest.mark.parametrize(
    ("seed", "n", "flush_every"), [(0, 600, 100), (1, 517, 7), (2, 3, 1), (3, 300, 256)]
)
def test_block_formatting_is_repr_of_every_value(tmp_path, seed, n, flush_every):
    rng = np.random.default_rng(seed)
    kinds = list(rng.choice(["real", "real", "real", "integer", "boolean"], 12))
    ex = _Published(kinds)
    rows = _rows(rng, kinds, n)
    times = [i * 1e-3 for i in range(n)]
    path = tmp_path / "r.csv"
    obs = CsvObserver(path, flush_every=flush_every)
    obs.start(ex)
    for i, (t, row) in enumerate(zip(times, rows, strict=True)):
        ex.put(row)
        obs.observe(ex, i, t)
    obs.finish(ex, None)
    header, body = path.read_text().split("\n", 1)
    assert header == ",".join(["time", *ex.names])
    assert body == _reference(times, rows, kinds)
    assert obs.rows == n


def test_rows_written_before_a_failure_stay_in_the_file(tmp_path):
    """Rows still waiting in the block are formatted and written by ``finish`` after an error."""
    ex = _Published(["real", "integer"])
    path = tmp_path / "r.csv"
    obs = CsvObserver(path, flush_every=100)
    obs.start(ex)
    for i in range(5):
        ex.put([-0.0 if i % 2 else 0.0, i])
        obs.observe(ex, i, i * 0.5)
    obs.finish(ex, RuntimeError("the run failed"))
    lines = path.read_text().splitlines()
    assert lines[1:] == [f"{i * 0.5!r},{'-0.0' if i % 2 else '0.0'},{i}" for i in range(5)]


def test_read_results_csv_gives_back_every_value_written(tmp_path):
    """What the writer wrote, read back: the same bits; empty lines and short rows left out."""
    from crane_cosim.master.generic_report import read_results_csv

    rng = np.random.default_rng(7)
    kinds = ["real", "real", "integer", "real"]
    ex = _Published(kinds)
    rows = _rows(rng, kinds, 400)
    path = tmp_path / "r.csv"
    obs = CsvObserver(path, flush_every=64)
    obs.start(ex)
    for i, row in enumerate(rows):
        ex.put(row)
        obs.observe(ex, i, i * 1e-3)
    obs.finish(ex, None)
    cols = read_results_csv(path)
    assert list(cols) == ["time", *ex.names]
    want = np.array([[float(v) for v in row] for row in rows])
    for j, name in enumerate(ex.names):
        assert np.array_equal(cols[name].view(np.int64), want[:, j].view(np.int64)), name
    # a quoted header cell, an empty line and a short row (a run cut off while writing)
    path.write_text('time,"a,b"\n0.0,1.5\n\n0.1\n0.2,-0.0\n')
    cols = read_results_csv(path)
    assert list(cols) == ["time", "a,b"]
    assert cols["time"].tolist() == [0.0, 0.2] and cols["a,b"][1] == 0.0
    assert np.signbit(cols["a,b"][1])
