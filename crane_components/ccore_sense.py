"""Compiled sensor and recognition kernels: ``native/sense_core.c`` bound through ctypes.

:class:`NativeUltrasonicArray` and :class:`NativeObstacleRecognizer` are
:class:`~crane_components.uss.UltrasonicArray` and
:class:`~crane_components.recognition.ObstacleRecognizer` with their hot parts in C:
the cone ray casts of :meth:`~crane_components.uss.UltrasonicArray.true_ranges`, and
the whole of :meth:`~crane_components.recognition.ObstacleRecognizer.update` after its
input checks (free-ray samples, echo caps, refutation, cell summary). The Python
classes stay the reference and compute everything made once (ray directions, the
fan's floor ranges and hulls, tolerances); the C code performs the per-reading
arithmetic with the same operations in the same order, so the readings, every
evidence array and the grid are bit for bit those of the Python classes.
:func:`make_sensor` and :func:`make_recognizer` select by ``core`` (0 Python, the
default; 1 native), falling back to Python with one warning line without gcc, as
:func:`crane_components.ccore.make_plant` does.

The module imports neither pythonfmu nor fmpy.
"""

from __future__ import annotations

import copy
import ctypes
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .ccore import NATIVE, _check_core, _fallback, load_library
from .geometry import Box, Workspace
from .params import DEFAULT_PARAMETERS, CraneParameters
from .recognition import ObstacleRecognizer
from .uss import DENSE_RINGS, FREE_RINGS, SensorConfig, UltrasonicArray, _check_reading

__all__ = [
    "NativeObstacleRecognizer",
    "NativeUltrasonicArray",
    "as_native",
    "make_recognizer",
    "make_sensor",
    "sense_library",
]

_VP, _D, _L = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "ss_true_ranges": (None, [_VP, _VP, _L, _L, _VP, _VP, _VP, _VP, _L, _VP, _VP]),
    "ss_reading": (None, [_VP, _VP, _VP, _VP, _VP, _VP, _L, _VP, _VP, _VP]),
    "rc_update": (ctypes.c_int, [_VP, _VP, _VP, _VP, _D, _D, _D, _VP, _VP]),
}
#: Largest sensor count of the C update (its per-sensor arrays are on the stack).
_MAX_COUNT = 64
#: Entries of the creep reference (``native/sense_core.c``: C_CAP, C_NEED, C_KEY).
_CREEP_CAP, _CREEP_NEED, _CREEP_KEY = 4, 5, 7


def sense_library() -> ctypes.CDLL:
    """The compiled kernels of ``native/sense_core.c`` (built on first use).

    Raises
    ------
    NativeCoreUnavailable
        If gcc or the source is missing or the build fails.
    """
    return load_library("csense", ("sense_core.c",), (), _SIGNATURES)


def _addr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


class _Transient:
    """Pickling without the ctypes handles (attribute ``_nat``, rebuilt on first use)."""

    def __getstate__(self) -> dict[str, Any]:
        state = dict(super().__getstate__())  # type: ignore[misc]
        state["_nat"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)


