"""The compiled sensor and recognition kernels (``crane_components.ccore_sense``) against the
Python classes they speed up, bit for bit.

The Python :class:`UltrasonicArray` and :class:`ObstacleRecognizer` are the reference
(their own tests hold them to hand-computed geometry and to the whole-grid rule); the
native classes must give the same readings, validity flags, evidence arrays, grid and
silent counters after every reading: random layouts, poses, bearings, noise,
dropouts, spurious echoes, dead sensors, rays that miss the floor, creeping poses,
cell edges (hypothesis), state copies, bad input, and the paper run's CSV.
"""

from __future__ import annotations

import logging
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from crane_cosim.crane_components import ccore, ccore_sense
from crane_cosim.crane_components.ccore_sense import (
    NativeObstacleRecognizer,
    NativeUltrasonicArray,
    as_native,
    make_recognizer,
    make_sensor,
)
from crane_cosim.crane_components.errors import InputError, ParameterError
from crane_cosim.crane_components.geometry import Box, Workspace
from crane_cosim.crane_components.recognition import ObstacleRecognizer
from crane_cosim.crane_components.uss import SensorConfig, UltrasonicArray
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
FINE = ("fine_ceiling", "fine_soft", "fine_need", "fine_occ", "fine_hard")

pytestmark = pytest.mark.skipif(
    not ccore._fallback("sensor", ccore_sense.sense_library), reason="no gcc: no native kernels"
)


def _boxes(rng: np.random.Generator, ws: Workspace, k: int) -> list[Box]:
    out = []
    for _ in range(k):
        x0, y0 = rng.uniform(0.0, 0.85 * ws.x_size), rng.uniform(0.0, 0.8 * ws.y_size)
        x1 = min(x0 + rng.uniform(0.01, 0.25), ws.x_size)
        y1 = min(y0 + rng.uniform(0.01, 0.2), ws.y_size)
        out.append(Box(x0, x1, y0, y1, rng.uniform(0.01, ws.z_size)))
    return out


def _config(rng: np.random.Generator, seed: int) -> SensorConfig:
    return SensorConfig(
        heading=float(rng.uniform(-math.pi, math.pi)),
        noise_std=float(rng.choice([0.0, 0.002])),
        dropout_prob=float(rng.choice([0.0, 0.1])),
        spurious_prob=float(rng.choice([0.0, 0.1])),
        resolution=float(rng.choice([0.0, 0.003])),
        dead_mask=int(rng.integers(0, 4)),
        depression_deg=float(rng.choice([55.0, 40.0, 0.0])),  # 0: some rays miss the floor
        mount_offset=float(rng.choice([0.0, 0.05])),
        seed=seed,
    )


def _same_rec(a: ObstacleRecognizer, b: ObstacleRecognizer, where: str) -> None:
    for name in FINE:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), f"{name} {where}"
    for name in ("state", "height", "bound"):
        x, y = getattr(a.grid, name), getattr(b.grid, name)
        assert x.tobytes() == y.tobytes(), f"grid.{name} {where}"
    assert np.array_equal(a.silent, b.silent) and a.updates == b.updates, where


def _poses(rng: np.random.Generator, ws: Workspace, n: int):
    """Jumps, creeping by sub-micrometres, repeated poses and other bearings."""
    x, y = 0.2, 0.3
    for _ in range(n):
        u = rng.random()
        if u < 0.3:
            x, y = float(rng.uniform(-0.1, ws.x_size)), float(rng.uniform(-0.1, ws.y_size))
        elif u < 0.8:
            x, y = x + float(rng.normal(0.0, 1e-6)), y + float(rng.normal(0.0, 1e-6))
        yield x, y, (None if rng.random() < 0.7 else float(rng.uniform(-math.pi, math.pi)))


