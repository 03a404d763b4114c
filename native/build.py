"""Build the native (C, Python-free) FMUs, and the qfmu cross-check FMU.

:func:`build_native` builds one native FMU of ``native/generate.py``'s ``MODELS``
(``CranePlantNative``, ``AntiSwayControllerNative``): the generator writes the
variable table ``fmu_variables.h`` and ``modelDescription.xml`` from the Python
FMU's ``VARIABLES``; gcc compiles the shared FMI 2.0 layer ``native/fmi2_layer.c``
with the model's part (``plant_fmu.c`` + ``crane_model.c``, or ``controller_fmu.c``
+ ``controller_core.c`` + ``controller_ext.c`` + ``crane_model.c``) against FMPy's FMI 2.0
headers; the archive (``binaries/linux64/<id>.so``, the sources under ``sources/``,
``documentation/``) is packed reproducibly: the GUID is a hash of the sources, the
generator, the declarations and the compiler flags, zip entries are sorted and
stamped 1980-01-01. :func:`build_native_plant` and :func:`build_native_controller`
are the two calls.

:func:`build_qfmu_plant` hands the exact zero-order hold of both axes of eq. (12)
to qfmu (an optional tool with old pinned dependencies, run in its own
interpreter: see ``docs/native.md``).

Usage: ``python -m native.build [OUT_DIR]`` (default ``fmus/build``), from the
repository root.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import numpy as np
import scipy.linalg
from crane_cosim.crane_components.errors import ParameterError
from crane_cosim.crane_components.model import axis_state_space
from crane_cosim.crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from crane_cosim.fmus.build import DEFAULT_OUT, doc_page, markdown_to_html, write_archive

from native import generate as _GEN

__all__ = [
    "CONTROLLER_IDENTIFIER",
    "CONTROLLER_SOURCES",
    "C_SOURCES",
    "MODEL_IDENTIFIER",
    "NATIVE_DIR",
    "QFMU_IDENTIFIER",
    "QFMU_STEP",
    "build_native",
    "build_native_controller",
    "build_native_plant",
    "build_qfmu_plant",
    "fmi_include_dir",
    "qfmu_matrices",
    "qfmu_python",
]

NATIVE_DIR = Path(__file__).resolve().parent
#: The interpreter environment ``native/install_qfmu.sh`` makes in the repository root.
QFMU_VENV = NATIVE_DIR.parent / ".venv-qfmu"
_FORMAT = "crane-cosim-native-fmu-2"  # bump when the layout produced here changes
_CFLAGS = (
    "-std=c99",
    "-O2",
    "-fPIC",
    "-ffp-contract=off",  # no fused multiply-add: keep the Python plant's rounding
    "-fno-fast-math",
    "-fvisibility=hidden",  # only the fmi2* functions are exported
    "-Wall",
    "-Wextra",
    "-Werror",
)
_REQUIREMENTS = (  # of the machine that runs a native FMU (its documentation page)
    "Linux x86-64 with the C library and libm (the binary links nothing else)",
    "other platforms: compile `sources/` against the FMI 2.0 headers",
)
QFMU_IDENTIFIER = "CranePlantQfmu"
#: The communication step the qfmu FMU is built for [s] (its Euler step must equal it).
QFMU_STEP = 1e-3


MODEL_IDENTIFIER: str = _GEN.PLANT.identifier
CONTROLLER_IDENTIFIER: str = _GEN.CONTROLLER.identifier
#: C files compiled into each shared library (and shipped under ``sources/``).
C_SOURCES: tuple[str, ...] = _GEN.PLANT.c_sources
CONTROLLER_SOURCES: tuple[str, ...] = _GEN.CONTROLLER.c_sources


def fmi_include_dir() -> Path:
    """Folder with the FMI 2.0 headers (``fmi2Functions.h``) that FMPy ships.

    Returns
    -------
    Path
        ``<fmpy>/c-code``.
    """
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise FileNotFoundError(f"fmi2Functions.h not found in {d}")
    return d


def _doc_page(model: _GEN.NativeModel) -> str:
    """The FMU's documentation page: ``native/<doc>`` plus its variable table."""

    class _Declared:  # doc_page reads .VARIABLES: list this FMU's own
        VARIABLES = model.variables

    return doc_page(NATIVE_DIR / model.doc, _Declared, _REQUIREMENTS)


