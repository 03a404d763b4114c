"""Check an FMU against a block contract (``fmus/contracts/<Block>.json``).

A contract lists per variable: required or optional, causality, variability,
type, unit (base-unit exponents, factor, offset), start, range and meaning
(written by ``python -m crane_cosim.fmus.contracts`` from the adapters' declarations).
:func:`check_model_description` compares an FMU's model description with it and
returns every deviation, each ``refused`` (the FMU cannot replace the block) or
``reported`` (it can, and the line says what is left out):

* a required variable missing, or with another causality: refused;
* an optional variable missing, or with another causality (e.g. ``local``
  instead of ``output``): reported, the variable is treated as missing;
* another type (Real, Integer, Boolean; FMI 3.0 Float64 = Real, Int32 =
  Integer): refused, present or optional;
* a unit of other base units, factor or offset: refused (the master does not
  convert); the same meaning under another spelling (``m.s-1`` for ``m/s``) is
  accepted silently; no unit declared where the contract has one: reported;
* continuous against discrete (inputs, outputs) or tunable against fixed
  (parameters): reported; another parameter start value: reported; a declared
  ``min``/``max`` narrower than the contract's range: reported; an input the
  contract does not know: reported (it stays at its start value).

The check reads FMPy's model description only (nothing is instantiated), so
it is the same for FMI 2.0 and FMI 3.0 FMUs. ``crane-cosim validate FMU
--against BLOCK`` prints it; ``--swap`` runs :func:`check_swaps`.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError, ValidationError
from .system import SystemSpec
from .units import UnitMeaning, describe, unit_difference, unit_table

__all__ = [
    "Deviation",
    "block_of",
    "check_fmu",
    "check_model_description",
    "check_swaps",
    "load_contract",
    "validate_against",
]

#: FMI 3.0 type names -> the FMI 2.0 names the contracts use (same values).
_TYPE_ALIASES = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer"}
_SIGNALS = {"input", "output"}


@dataclass(frozen=True)
class Deviation:
    """One difference between an FMU and a contract.

    Parameters
    ----------
    level : {"refused", "reported"}
        ``refused``: the FMU cannot replace the block; ``reported``: it can.
    variable : str
        Contract (or FMU) variable name; ``""`` for the FMU as a whole.
    text : str
        What differs, in one line.
    """

    level: str
    variable: str
    text: str

    @property
    def refused(self) -> bool:
        """True when this deviation makes the FMU unfit for the block."""
        return self.level == "refused"

    def line(self, where: str) -> str:
        """``"<where>: refused: variable 'x': ..."``."""
        what = f"variable {self.variable!r}: " if self.variable else ""
        return f"{where}: {self.level}: {what}{self.text}"


def load_contract(block: str | Path, directory: Path | None = None) -> dict[str, Any]:
    """Read a contract: a block name (``"CranePlant"``) or a path to its JSON file.

    Parameters
    ----------
    block : str or Path
        A ``.json`` file, or the name of a block whose contract is
        ``directory / f"{block}.json"``.
    directory : Path, optional
        The application's folder of block contracts (the master ships none).

    Raises
    ------
    ConfigError
        No such block or file, or the file is not a contract.
    """
    path = Path(block)
    if path.suffix.lower() != ".json":
        if directory is None:
            raise ConfigError(f"--against {block}: not a contract file (*.json)")
        path = Path(directory) / f"{block}.json"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in Path(directory).glob("*.json")))
            raise ConfigError(f"--against {block}: no such block (known: {known})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the contract: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("variables"), list):
        raise ConfigError(f"{path}: not a block contract (no 'variables' list)")
    return data


def block_of(model_name: str, directory: Path | None) -> str | None:
    """The block of ``directory`` whose contract an FMU of this ``modelName`` implements.

    ``CranePlantNative`` implements ``CranePlant``, and so on; None: no such
    block (or no ``directory``).
    """
    if directory is None:
        return None
    for name in (model_name, model_name.removesuffix("Native")):
        if name and (Path(directory) / f"{name}.json").is_file():
            return name
    return None


def _type(v: Any) -> str:
    t = str(getattr(v, "type", "") or "")
    return _TYPE_ALIASES.get(t, t)


def _fmu_unit(v: Any) -> str | None:
    u = getattr(v, "unit", None)
    if not u and getattr(v, "declaredType", None) is not None:
        u = getattr(v.declaredType, "unit", None)
    return u or None


def _float(x: Any) -> float | None:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _start_differs(want: Any, got: Any, typ: str) -> bool:
    if want is None or got is None:
        return False
    if typ == "Boolean":
        return str(got).strip().lower() not in (("true", "1") if want else ("false", "0"))
    a, b = _float(want), _float(got)
    return a is None or b is None or a != b


def _check_one(c: Mapping[str, Any], v: Any, units: Mapping[str, UnitMeaning | None]) -> list:
    name, out = c["name"], []
    req = bool(c.get("required"))
    missing = c.get("if_missing", "")
    got_c = getattr(v, "causality", None) or "local"
    if got_c != c["causality"]:
        if req:
            return [
                Deviation(
                    "refused",
                    name,
                    f"causality {got_c!r}, the contract needs {c['causality']!r} (required)",
                )
            ]
        return [
            Deviation(
                "reported",
                name,
                f"causality {got_c!r}, the contract says "
                f"{c['causality']!r}: treated as missing ({missing})",
            )
        ]
    typ = _type(v)
    if typ != c["type"]:
        return [Deviation("refused", name, f"type {typ}, the contract needs {c['type']}")]
    cu, fu = c.get("unit"), _fmu_unit(v)
    if cu and fu:
        want = {
            cu["name"]: UnitMeaning.from_base(
                {**cu["base"], "factor": cu["factor"], "offset": cu["offset"]}
            )
        }
        why = unit_difference(fu, units, cu["name"], want)
        if why:
            out.append(
                Deviation(
                    "refused",
                    name,
                    f"unit {fu!r} is not the contract's "
                    f"{cu['name']!r}: {why} (the master does not convert)",
                )
            )
    elif cu and not fu:
        out.append(Deviation("reported", name, f"declares no unit; taken as {cu['name']!r}"))
    elif fu and not cu:
        m = units.get(fu)
        if m is None or not m.dimensionless:
            shown = describe(m) if m else "no BaseUnit"
            out.append(
                Deviation(
                    "refused",
                    name,
                    f"unit {fu!r} ({shown}), the contract's variable is dimensionless",
                )
            )
    got_var = getattr(v, "variability", None) or "continuous"
    if got_var != c["variability"]:
        ok = {"continuous", "discrete"} if c["causality"] in _SIGNALS else {"fixed", "tunable"}
        level = "reported" if {got_var, c["variability"]} <= ok else "refused"
        out.append(
            Deviation(
                level, name, f"variability {got_var!r}, the contract says {c['variability']!r}"
            )
        )
    if c["causality"] == "parameter" and _start_differs(c.get("start"), v.start, c["type"]):
        out.append(
            Deviation(
                "reported",
                name,
                f"start {v.start}, the contract's is "
                f"{c['start']!r} (runs that do not set it behave differently)",
            )
        )
    rng = c.get("range")
    if rng:
        lo, hi = _float(getattr(v, "min", None)), _float(getattr(v, "max", None))
        if (lo is not None and (rng[0] is None or lo > rng[0])) or (
            hi is not None and (rng[1] is None or hi < rng[1])
        ):
            out.append(
                Deviation(
                    "reported",
                    name,
                    f"declares range [{lo}, {hi}], narrower than the contract's {rng}",
                )
            )
    return out


def check_model_description(md: Any, contract: Mapping[str, Any]) -> list[Deviation]:
    """Every deviation of an FMU (FMPy model description, FMI 2.0 or 3.0) from a contract."""
    out: list[Deviation] = []
    if getattr(md, "coSimulation", None) is None:
        out.append(Deviation("refused", "", "the FMU does not support co-simulation"))
    units = unit_table(md)
    have = {v.name: v for v in md.modelVariables}
    known = set()
    for c in contract["variables"]:
        known.add(c["name"])
        v = have.get(c["name"])
        if v is None:
            if c.get("required"):
                out.append(
                    Deviation(
                        "refused",
                        c["name"],
                        f"required {c['causality']} ({c['type']}, {c['description']}) is missing",
                    )
                )
            else:
                out.append(
                    Deviation(
                        "reported",
                        c["name"],
                        f"optional {c['causality']} is missing: {c.get('if_missing', '')}",
                    )
                )
            continue
        out.extend(_check_one(c, v, units))
    for name, v in have.items():
        if name not in known and getattr(v, "causality", None) == "input":
            out.append(
                Deviation(
                    "reported", name, "input not in the contract: it stays at its start value"
                )
            )
    return out


def check_fmu(fmu: Path, contract: Mapping[str, Any]) -> list[Deviation]:
    """Read an FMU's model description and check it (a broken file is one refusal)."""
    import fmpy

    fmu = Path(fmu)
    if not fmu.is_file() or not zipfile.is_zipfile(fmu):
        return [Deviation("refused", "", "not an FMU (no such file, or not a zip archive)")]
    try:
        md = fmpy.read_model_description(str(fmu), validate=False)
    except Exception as exc:  # a foreign file may fail in many ways
        text = " ".join(str(exc).split()) or type(exc).__name__
        return [Deviation("refused", "", f"cannot read modelDescription.xml: {text}")]
    return check_model_description(md, contract)