# =========================================================================== sensor
class NativeUltrasonicArray(_Transient, UltrasonicArray):
    """:class:`~crane_components.uss.UltrasonicArray` with its cone ray casts in C.

    The same constructor, methods and readings (bit for bit): :meth:`true_ranges`
    casts in ``ss_true_ranges`` (the slab method of
    :func:`~crane_components.uss.first_hits`, the fan's floor ranges and the box
    pre-selection by hull of :meth:`UltrasonicArray.true_ranges`); noise, dropouts,
    spurious echoes and dead sensors are the Python class's, drawn from the same
    generator.

    Raises
    ------
    NativeCoreUnavailable
        If the library cannot be built or loaded.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:  # UltrasonicArray's arguments
        sense_library()  # fail before anything else
        self._nat: dict[str, Any] | None = None
        super().__init__(*args, **kwargs)

    def _bind(self) -> dict[str, Any]:
        lib = sense_library()
        lo = np.ascontiguousarray(self._lo, dtype=float)
        hi = np.ascontiguousarray(self._hi, dtype=float)
        nb = lo.shape[0]
        o = (ctypes.c_double * 3)()
        c, n = self.config, self.config.count
        bufs = {k: np.zeros(n) for k in ("t", "noise", "drop", "hit", "frac", "r")}
        valid = np.zeros(n, dtype=np.uint8)
        dead = None if self._dead is None else self._dead.astype(np.uint8)
        cfg = (ctypes.c_double * 6)(
            c.r_min, c.r_max, c.resolution, c.noise_std, c.dropout_prob, c.spurious_prob
        )
        addr = {k: _addr(v) for k, v in bufs.items()}
        reading_args = (
            addr["t"], addr["noise"], addr["drop"], addr["hit"], addr["frac"],
            None if dead is None else _addr(dead), n, cfg, addr["r"], _addr(valid),
        )  # fmt: skip
        nat = {
            **bufs,
            "valid": valid,
            "dead": dead,
            "cfg": cfg,
            "reading": lib.ss_reading,
            "reading_args": reading_args,
            "spurious": c.spurious_prob > 0.0,
            "cast": lib.ss_true_ranges,
            "keep": (lo, hi),
            "lo": _addr(lo) if nb else None,
            "hi": _addr(hi) if nb else None,
            "nb": nb,
            "use": ctypes.create_string_buffer(max(nb, 1)),
            "o": o,
            "fans": {},
            "z": self.config.height(self.params),
            "off": self.config.mount_offset,
        }
        self._nat = nat
        return nat

    def _cfan(self, nat: dict[str, Any], h: float | None) -> tuple:
        """Per bearing: the fan of :meth:`_fan` as contiguous arrays, their addresses and
        an output buffer."""
        d, floor_ranges, hull = self._fan(h)
        d = np.ascontiguousarray(d, dtype=float)
        fr = np.ascontiguousarray(floor_ranges, dtype=float)
        hl = None if hull is None else np.ascontiguousarray(np.stack(hull), dtype=float)
        out = np.empty(d.shape[0])
        cf = (
            (d, fr, hl, out),
            _addr(d),
            d.shape[0],
            d.shape[1],
            _addr(fr),
            None if hl is None else _addr(hl),
            out,
            _addr(out),
        )
        fans = nat["fans"]
        if len(fans) > 64:
            fans.clear()
        fans[h] = cf
        return cf

    def _cast(self, nat: dict[str, Any], x_t: Any, y_t: Any, heading: Any) -> np.ndarray | None:
        """The casts of :meth:`true_ranges` into the bearing's output buffer (returned, not
        a copy); None for an input that is not finite (not cast)."""
        try:
            x_t, y_t = float(x_t), float(y_t)
            h = self.config.heading if heading is None else float(heading)
        except (TypeError, ValueError):
            return None
        if not (math.isfinite(x_t) and math.isfinite(y_t) and math.isfinite(h)):
            return None
        key = None if heading is None else h
        cf = nat["fans"].get(key)
        if cf is None:
            cf = self._cfan(nat, key)
        _, d, n, m, fr, hull, out, out_addr = cf
        o, off = nat["o"], nat["off"]
        o[0] = x_t + off * math.cos(h)  # _origin's arithmetic
        o[1] = y_t + off * math.sin(h)
        o[2] = nat["z"]
        nat["cast"](o, d, n, m, fr, hull, nat["lo"], nat["hi"], nat["nb"], nat["use"], out_addr)
        return out

    def true_ranges(self, x_t: float, y_t: float, heading: float | None = None) -> np.ndarray:
        """As :meth:`UltrasonicArray.true_ranges` (the casts in C)."""
        out = self._cast(self._nat or self._bind(), x_t, y_t, heading)
        if out is None:
            return super().true_ranges(x_t, y_t, heading)  # raises, naming the input
        return out.copy()

    def measure(self, x_t: float, y_t: float, heading: float | None = None) -> np.ndarray:
        """As :meth:`UltrasonicArray.measure` (casts, noise, quantisation, faults in C; the
        same draws from the same generator)."""
        nat = self._nat or self._bind()
        pose = (x_t, y_t, heading)
        t = nat["t"]
        if pose == self._last_pose:  # the trolley has not moved: the same cone casts
            t[:] = self._last_ranges
        else:
            out = self._cast(nat, x_t, y_t, heading)
            if out is None:
                return super().measure(x_t, y_t, heading)  # raises, naming the input
            t[:] = out
            self._last_pose, self._last_ranges = pose, t.copy()
        rng, noise, drop, hit, frac = self._rng, nat["noise"], nat["drop"], nat["hit"], nat["frac"]
        rng.standard_normal(out=noise)
        rng.random(out=drop)
        if nat["spurious"]:
            rng.random(out=hit)
            rng.random(out=frac)
        nat["reading"](*nat["reading_args"])
        self.valid = nat["valid"].astype(bool)
        return nat["r"].copy()


# =========================================================================== recognition
class NativeObstacleRecognizer(_Transient, ObstacleRecognizer):
    """:class:`~crane_components.recognition.ObstacleRecognizer` updating in C.

    The same constructor, methods, evidence arrays and grid (bit for bit):
    :meth:`update` checks its input as the Python class does and then performs the
    whole reading in ``rc_update`` (the free-ray samples, the echo caps, the
    refutation at the fine cells that changed and the summary of their grid cells).
    Evidence arrays replaced from outside are taken up at the next update; arrays
    that are not contiguous float64 (or more than 64 sensors) are updated by the
    Python class.

    Raises
    ------
    NativeCoreUnavailable
        If the library cannot be built or loaded.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        sense_library()
        self._nat: dict[str, Any] | None = None
        super().__init__(*args, **kwargs)

    def _arrays(self) -> tuple[np.ndarray, ...]:
        g = self.grid
        return (
            self.fine_ceiling, self.fine_soft, self.fine_need, self.fine_occ, self.fine_hard,
            g.state, g.height, g.bound, self.silent,
        )  # fmt: skip

    def _bind(self) -> dict[str, Any] | None:
        """The C call's arguments for the present arrays, or None if they do not fit."""
        arrays = self._arrays()
        g, k, c = self.grid, self._k, self.config
        fine = (self._nxf, self._nyf)
        want = (
            [(fine, np.float64)] * 5 + [((g.nx, g.ny), np.int8)] + [((g.nx, g.ny), np.float64)] * 2
        )
        want.append(((c.count,), np.dtype(ctypes.c_long)))
        for a, (shape, dtype) in zip(arrays, want, strict=True):
            ok = isinstance(a, np.ndarray) and a.shape == shape and a.dtype == dtype
            if not ok or not a.flags.c_contiguous or not a.flags.writeable:
                self._nat = None
                return None
        if c.count > _MAX_COUNT:
            return None
        nf, nc = self._nxf * self._nyf, g.nx * g.ny
        scratch = (
            np.zeros(nf, dtype=np.uint8),
            np.empty(nf, dtype=np.dtype(ctypes.c_long)),
            np.zeros(nc, dtype=np.uint8),
            np.empty(nc, dtype=np.dtype(ctypes.c_long)),
        )
        ws = self.workspace
        geo = (ctypes.c_double * 11)(
            self._fine, ws.x_size, ws.y_size, ws.z_size, self.H, self._sin_steep, c.r_max,
            self.free_margin, self.refute_tol, self.floor_tol, self.CREEP,
        )  # fmt: skip
        n_free = len(self._directions(c.heading, FREE_RINGS)[0])
        n_dense = len(self._directions(c.heading, DENSE_RINGS)[0])
        dims = (ctypes.c_long * 7)(c.count, n_free, n_dense, g.nx, g.ny, k, self.floor_in_range)
        creep = np.zeros(_CREEP_KEY + 2 * c.count)  # no creep reference yet
        ptrs = (ctypes.c_void_p * 18)(*(_addr(a) for a in (*arrays, *scratch, creep)))
        r = np.empty(c.count)
        nat = {
            "fn": sense_library().rc_update,
            "arrays": arrays,
            "scratch": scratch,
            "geo": geo,
            "dims": dims,
            "ptrs": ptrs,
            "r": r,
            "r_addr": _addr(r),
            "dirs": {},
            "off": c.mount_offset,
            "creep": creep,
            "tols": self._tols(),
        }
        self._grow(nat, c.count * n_free * 64)
        self._nat = nat
        return nat

    @staticmethod
    def _grow(nat: dict[str, Any], cap: int) -> None:
        """Room for ``cap`` free-ray samples in the creep reference (x, y, value, margin)."""
        samples = tuple(np.empty(cap) for _ in range(4))
        nat["samples"] = samples
        for k, a in enumerate(samples):
            nat["ptrs"][14 + k] = _addr(a)
        nat["creep"][:] = 0.0  # no reference: the next reading is applied in full
        nat["creep"][_CREEP_CAP] = cap

    def refresh(self) -> None:
        """As :meth:`ObstacleRecognizer.refresh` (also forgets the creep reference)."""
        super().refresh()
        if self._nat is not None:
            self._nat["creep"][0] = 0.0

    def _tols(self) -> tuple[float, ...]:
        return (self.free_margin, self.refute_tol, self.floor_tol, self.CREEP)

    def _stale(self, nat: dict[str, Any]) -> bool:
        """True if an array or a tolerance was replaced since :meth:`_bind`."""
        a, g = nat["arrays"], self.grid
        return (
            nat["tols"] != self._tols()
            or a[0] is not self.fine_ceiling
            or a[1] is not self.fine_soft
            or a[2] is not self.fine_need
            or a[3] is not self.fine_occ
            or a[4] is not self.fine_hard
            or a[5] is not g.state
            or a[6] is not g.height
            or a[7] is not g.bound
            or a[8] is not self.silent
        )

    def _cdirs(self, nat: dict[str, Any], h: float) -> tuple[int, int]:
        df = np.ascontiguousarray(self._directions(h, FREE_RINGS), dtype=float)
        dd = np.ascontiguousarray(self._directions(h, DENSE_RINGS), dtype=float)
        dirs = nat["dirs"]
        if len(dirs) > 64:
            dirs.clear()
        dirs[h] = (_addr(df), _addr(dd), df, dd)
        return dirs[h]

    def update(
        self, ranges: np.ndarray, x_t: float, y_t: float, heading: float | None = None
    ) -> Any:
        """As :meth:`ObstacleRecognizer.update` (the reading fused in C)."""
        nat = self._nat
        if nat is None or self._stale(nat):
            nat = self._bind()
            if nat is None:
                return super().update(ranges, x_t, y_t, heading)
        c = self.config
        r = np.asarray(ranges, dtype=float)
        try:
            x, y = float(x_t), float(y_t)
            h = c.heading if heading is None else float(heading)
            good = math.isfinite(x) and math.isfinite(y) and math.isfinite(h)
        except (TypeError, ValueError):
            good = False
        if not good or r.shape != (c.count,):
            _check_reading(c, ranges, x_t, y_t, heading)  # raises, naming the input
            raise AssertionError("unreachable: the reading was refused above")
        h = float(h)
        nat["r"][:] = r
        dirs = nat["dirs"].get(h) or self._cdirs(nat, h)
        off = nat["off"]
        o0 = x + off * math.cos(h)  # _origin's arithmetic
        o1 = y + off * math.sin(h)
        rc = nat["fn"](nat["geo"], nat["dims"], nat["ptrs"], nat["r_addr"], o0, o1, h, *dirs[:2])
        if rc:  # a range not finite or < 0: nothing changed
            _check_reading(c, ranges, x_t, y_t, heading)
            raise AssertionError("unreachable: the reading was refused above")
        creep = nat["creep"]
        if creep[_CREEP_NEED] > creep[_CREEP_CAP]:  # the samples did not fit: more room
            self._grow(nat, int(creep[_CREEP_NEED]) * 2)
        self.updates += 1
        return self.grid