@pytest.mark.parametrize("seed", range(6))
def test_sensor_and_recognizer_equal_python_on_random_drives(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    ws = Workspace() if seed % 3 else Workspace(0.8, 0.5, 0.3)
    cfg = _config(rng, seed)
    boxes = _boxes(rng, ws, int(rng.integers(0, 5)))
    py_s, c_s = UltrasonicArray(boxes, ws, cfg), NativeUltrasonicArray(boxes, ws, cfg)
    kw = {"cell": float(rng.choice([0.05, 0.04])), "fine_factor": int(rng.choice([5, 4]))}
    py_r, c_r = (
        ObstacleRecognizer(ws, config=cfg, **kw),
        NativeObstacleRecognizer(ws, config=cfg, **kw),
    )
    hits = 0
    for k, (x, y, h) in enumerate(_poses(rng, ws, 70)):
        t = py_s.true_ranges(x, y, h)
        assert t.tobytes() == c_s.true_ranges(x, y, h).tobytes(), (k, x, y, h)
        hits += bool(np.any(t < py_s._fan(h)[1]))
        r = py_s.measure(x, y, h)
        assert r.tobytes() == c_s.measure(x, y, h).tobytes(), (k, x, y, h)
        assert np.array_equal(py_s.valid, c_s.valid) and c_s.valid.dtype == bool
        assert py_r.update(r, x, y, h) is py_r.grid and c_r.update(r, x, y, h) is c_r.grid
        _same_rec(py_r, c_r, f"after reading {k} at ({x!r}, {y!r}, {h!r})")
    assert hits or not boxes or cfg.depression_deg == 0.0  # boxes were seen


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-0.2, 1.4),
    y=st.floats(-0.2, 0.95),
    cells=st.tuples(st.integers(0, 120), st.integers(0, 75)),
    on_edge=st.booleans(),
    ranges=st.lists(st.floats(0.0, 4.5), min_size=7, max_size=7),
    heading=st.one_of(st.none(), st.floats(-math.pi, math.pi)),
)
def test_one_reading_equals_python_hypothesis(x, y, cells, on_edge, ranges, heading) -> None:
    """Arbitrary ranges (echoes, no echoes, beyond r_max) at arbitrary poses, also with the
    origin exactly on a fine-cell edge, after a first reading that seeds evidence."""
    if on_edge:  # the sensors' origin on a 1 cm cell corner
        x, y = cells[0] * 0.01, cells[1] * 0.01
    py_r, c_r = ObstacleRecognizer(), NativeObstacleRecognizer()
    arr = UltrasonicArray([Box(0.5, 0.7, 0.3, 0.5, 0.2)])
    first = arr.measure(0.3, 0.4)
    for rec in (py_r, c_r):
        rec.update(first, 0.3, 0.4)
        rec.update(np.array(ranges), x, y, heading)
    _same_rec(py_r, c_r, f"at ({x!r}, {y!r}, {heading!r})")


def test_no_floor_in_range_and_lost_echoes() -> None:
    cfg = SensorConfig(r_max=0.5, noise_std=0.002, seed=3)  # the cone misses the floor in range
    py_r, c_r = ObstacleRecognizer(config=cfg), NativeObstacleRecognizer(config=cfg)
    assert not py_r.floor_in_range
    for k, (x, y, h) in enumerate(_poses(np.random.default_rng(7), Workspace(), 30)):
        r = np.full(7, 0.5) if k % 3 else np.linspace(0.1, 0.6, 7)
        py_r.update(r, x, y, h)
        c_r.update(r, x, y, h)
        _same_rec(py_r, c_r, f"reading {k}")


def test_state_copies_reset_and_replaced_arrays() -> None:
    rng = np.random.default_rng(5)
    boxes = _boxes(rng, Workspace(), 3)
    cfg = SensorConfig(noise_std=0.002, dropout_prob=0.1, seed=4)
    py_s, py_r = UltrasonicArray(boxes, config=cfg), ObstacleRecognizer(config=cfg)
    poses = list(_poses(rng, Workspace(), 40))
    for x, y, h in poses[:20]:
        py_r.update(py_s.measure(x, y, h), x, y, h)
    # a native copy of the Python state, and a pickled native copy, continue identically
    c_s, c_r = as_native(py_s), as_native(py_r)
    c_s2, c_r2 = pickle.loads(pickle.dumps(c_s)), pickle.loads(pickle.dumps(c_r))
    for x, y, h in poses[20:]:
        r = py_s.measure(x, y, h)
        for s, rec in ((c_s, c_r), (c_s2, c_r2)):
            assert s.measure(x, y, h).tobytes() == r.tobytes()
            rec.update(r, x, y, h)
        py_r.update(r, x, y, h)
        _same_rec(py_r, c_r, "as_native")
        _same_rec(py_r, c_r2, "pickled")
    # reset (new arrays) and arrays replaced from outside are taken up
    for rec in (py_r, c_r):
        rec.reset()
        rec.update(r, 0.4, 0.3)
    _same_rec(py_r, c_r, "after reset")
    for rec in (py_r, c_r):
        rec.fine_ceiling = np.full_like(rec.fine_ceiling, 0.02)
        rec.refresh()
        rec.update(r, 0.5, 0.3)
    _same_rec(py_r, c_r, "replaced ceiling")
    for rec in (py_r, c_r):  # a tolerance changed
        rec.refute_tol = 0.02
        rec.update(r, 0.52, 0.3)
    _same_rec(py_r, c_r, "changed tolerance")
    for rec in (py_r, c_r):  # a Fortran-ordered array: the Python update serves it
        rec.fine_soft = np.asfortranarray(rec.fine_soft)
        rec.update(r, 0.55, 0.3)
    _same_rec(py_r, c_r, "Fortran-ordered array")
    with pytest.raises(TypeError):
        as_native(object())


