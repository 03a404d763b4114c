"""Build the native (C, Python-free) plant FMU, and the qfmu cross-check FMU.

:func:`build_native_plant` generates the variable table ``cp_variables.h`` and
``modelDescription.xml`` from ``fmus.crane_plant.CranePlant.VARIABLES`` (by
``native/generate.py``), compiles ``native/crane_model.c`` and
``native/fmi2_crane_plant.c`` with gcc against FMPy's FMI 2.0 headers, and packs
``CranePlantNative.fmu`` (``binaries/linux64/CranePlantNative.so``, the sources
under ``sources/``, ``documentation/``) reproducibly: the GUID is a hash of the
sources and the declarations, zip entries are sorted and stamped 1980-01-01.

:func:`build_qfmu_plant` hands the exact zero-order hold of both axes of eq. (12)
to qfmu (an optional tool with old pinned dependencies, run in its own
interpreter: see ``docs/native.md``).

Usage: ``python -m fmus.native [OUT_DIR]`` (default ``fmus/build``).

:func:`build_native_controller` does the same for ``AntiSwayControllerNative.fmu``:
the variable table ``ac_variables.h`` and ``modelDescription.xml`` from
``fmus.anti_sway_controller.AntiSwayController.VARIABLES`` (by
``native/controller_generate.py``), compiled from ``native/controller_core.c``,
``native/controller_fmi2.c`` and the plant's ``native/crane_model.c`` (its ``cm_expm``).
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
import zipfile
from pathlib import Path
from types import ModuleType

import numpy as np
import scipy.linalg

from crane_components.errors import ParameterError
from crane_components.model import axis_state_space
from crane_components.params import DEFAULT_PARAMETERS, CraneParameters
from fmus.build import DEFAULT_OUT, markdown_to_html, variable_table
from fmus.crane_plant import CranePlant

__all__ = [
    "CONTROLLER_IDENTIFIER",
    "CONTROLLER_SOURCES",
    "C_SOURCES",
    "MODEL_IDENTIFIER",
    "NATIVE_DIR",
    "QFMU_IDENTIFIER",
    "QFMU_STEP",
    "build_native_controller",
    "build_native_plant",
    "build_qfmu_plant",
    "fmi_include_dir",
    "qfmu_matrices",
    "qfmu_python",
]

ROOT = Path(__file__).resolve().parents[1]
NATIVE_DIR = ROOT / "native"
MODEL_IDENTIFIER = "CranePlantNative"
#: C files compiled into the shared library (and shipped under ``sources/``).
C_SOURCES: tuple[str, ...] = ("crane_model.c", "fmi2_crane_plant.c")
_HEADERS = ("crane_model.h",)
_FORMAT = "crane-cosim-native-fmu-1"  # bump when the layout produced here changes
_EPOCH = (1980, 1, 1, 0, 0, 0)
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
CONTROLLER_IDENTIFIER = "AntiSwayControllerNative"
#: C files of the native controller (crane_model.c for its matrix exponential).
CONTROLLER_SOURCES: tuple[str, ...] = ("controller_core.c", "controller_fmi2.c", "crane_model.c")
_CONTROLLER_HEADERS = ("controller_core.h", "crane_model.h")
QFMU_IDENTIFIER = "CranePlantQfmu"
#: The communication step the qfmu FMU is built for [s] (its Euler step must equal it).
QFMU_STEP = 1e-3


def _generator(file: str = "generate.py") -> ModuleType:
    name = "crane_native_" + file.removesuffix(".py")
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, NATIVE_DIR / file)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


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


def _zip(target: Path, files: dict[str, bytes]) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.parent / f".{target.name}.partial"
    with zipfile.ZipFile(partial, "w") as zf:
        for arc in sorted(files, key=lambda a: (a != "modelDescription.xml", a)):
            info = zipfile.ZipInfo(arc, date_time=_EPOCH)
            info.create_system = 3
            info.compress_type = zipfile.ZIP_DEFLATED
            mode = 0o755 if arc.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, files[arc], compresslevel=9)
    os.replace(partial, target)
    return target


def _compile_and_pack(
    out_dir: Path,
    *,
    identifier: str,
    slave: type,
    xml: bytes | str,
    header_name: str,
    header: bytes,
    sources: dict[str, bytes],
    c_sources: tuple[str, ...],
    doc_md: str,
    tmp_prefix: str,
) -> Path:
    """Compile a generated native FMU with gcc and pack it (shared by both native builds).

    Parameters
    ----------
    out_dir : Path
        Destination folder.
    identifier : str
        Model identifier (library and archive name).
    slave : type
        The Python adapter whose variables the documentation table lists.
    xml : bytes or str
        The generated ``modelDescription.xml``.
    header_name, header : str, bytes
        The generated variable header and its file name.
    sources : dict
        ``{file name: bytes}`` of the C sources and headers to compile and ship.
    c_sources : tuple of str
        The translation units passed to gcc.
    doc_md : str
        The FMU's documentation page (Markdown).
    tmp_prefix : str
        Prefix of the temporary build folder.

    Returns
    -------
    Path
        ``out_dir / f"{identifier}.fmu"``.
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        raise FileNotFoundError("gcc not found on PATH")
    include = fmi_include_dir()
    lib = f"{identifier}.so"
    with tempfile.TemporaryDirectory(prefix=tmp_prefix) as tmp:
        t = Path(tmp)
        for name, data in sources.items():
            (t / name).write_bytes(data)
        (t / header_name).write_bytes(header)
        subprocess.run(
            [gcc, *_CFLAGS, "-shared", "-I", str(include), "-I", ".", "-o", lib, *c_sources, "-lm"],
            cwd=t,
            check=True,
            capture_output=True,
            text=True,
        )
        binary = (t / lib).read_bytes()
    page = (
        doc_md.rstrip()
        + "\n\n## Variables\n\n"
        + variable_table(slave)
        + "\n## Requirements of the machine that runs it\n\n"
        "- Linux x86-64 with the C library and libm (the binary links nothing else)\n"
        "- other platforms: compile `sources/` against the FMI 2.0 headers\n"
    )
    files = {
        "modelDescription.xml": xml,
        f"binaries/linux64/{lib}": binary,
        "documentation/index.html": markdown_to_html(page, identifier).encode(),
        f"documentation/{identifier}.md": page.encode(),
        f"sources/{header_name}": header,
        **{f"sources/{n}": d for n, d in sources.items()},
    }
    return _zip(Path(out_dir) / f"{identifier}.fmu", files)