def build_native(identifier: str, out_dir: Path) -> Path:
    """Generate, compile (gcc) and pack the native FMU ``identifier``.

    Parameters
    ----------
    identifier : str
        A model of ``native/generate.py`` ``MODELS`` (``"CranePlantNative"``,
        ``"AntiSwayControllerNative"``).
    out_dir : Path
        Destination folder (created if needed).

    Returns
    -------
    Path
        ``out_dir / f"{identifier}.fmu"``.

    Raises
    ------
    KeyError
        If ``identifier`` is not a native model.
    FileNotFoundError
        If gcc or FMPy's FMI headers are missing.
    subprocess.CalledProcessError
        If the compilation fails (gcc's messages are in the exception's ``stderr``).
    """
    model = _GEN.MODELS[identifier]
    gcc = shutil.which("gcc")
    if gcc is None:
        raise FileNotFoundError("gcc not found on PATH")
    include = fmi_include_dir()
    sources = {n: (NATIVE_DIR / n).read_bytes() for n in (*model.c_sources, *model.all_headers)}
    digest = hashlib.sha256(f"{_FORMAT}\0{identifier}\0".encode())
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name] + b"\0")
    digest.update((NATIVE_DIR / "generate.py").read_bytes())
    digest.update(repr(model.variables).encode())
    digest.update(" ".join(_CFLAGS).encode())
    uid = uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/{identifier}/{digest.hexdigest()}")
    guid = "{" + str(uid) + "}"
    header = _GEN.c_header(model, guid).encode()
    xml = _GEN.model_description(
        model,
        guid,
        source_files=model.c_sources,
        generation_tool="crane-cosim native.build (native/generate.py, gcc)",
    )
    lib = f"{identifier}.so"
    with tempfile.TemporaryDirectory(prefix="crane_native_") as tmp:
        t = Path(tmp)
        for name, data in sources.items():
            (t / name).write_bytes(data)
        (t / _GEN.HEADER).write_bytes(header)
        cmd = [gcc, *_CFLAGS, "-shared", "-I", str(include), "-I", ".", "-o", lib]
        subprocess.run(
            [*cmd, *model.c_sources, "-lm"], cwd=t, check=True, capture_output=True, text=True
        )
        binary = (t / lib).read_bytes()
    page = _doc_page(model)
    files = {
        "modelDescription.xml": xml,
        f"binaries/linux64/{lib}": binary,
        "documentation/index.html": markdown_to_html(page, identifier).encode(),
        f"documentation/{identifier}.md": page.encode(),
        f"sources/{_GEN.HEADER}": header,
        **{f"sources/{n}": d for n, d in sources.items()},
    }
    return write_archive(files, Path(out_dir), identifier)


def build_native_plant(out_dir: Path) -> Path:
    """Build ``out_dir / "CranePlantNative.fmu"`` (:func:`build_native`) and return it."""
    return build_native(MODEL_IDENTIFIER, out_dir)


def build_native_controller(out_dir: Path) -> Path:
    """Build ``out_dir / "AntiSwayControllerNative.fmu"`` (:func:`build_native`) and return it.

    The Python-free twin of ``AntiSwayController.fmu``: same variables (generated
    from ``AntiSwayController.VARIABLES``), same algorithm in C, LQR gains computed
    in ``fmi2ExitInitializationMode`` (``docs/native.md``).
    """
    return build_native(CONTROLLER_IDENTIFIER, out_dir)