def validate_against(
    fmu: Path, block: str | Path, directory: Path | None = None
) -> tuple[list[str], int]:
    """``crane-cosim validate FMU --against BLOCK``: the lines to print and the refusals.

    ``directory`` holds the block contracts (see :func:`load_contract`).

    Returns
    -------
    lines : list of str
        One line per deviation, ``"<fmu>: refused|reported: variable 'x': ..."``.
    refused : int
        How many of them refuse the FMU.
    """
    contract = load_contract(block, directory)
    devs = check_fmu(Path(fmu), contract)
    where = f"{fmu} against {contract.get('block', block)}"
    return [d.line(where) for d in devs], sum(d.refused for d in devs)


def check_swaps(
    before: SystemSpec, swaps: Mapping[str, Path] | Iterable[str], directory: Path | None
) -> list[str]:
    """Check each ``--swap`` FMU against the contract of the block it replaces.

    ``directory`` holds the application's block contracts (None: nothing to check).

    The block is the ``modelName`` of the instance's FMU before the swap (a
    ``...Native`` variant counts as its block); an instance whose FMU has no
    contract is not checked here (the connection check still applies).

    Returns
    -------
    list of str
        The reported (non-refusing) deviations, one line each.

    Raises
    ------
    ValidationError
        A swapped FMU deviates in a refused way; ``problems`` lists every line.
    """
    import fmpy

    from .ssp import parse_swaps

    refused: list[str] = []
    reported: list[str] = []
    for inst, new in parse_swaps(swaps).items():
        if not Path(new).is_file() or not zipfile.is_zipfile(new):
            continue  # the swap check itself names a missing or broken file
        try:
            old = before.component(inst)
            model = fmpy.read_model_description(str(old.fmu), validate=False).modelName
        except Exception:  # unknown instance or unreadable FMU: the swap check reports it
            continue
        block = block_of(model, directory)
        if block is None:
            continue
        for d in check_fmu(Path(new), load_contract(block, directory)):
            line = d.line(f"--swap {inst}={new} (contract {block})")
            (refused if d.refused else reported).append(line)
    if refused:
        err = ValidationError(refused, before.source)
        err.message = refused[0] + (f" (+{len(refused) - 1} more)" if len(refused) > 1 else "")
        err.args = (err.message,)
        raise err
    return reported
