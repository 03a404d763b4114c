"""Compiled plant and controller cores: the C cores of ``native/`` bound through ctypes.

:class:`NativeCranePlant` and :class:`NativeAntiSwayController` have the interface
of :class:`crane_components.plant.CranePlant` and
:class:`crane_components.controller.AntiSwayController` and give the same numbers:
the Python cores stay the reference and compute everything that is designed once
(the plant's step-size coefficients, the controller's LQR gains, notch and
reference-model coefficients); the C code (``native/crane_model.c``,
``native/controller_core.c`` behind the flat interface ``native/ccore_api.c``, no
FMI layer) does the per-step arithmetic with the same operations in the same
order. :func:`make_plant` and :func:`make_controller` select the core by
``core`` (:data:`PYTHON` = 0, the default, or :data:`NATIVE` = 1).

The library is compiled with gcc on first use into a cache folder
(``$CRANE_COSIM_CACHE``, else ``$XDG_CACHE_HOME/crane-cosim``, else
``~/.cache/crane-cosim``; the file name carries a hash of the sources and flags,
so a changed source is rebuilt). Without gcc, or without the ``native/`` sources,
:func:`make_plant` / :func:`make_controller` fall back to the Python core and log
one warning line saying why; the classes themselves raise
:class:`NativeCoreUnavailable`.

The native controller implements the paper's configuration (feed-forward or
2-DOF, notch on or off, equal X/Y acceleration limits): input shapers, rope-length
scheduling, ``keep_in`` and the other options beyond the paper are refused
(:class:`~crane_components.errors.ParameterError` naming them).

The module imports neither pythonfmu nor fmpy.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import math
import os
import shutil
import struct
import subprocess
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from .controller import AntiSwayController, ControllerConfig
from .errors import InputError, ParameterError
from .params import DEFAULT_PARAMETERS, CraneParameters
from .plant import CranePlant

__all__ = [
    "NATIVE",
    "PYTHON",
    "NativeAntiSwayController",
    "NativeCoreUnavailable",
    "NativeCranePlant",
    "library",
    "make_controller",
    "make_plant",
    "native_available",
]

#: ``core`` values: the Python reference core, the compiled C core.
PYTHON, NATIVE = 0, 1

NATIVE_DIR = Path(__file__).resolve().parents[1] / "native"
_SOURCES = ("ccore_api.c", "crane_model.c", "controller_core.c")
_HEADERS = ("crane_model.h", "controller_core.h")
_CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math", "-shared")
_log = logging.getLogger(__name__)

_VP, _D, _I, _L, _SZ = (
    ctypes.c_void_p,
    ctypes.c_double,
    ctypes.c_int,
    ctypes.c_long,
    ctypes.c_size_t,
)
_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "ccp_size": (_SZ, []),
    "ccp_offsets": (None, [_VP, _VP]),
    "ccp_init": (None, [_VP, _VP, _I]),
    "ccp_refresh": (None, [_VP]),
    "ccp_set_linear": (None, [_VP, _D, _VP, _VP]),
    "ccp_set_nonlinear": (None, [_VP, _D, _L, _D, _VP, _VP]),
    "ccp_step": (_I, [_VP, _D, _D, _D, _D]),
    "ccc_size": (_SZ, []),
    "ccc_out_offset": (_SZ, []),
    "ccc_init": (_I, [_VP, _VP, _I, _I, _VP, _SZ]),
    "ccc_set_axis": (None, [_VP, _I, _VP]),
    "ccc_set_hoist": (None, [_VP, _D, _D, _D]),
    "ccc_reset": (None, [_VP]),
    "ccc_step": (_I, [_VP, _VP]),
    "ccc_profile_done": (_I, [_VP]),
    "ccpair_run": (_L, [_VP, _VP, _D, _VP, _VP, _L, _VP]),
}


class NativeCoreUnavailable(RuntimeError):
    """The compiled cores cannot be built or loaded (the message says why)."""


def _cache_dir() -> Path:
    env = os.environ.get("CRANE_COSIM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "crane-cosim"


def _build(stem: str, sources: tuple[str, ...], headers: tuple[str, ...]) -> Path:
    """Compile ``sources`` of ``native/`` into the cache as ``<stem>-<hash>.so`` (once per
    hash of the sources, ``headers`` and flags); return its path."""
    digest = hashlib.sha256(" ".join(_CFLAGS).encode())
    for name in (*sources, *headers):
        path = NATIVE_DIR / name
        if not path.is_file():
            raise NativeCoreUnavailable(f"C source {path} not found")
        digest.update(name.encode() + b"\0" + path.read_bytes())
    lib = _cache_dir() / f"{stem}-{digest.hexdigest()[:16]}.so"
    if lib.is_file():
        return lib
    gcc = shutil.which("gcc")
    if gcc is None:
        raise NativeCoreUnavailable("gcc not found on PATH")
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib.parent)
    os.close(fd)
    cmd = [gcc, *_CFLAGS, "-I", str(NATIVE_DIR), "-o", tmp]
    cmd += [str(NATIVE_DIR / s) for s in sources] + ["-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["?"])[0]
            raise NativeCoreUnavailable(f"gcc failed: {first}")
        os.replace(tmp, lib)  # atomic: concurrent first uses do not see a partial file
    finally:
        Path(tmp).unlink(missing_ok=True)
    return lib


#: Loaded libraries by stem, or the reason they could not be built or loaded.
_LIBS: dict[str, ctypes.CDLL | str] = {}


def load_library(
    stem: str,
    sources: tuple[str, ...],
    headers: tuple[str, ...],
    signatures: dict[str, tuple[Any, list[Any]]],
) -> ctypes.CDLL:
    """A library of ``native/`` sources, built on first use, its function signatures set.

    Parameters
    ----------
    stem : str
        Name of the library in the cache folder (``<stem>-<hash>.so``).
    sources, headers : tuple of str
        File names in ``native/`` compiled (sources) and hashed (both).
    signatures : dict
        ``name -> (restype, argtypes)`` of the functions used.

    Returns
    -------
    ctypes.CDLL

    Raises
    ------
    NativeCoreUnavailable
        If gcc or the sources are missing or the build fails (remembered: a second
        call raises the same without trying again).
    """
    lib = _LIBS.get(stem)
    if isinstance(lib, str):
        raise NativeCoreUnavailable(lib)
    if lib is not None:
        return lib
    try:
        lib = ctypes.CDLL(str(_build(stem, sources, headers)))
    except (NativeCoreUnavailable, OSError) as exc:
        _LIBS[stem] = str(exc)
        raise NativeCoreUnavailable(str(exc)) from exc
    for name, (res, args) in signatures.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    _LIBS[stem] = lib
    return lib


def library() -> ctypes.CDLL:
    """The compiled cores (built on first use).

    Returns
    -------
    ctypes.CDLL
        The shared library with the ``ccp_*`` (plant) and ``ccc_*`` (controller)
        functions of ``native/ccore_api.c``, their signatures set.

    Raises
    ------
    NativeCoreUnavailable
        If gcc or the sources are missing or the build fails.
    """
    return load_library("ccore", _SOURCES, _HEADERS, _SIGNATURES)


def native_available() -> bool:
    """True if the compiled cores can be used (builds them on first call)."""
    try:
        library()
    except NativeCoreUnavailable:
        return False
    return True


def _check_core(core: int) -> int:
    if core not in (PYTHON, NATIVE):
        raise ParameterError("core", core, "must be 0 (Python) or 1 (native C)")
    return int(core)


def _fallback(kind: str, load: Any = None) -> bool:
    """True if the native core can be used (``load()``, default :func:`library`, works);
    else log the one line of the fallback (once per process)."""
    try:
        (load or library)()
    except NativeCoreUnavailable as exc:
        if not getattr(_fallback, "said", False):
            _log.warning(
                "crane-cosim: native %s core unavailable (%s); using the Python core", kind, exc
            )
            _fallback.said = True  # type: ignore[attr-defined]
        return False
    return True


def _buffer(size: int) -> tuple[Any, int]:
    buf = ctypes.create_string_buffer(size)
    return buf, ctypes.addressof(buf)


class _CObject:
    """Pickling of an object whose state is a C buffer ``_buf`` (at ``_addr``)."""

    _TRANSIENT: tuple[str, ...] = ("_lib", "_buf", "_cstep")

    def _bind(self) -> None:  # the library's handles derived from the buffer
        raise NotImplementedError

    def __getstate__(self) -> dict[str, Any]:
        state = {k: v for k, v in self.__dict__.items() if k not in self._TRANSIENT}
        state["_buf"] = self._buf.raw  # type: ignore[attr-defined]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        raw = state.pop("_buf")
        self.__dict__.update(state)
        self._lib = library()
        self._buf, self._addr = _buffer(len(raw))
        ctypes.memmove(self._addr, raw, len(raw))  # coefficients and state came with it
        self._bind()


def _doubles(values: Any) -> Any:
    vals = [float(v) for v in values]
    return (ctypes.c_double * len(vals))(*vals)


# =========================================================================== plant
_STATE = struct.Struct("10d")
_OUTS = struct.Struct("12d")
_PLANT_PARAMS = (
    "K_x", "K_y", "T_x", "T_y", "K_z", "T_z", "D_x", "D_y", "L0", "L_min", "g", "m",
    "load_radius", "load_height", "x0", "y0", "z0",
)  # fmt: skip


class NativeCranePlant(_CObject, CranePlant):
    """:class:`~crane_components.plant.CranePlant` with its steps in compiled C.

    The same constructor, methods and results (bit-identical on this machine:
    the same coefficients, operations and libm). The parameter checks, the time
    bookkeeping, :meth:`set_state` validation and the step-size coefficients are
    the Python core's; the state lives in a C buffer.

    Parameters
    ----------
    params, linear, max_substep
        As :class:`~crane_components.plant.CranePlant`.

    Raises
    ------
    NativeCoreUnavailable
        If the library cannot be built or loaded.
    """

    def _open(self) -> None:  # from CranePlant.__init__, after its checks
        self._lib = library()
        self._buf, self._addr = _buffer(self._lib.ccp_size())
        p = self.params
        values = [getattr(p, n) for n in _PLANT_PARAMS] + [self.max_substep]
        self._lib.ccp_init(self._addr, _doubles(values), int(self.linear))
        self._bind()

    def _bind(self) -> None:
        st, out = ctypes.c_size_t(), ctypes.c_size_t()
        self._lib.ccp_offsets(ctypes.byref(st), ctypes.byref(out))
        self._off_state, self._off_out = st.value, out.value
        self._cstep = self._lib.ccp_step

    def _push_state(self) -> None:
        _STATE.pack_into(
            self._buf, self._off_state, self._x, self._vx, self._al, self._dal,
            self._y, self._vy, self._be, self._dbe, self._L, self._vz,
        )  # fmt: skip
        self._lib.ccp_refresh(self._addr)

    def _pull_state(self) -> None:
        (
            self._x, self._vx, self._al, self._dal,
            self._y, self._vy, self._be, self._dbe, self._L, self._vz,
        ) = _STATE.unpack_from(self._buf, self._off_state)  # fmt: skip

    def reset(
        self, *, alpha: float = 0.0, beta: float = 0.0, dalpha: float = 0.0, dbeta: float = 0.0
    ) -> None:
        """As :meth:`CranePlant.reset`."""
        super().reset(alpha=alpha, beta=beta, dalpha=dalpha, dbeta=dbeta)
        self._push_state()

    def get_state(self) -> np.ndarray:
        """As :meth:`CranePlant.get_state`."""
        self._pull_state()
        return super().get_state()

    def set_state(self, s: np.ndarray) -> None:
        """As :meth:`CranePlant.set_state` (validated by it)."""
        super().set_state(s)
        self._push_state()

    def output_values(self) -> tuple[float, ...]:
        """As :meth:`CranePlant.output_values` (computed in C after each change)."""
        return _OUTS.unpack_from(self._buf, self._off_out)

    def _set_coefficients(self, h: float) -> None:
        super()._set_coefficients(h)  # the Python core's numbers, cached per h
        if self.linear:
            cx, cy = self._coef
            self._lib.ccp_set_linear(self._addr, h, _doubles(cx), _doubles(cy))
        else:
            n, s, ex, ey = self._coef
            self._lib.ccp_set_nonlinear(self._addr, h, n, s, _doubles(ex), _doubles(ey))

    def step(self, h: float, u_x: float, u_y: float, u_z: float) -> None:
        """As :meth:`CranePlant.step`."""
        if h != self._h_coef:
            if not (h > 0.0 and h < math.inf):  # also rejects NaN
                raise ParameterError("h", h, "must be finite and > 0")
            self._set_coefficients(h)
        rc = self._cstep(self._addr, h, u_x, u_y, u_z)
        if rc:
            name, value = (("u_x", u_x), ("u_y", u_y), ("u_z", u_z), ("h", h))[rc - 1]
            if rc == 4:
                raise ParameterError(name, value, "step size without coefficients")
            raise InputError(name, value, "must be finite")
        self._advance_clock(h, 1)

    def _advance_clock(self, h: float, n: int) -> None:  # the time bookkeeping of n steps
        if h != self._h_last:
            self._t_base += self._n * self._h_last
            self._n = 0
            self._h_last = h
        self._n += n


# =========================================================================== controller
_INPUT = struct.Struct("12d")
_INPUT_NAMES = ("target[0]", "target[1]", "target[2]", "x_t", "y_t", "vx_t", "vy_t", "alpha",
                "beta", "dalpha", "dbeta", "z_load")  # fmt: skip
_OUT8 = struct.Struct("8d")
_U3 = struct.Struct("3d")
_CTRL_PARAMS = ("K_x", "K_y", "T_x", "T_y", "K_z", "T_z", "D_x", "D_y", "L0", "g", "m")
#: The ControllerConfig fields the C controller implements (all others must be default).
_PAPER_FIELDS = ("mode", "weights", "v_max_x", "v_max_y", "v_max_z", "a_max_x", "a_max_y",
                 "a_max_z", "u_max", "notch")  # fmt: skip


def _unsupported(config: ControllerConfig) -> list[str]:
    """Names of the configuration options the C controller does not implement."""
    paper = ControllerConfig(**{f: getattr(config, f) for f in _PAPER_FIELDS})
    bad = [f.name for f in fields(config) if getattr(config, f.name) != getattr(paper, f.name)]
    if config.a_max_x != config.a_max_y:
        bad.append("a_max_x != a_max_y")
    return bad


class NativeAntiSwayController(_CObject, AntiSwayController):
    """:class:`~crane_components.controller.AntiSwayController` ticking in compiled C.

    The Python controller designs (its checks, LQR gains, notch and reference-model
    coefficients); the C core ticks. :meth:`profile` and :meth:`swing_reference`
    (the Python core's internals) are not provided.

    Parameters
    ----------
    params, config, h
        As :class:`~crane_components.controller.AntiSwayController`. The
        configuration must be the paper's (see the module docstring).

    Attributes
    ----------
    F_x, F_y, omega_n, z_gain, h, params, config
        As the Python controller's (its design is used).

    Raises
    ------
    ParameterError
        For invalid parameters (the Python core's checks), or options the C core
        does not implement (names ``"config"``).
    NativeCoreUnavailable
        If the library cannot be built or loaded.
    """

    _TRANSIENT = ("_lib", "_buf", "_in", "_cstep", "_pair_in")

    def _open(self) -> None:  # from AntiSwayController.__init__, after the design
        cfg = self.config
        bad = _unsupported(cfg)
        if bad:
            raise ParameterError(
                "config", ", ".join(bad), "not implemented by the native controller (paper only)"
            )
        w = cfg.weights
        values = [getattr(self.params, n) for n in _CTRL_PARAMS]
        values += [*w.Q, w.R, cfg.v_max_x, cfg.v_max_y, cfg.v_max_z, cfg.a_max_x, cfg.a_max_z]
        values += [cfg.u_max, self.h]
        self._lib = library()
        self._buf, self._addr = _buffer(self._lib.ccc_size())
        why = ctypes.create_string_buffer(512)
        mode = 1 if cfg.mode == "2dof" else 0
        rc = self._lib.ccc_init(self._addr, _doubles(values), mode, int(cfg.notch), why, 512)
        if rc != 0:
            text = why.value.decode(errors="replace")
            name, _, reason = text.partition(" = ")
            raise ParameterError(name or "config", reason or text, "(native controller)")
        for which, ax in enumerate((self._x, self._y)):
            n = ax.notch
            design = (ax.f1, ax.f2, ax.f3, ax.f4, n._b0, n._b1, n._b2, n._a1, n._a2)
            design += (ax.a01, ax.b0, ax.a11, ax.b1, ax.a21, ax.a22, ax.a23, ax.b2)
            design += (ax.a31, ax.a32, ax.a33, ax.b3)
            self._lib.ccc_set_axis(self._addr, which, _doubles(design))
        self._lib.ccc_set_hoist(self._addr, self.z_gain, self._kz_inv, self._umax)
        self._bind()

    def _bind(self) -> None:
        self._off_out = self._lib.ccc_out_offset()
        self._in = ctypes.create_string_buffer(_INPUT.size)
        self._in_addr = ctypes.addressof(self._in)
        self._cstep = self._lib.ccc_step
        self._pair_in = (ctypes.c_double * 12)()  # run_pair's input buffer

    def reset(self) -> None:
        """As :meth:`AntiSwayController.reset`."""
        self._lib.ccc_reset(self._addr)
        self._ticks = 0

    def step(self, target: object, meas: object) -> tuple[float, float, float]:
        """As :meth:`AntiSwayController.step`: ``(u_x, u_y, u_z)`` [V]."""
        try:
            tx, ty, tz = target  # type: ignore[misc]
            _INPUT.pack_into(
                self._in, 0, tx, ty, tz,
                meas.x_t, meas.y_t, meas.vx_t, meas.vy_t,  # type: ignore[attr-defined]
                meas.alpha, meas.beta, meas.dalpha, meas.dbeta,  # type: ignore[attr-defined]
                meas.z_load,  # type: ignore[attr-defined]
            )  # fmt: skip
        except (TypeError, ValueError, AttributeError, struct.error) as exc:
            raise InputError("target/meas", (target, meas), "must be numeric") from exc
        bad = self._cstep(self._addr, self._in_addr)
        if bad:
            value = _INPUT.unpack_from(self._in)[bad - 1]
            raise InputError(_INPUT_NAMES[bad - 1], value, "must be finite")
        self._ticks += 1
        return _U3.unpack_from(self._buf, self._off_out)  # type: ignore[return-value]

    @property
    def reference(self) -> tuple[float, float, float, float, float]:
        """``(x_r, y_r, z_r, vx_r, vy_r)`` [m, m/s], as the Python controller's."""
        return _OUT8.unpack_from(self._buf, self._off_out)[3:]

    @property
    def profile_done(self) -> bool:
        """True once all three trapezoidal references rest at their targets."""
        return bool(self._lib.ccc_profile_done(self._addr))

    @property
    def profile(self) -> tuple[float, float, float, float, float, float]:
        """Not provided by the native core: raises AttributeError."""
        raise AttributeError("profile: the native controller keeps its profiles in C")

    @property
    def swing_reference(self) -> tuple[float, float, float, float]:
        """Not provided by the native core: raises AttributeError."""
        raise AttributeError("swing_reference: the native controller keeps it in C")

    def get_state(self) -> np.ndarray:
        """The whole C state as bytes in a float64 array (restore with :meth:`set_state`)."""
        return np.frombuffer(self._buf.raw + struct.pack("d", self._ticks), dtype=np.float64)

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state returned by :meth:`get_state` (same configuration)."""
        raw = np.asarray(state, dtype=np.float64).tobytes()
        if len(raw) != len(self._buf.raw) + 8:
            raise InputError("state", state, f"must be {len(self._buf.raw) // 8 + 1} floats")
        ctypes.memmove(self._addr, raw, len(raw) - 8)
        self._ticks = int(struct.unpack("d", raw[-8:])[0])


# =========================================================================== selection
def _select(core: int, kind: str, native: type, python: type, *args: Any) -> Any:
    if _check_core(core) == NATIVE and _fallback(kind):
        return native(*args)
    return python(*args)


def make_plant(
    params: CraneParameters = DEFAULT_PARAMETERS,
    linear: bool = True,
    max_substep: float = 1e-3,
    core: int = PYTHON,
) -> CranePlant:
    """The plant core selected by ``core`` (0 Python, the reference; 1 native C).

    Parameters
    ----------
    params, linear, max_substep
        As :class:`~crane_components.plant.CranePlant`.
    core : int, optional
        :data:`PYTHON` (default) or :data:`NATIVE`; without a working gcc the
        native choice falls back to the Python core (one warning line).

    Returns
    -------
    CranePlant
        A :class:`CranePlant` or :class:`NativeCranePlant`.
    """
    return _select(core, "plant", NativeCranePlant, CranePlant, params, linear, max_substep)


def make_controller(
    params: CraneParameters = DEFAULT_PARAMETERS,
    config: ControllerConfig | None = None,
    h: float = 1e-3,
    core: int = PYTHON,
) -> AntiSwayController | NativeAntiSwayController:
    """The controller core selected by ``core``, as :func:`make_plant` does for the plant.

    ``params``, ``config``, ``h`` as :class:`~crane_components.controller.AntiSwayController`;
    returns it or a :class:`NativeAntiSwayController`.
    """
    return _select(
        core, "controller", NativeAntiSwayController, AntiSwayController, params, config, h
    )