def build_native_plant(out_dir: Path) -> Path:
    """Generate, compile (gcc) and pack ``CranePlantNative.fmu``.

    Parameters
    ----------
    out_dir : Path
        Destination folder (created if needed).

    Returns
    -------
    Path
        ``out_dir / "CranePlantNative.fmu"``.

    Raises
    ------
    FileNotFoundError
        If gcc or FMPy's FMI headers are missing.
    subprocess.CalledProcessError
        If the compilation fails (gcc's messages are in the exception's ``stderr``).
    """
    gen = _generator()
    sources = {n: (NATIVE_DIR / n).read_bytes() for n in (*C_SOURCES, *_HEADERS)}
    doc_md = (NATIVE_DIR / f"{MODEL_IDENTIFIER}.md").read_text(encoding="utf-8")
    digest = hashlib.sha256(f"{_FORMAT}\0".encode())
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name] + b"\0")
    digest.update((NATIVE_DIR / "generate.py").read_bytes())
    digest.update(repr(gen.VARIABLES).encode())
    digest.update(" ".join(_CFLAGS).encode())
    h = digest.hexdigest()
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/{MODEL_IDENTIFIER}/{h}")) + "}"
    header = gen.c_header(gen.VARIABLES, guid).encode()
    xml = gen.model_description(
        gen.VARIABLES,
        guid,
        description=CranePlant.DESCRIPTION + " - native C implementation",
        step_size=CranePlant.STEP_SIZE,
        stop_time=CranePlant.STOP_TIME,
        source_files=C_SOURCES,
        generation_tool="crane-cosim fmus.native (native/generate.py, gcc)",
    )
    return _compile_and_pack(
        out_dir,
        identifier=MODEL_IDENTIFIER,
        slave=CranePlant,
        xml=xml,
        header_name="cp_variables.h",
        header=header,
        sources=sources,
        c_sources=C_SOURCES,
        doc_md=doc_md,
        tmp_prefix="crane_native_",
    )


def build_native_controller(out_dir: Path) -> Path:
    """Generate, compile (gcc) and pack ``AntiSwayControllerNative.fmu``.

    The Python-free twin of ``AntiSwayController.fmu``: same variables (generated
    from ``AntiSwayController.VARIABLES``), same algorithm in C, LQR gains computed
    in ``fmi2ExitInitializationMode`` (``docs/native.md``). Reproducible like
    :func:`build_native_plant`.

    Parameters
    ----------
    out_dir : Path
        Destination folder (created if needed).

    Returns
    -------
    Path
        ``out_dir / "AntiSwayControllerNative.fmu"``.

    Raises
    ------
    FileNotFoundError
        If gcc or FMPy's FMI headers are missing.
    subprocess.CalledProcessError
        If the compilation fails (gcc's messages are in the exception's ``stderr``).
    """
    from fmus.anti_sway_controller import AntiSwayController

    gen = _generator("controller_generate.py")
    names = (*CONTROLLER_SOURCES, *_CONTROLLER_HEADERS)
    sources = {n: (NATIVE_DIR / n).read_bytes() for n in names}
    doc_md = (NATIVE_DIR / "controller_doc.md").read_text(encoding="utf-8")
    digest = hashlib.sha256(f"{_FORMAT}\0{CONTROLLER_IDENTIFIER}\0".encode())
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name] + b"\0")
    digest.update((NATIVE_DIR / "controller_generate.py").read_bytes())
    digest.update(repr(gen.VARIABLES).encode())
    digest.update(" ".join(_CFLAGS).encode())
    h = digest.hexdigest()
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"crane-cosim/{CONTROLLER_IDENTIFIER}/{h}"))
    guid += "}"
    header = gen.c_header(gen.VARIABLES, guid).encode()
    xml = gen.model_description(
        gen.VARIABLES,
        guid,
        description=AntiSwayController.DESCRIPTION + " - native C implementation",
        step_size=AntiSwayController.STEP_SIZE,
        stop_time=AntiSwayController.STOP_TIME,
        source_files=CONTROLLER_SOURCES,
        generation_tool="crane-cosim fmus.native (native/controller_generate.py, gcc)",
    )
    return _compile_and_pack(
        out_dir,
        identifier=CONTROLLER_IDENTIFIER,
        slave=AntiSwayController,
        xml=xml,
        header_name="ac_variables.h",
        header=header,
        sources=sources,
        c_sources=CONTROLLER_SOURCES,
        doc_md=doc_md,
        tmp_prefix="crane_native_ctl_",
    )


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
    candidates = [os.environ.get("CRANE_QFMU_PYTHON", ""), str(ROOT / ".venv-qfmu/bin/python")]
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
        E = scipy.linalg.expm(M * h)  # exact ZOH, as crane_components.plant does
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


if __name__ == "__main__":  # python -m fmus.native [OUT_DIR]
    _out = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT
    print(build_native_plant(_out))
    print(build_native_controller(_out))
    if qfmu_python() is not None:
        print(build_qfmu_plant(_out))