# ---- qfmu ---------------------------------------------------------------------------
def qfmu_python() -> str | None:
    """The interpreter that has qfmu, or None.

    Looked up in this order: ``$CRANE_QFMU_PYTHON``; ``<repo>/.venv-qfmu/bin/python``
    (made by ``native/install_qfmu.sh``); the running interpreter if it can import
    qfmu (e.g. installed with ``--no-deps``).

    Returns
    -------
    str or None
        Path of the interpreter.
    """
    candidates = [os.environ.get("CRANE_QFMU_PYTHON", ""), str(QFMU_VENV / "bin" / "python")]
    for c in candidates:
        if c and Path(c).is_file():
            return c
    if importlib.util.find_spec("qfmu") is not None:
        return sys.executable
    return None


def qfmu_matrices(
    params: CraneParameters = DEFAULT_PARAMETERS, h: float = QFMU_STEP
) -> dict[str, list]:
    """The matrices handed to qfmu: ``A' = (Ad - I)/h``, ``B' = Bd/h`` of both axes.

    qfmu's co-simulation step is one explicit Euler step ``x += h (A' x + B' u)``, which
    with these matrices is exactly the zero-order hold ``x += (Ad - I) x + Bd u``.

    Parameters
    ----------
    params : CraneParameters, optional
        The parameter set.
    h : float, optional
        Communication step the FMU will be run with [s].

    Returns
    -------
    dict
        ``A`` (8 x 8), ``B`` (8 x 2), ``C`` = I (8 x 8), ``D`` = 0 (8 x 2), ``x0`` (8) and
        ``dt`` = h. States and outputs ``[x_t, vx_t, alpha, dalpha, y_t, vy_t, beta,
        dbeta]``, inputs ``[u_x, u_y]`` [V].
    """
    if not (h > 0.0 and np.isfinite(h)):
        raise ParameterError("h", h, "must be finite and > 0")
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    for k, axis in enumerate("xy"):
        Ac, Bc = axis_state_space(params, axis)
        M = np.zeros((5, 5))
        M[:4, :4] = Ac
        M[:4, 4] = Bc[:, 0]
        E = scipy.linalg.expm(M * h)  # exact ZOH, as crane_cosim.crane_components.plant does
        sl = slice(4 * k, 4 * k + 4)
        A[sl, sl] = (E[:4, :4] - np.eye(4)) / h
        B[sl, k] = E[:4, 4] / h
    x0 = [params.x0, 0.0, 0.0, 0.0, params.y0, 0.0, 0.0, 0.0]
    return {
        "A": A.tolist(),
        "B": B.tolist(),
        "C": np.eye(8).tolist(),
        "D": np.zeros((8, 2)).tolist(),
        "x0": x0,
        "dt": h,
    }


def build_qfmu_plant(
    out_dir: Path, params: CraneParameters = DEFAULT_PARAMETERS, h: float = QFMU_STEP
) -> Path:
    """Build ``CranePlantQfmu.fmu``: the linear X and Y axes generated by qfmu.

    Parameters
    ----------
    out_dir : Path
        Destination folder (created if needed).
    params : CraneParameters, optional
        The parameter set (baked into the matrices).
    h : float, optional
        The communication step it is exact for [s] (default 1 ms).

    Returns
    -------
    Path
        ``out_dir / "CranePlantQfmu.fmu"``.

    Raises
    ------
    FileNotFoundError
        If no interpreter with qfmu is found (see :func:`qfmu_python`).
    subprocess.CalledProcessError
        If qfmu fails.
    """
    py = qfmu_python()
    if py is None:
        raise FileNotFoundError("qfmu not found: run native/install_qfmu.sh (docs/native.md)")
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{QFMU_IDENTIFIER}.fmu"
    subprocess.run(
        [py, str(NATIVE_DIR / "qfmu_plant.py"), str(target)],
        input=json.dumps(qfmu_matrices(params, h)),
        check=True,
        capture_output=True,
        text=True,
        cwd=out,
    )
    return target


if __name__ == "__main__":  # python -m native.build [OUT_DIR]
    _out = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT
    print(build_native_plant(_out))
    print(build_native_controller(_out))
    if qfmu_python() is not None:
        print(build_qfmu_plant(_out))