# =========================================================================== selection
def as_native(core: UltrasonicArray | ObstacleRecognizer) -> Any:
    """A native copy of a Python sensor or recognizer, in the same state.

    Parameters
    ----------
    core : UltrasonicArray or ObstacleRecognizer
        The Python core (its noise generator, evidence and grid are copied).

    Returns
    -------
    NativeUltrasonicArray or NativeObstacleRecognizer

    Raises
    ------
    NativeCoreUnavailable
        If the library cannot be built or loaded.
    TypeError
        For another kind of object.
    """
    sense_library()
    if isinstance(core, ObstacleRecognizer):
        cls: type = NativeObstacleRecognizer
    elif isinstance(core, UltrasonicArray):
        cls = NativeUltrasonicArray
    else:
        raise TypeError(f"as_native: not a sensor or recognizer: {type(core).__name__}")
    state = copy.deepcopy(core.__getstate__() if hasattr(core, "__getstate__") else vars(core))
    out = cls.__new__(cls)
    out.__dict__.update(state)
    out._nat = None
    return out


def make_sensor(
    obstacles: Sequence[Box],
    workspace: Workspace | None = None,
    config: SensorConfig | None = None,
    params: CraneParameters = DEFAULT_PARAMETERS,
    core: int = 0,
) -> UltrasonicArray:
    """The sensor array selected by ``core`` (0 Python, the reference; 1 native C).

    ``obstacles``, ``workspace``, ``config``, ``params`` as
    :class:`~crane_components.uss.UltrasonicArray`; without a working gcc the native
    choice falls back to the Python class (one warning line).
    """
    args = (obstacles, workspace, config, params)
    if _check_core(core) == NATIVE and _fallback("sensor", sense_library):
        return NativeUltrasonicArray(*args)
    return UltrasonicArray(*args)


def make_recognizer(*args: Any, core: int = 0, **kwargs: Any) -> ObstacleRecognizer:
    """The obstacle recognizer selected by ``core``, as :func:`make_sensor`.

    The other arguments are :class:`~crane_components.recognition.ObstacleRecognizer`'s.
    """
    if _check_core(core) == NATIVE and _fallback("recognition", sense_library):
        return NativeObstacleRecognizer(*args, **kwargs)
    return ObstacleRecognizer(*args, **kwargs)