def test_bad_input_named_and_nothing_changed() -> None:
    s, rec = NativeUltrasonicArray([Box(0.5, 0.7, 0.3, 0.5, 0.2)]), NativeObstacleRecognizer()
    r = s.measure(0.3, 0.4)
    rec.update(r, 0.3, 0.4)
    before = [getattr(rec, n).copy() for n in FINE] + [rec.silent.copy(), rec.grid.state.copy()]
    cases = [
        (np.r_[r[:6], math.nan], 0.3, 0.4, None, "ranges"),
        (np.r_[r[:6], -0.1], 0.3, 0.4, None, "ranges"),
        (r[:6], 0.3, 0.4, None, "ranges"),
        (r, math.inf, 0.4, None, "x_t"),
        (r, 0.3, math.nan, None, "y_t"),
        (r, 0.3, 0.4, math.nan, "heading"),
        (np.r_[r[:6], math.nan], math.nan, 0.4, None, "ranges"),  # the first bad one is named
    ]
    for ranges, x, y, h, name in cases:
        with pytest.raises(InputError) as err:
            rec.update(ranges, x, y, h)
        assert err.value.name == name
    after = [getattr(rec, n) for n in FINE] + [rec.silent, rec.grid.state]
    assert all(a.tobytes() == b.tobytes() for a, b in zip(before, after, strict=True))
    assert rec.updates == 1
    for x, y, h, name in ((math.nan, 0.4, None, "x_t"), (0.3, 0.4, math.inf, "heading")):
        for call in (s.true_ranges, s.measure):
            with pytest.raises(InputError) as err:
                call(x, y, h)
            assert err.value.name == name


def test_select_and_fallback_without_gcc(monkeypatch: pytest.MonkeyPatch, tmp_path, caplog) -> None:
    boxes = [Box(0.5, 0.7, 0.3, 0.5, 0.2)]
    assert type(make_sensor(boxes, core=1)) is NativeUltrasonicArray
    assert type(make_recognizer(core=1)) is NativeObstacleRecognizer
    assert (
        type(make_sensor(boxes)) is UltrasonicArray
        and type(make_recognizer()) is ObstacleRecognizer
    )
    with pytest.raises(ParameterError):
        make_sensor(boxes, core=2)
    monkeypatch.setattr(ccore, "_LIBS", {})
    monkeypatch.setattr(ccore._fallback, "said", False, raising=False)
    monkeypatch.setenv("CRANE_COSIM_CACHE", str(tmp_path))  # nothing cached there
    monkeypatch.setattr(ccore.shutil, "which", lambda name: None)
    with caplog.at_level(logging.WARNING, logger=ccore.__name__):
        s, rec = make_sensor(boxes, core=1), make_recognizer(core=1)
    assert type(s) is UltrasonicArray and type(rec) is ObstacleRecognizer
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "gcc not found" in lines[0] and "Python core" in lines[0]
    with pytest.raises(ccore.NativeCoreUnavailable):
        NativeObstacleRecognizer()


def _paper_csv(tmp_path: Path, stop: float, core: int) -> bytes:
    from benchmarks.cosim_contenders import drive_direct  # the root: pytest's pythonpath
    from crane_cosim.app.crosscheck import _outputs
    from crane_cosim.app.scenario import CraneScenario, crane_system

    spec = crane_system(CraneScenario(stop_time=stop), ROOT / "fmus" / "build")
    signals, _ = _outputs(spec)
    csv = tmp_path / f"direct_{core}.csv"
    job = {"ssp": spec, "csv": str(csv), "signals": signals, "interval_ticks": 50}
    drive_direct(job, core=core)
    return csv.read_bytes()


@pytest.mark.parametrize(
    "stop", [pytest.param(8.0, id="8s"), pytest.param(60.0, id="60s", marks=pytest.mark.slow)]
)
def test_paper_run_csv_identical(tmp_path: Path, stop: float) -> None:
    """The direct floor with every native core (plant, controller, sensor casts,
    recognition) writes the Python floor's CSV byte for byte."""
    py, c = _paper_csv(tmp_path, stop, 0), _paper_csv(tmp_path, stop, 1)
    rows = np.loadtxt(py.decode().splitlines()[1:], delimiter=",")
    assert rows.shape[0] == round(stop / 0.05) + 1 and np.ptp(rows[:, 1:], axis=0).max() > 0.1
    assert py == c


def test_creeping_shortcut_grows_its_room_and_forgets_on_refresh() -> None:
    """Creeping readings reuse the stored samples of the last full one; too little room
    for them is grown (the reading is then applied in full), and refresh() forgets them."""
    arr = UltrasonicArray([Box(0.45, 0.6, 0.3, 0.5, 0.15)])
    py_r, c_r = ObstacleRecognizer(), NativeObstacleRecognizer()
    rng = np.random.default_rng(11)
    x, y = 0.25, 0.4
    r = arr.measure(x, y)
    for rec in (py_r, c_r):
        rec.update(r, x, y)
    c_r._grow(c_r._nat, 10)  # room for 10 samples only
    for k in range(40):
        x, y = x + float(rng.normal(0.0, 2e-6)), y + float(rng.normal(0.0, 2e-6))
        if k == 20:
            for rec in (py_r, c_r):  # evidence edited from outside, then refreshed
                rec.fine_ceiling[40:50, 30:40] = np.inf
                rec.refresh()
        for rec in (py_r, c_r):
            rec.update(r, x, y)  # the same ranges: the same free-ray samples
        _same_rec(py_r, c_r, f"creeping reading {k}")
    creep = c_r._nat["creep"]
    assert creep[ccore_sense._CREEP_CAP] > 1000 and creep[3] > 1000  # grown, samples stored
