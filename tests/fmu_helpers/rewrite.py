"""Modified copies of built FMUs: rewrite ``modelDescription.xml`` inside a zip copy.

Used by tests/test_contracts.py to make each contract deviation from one of our
FMUs in milliseconds (the binaries and resources are copied unchanged).
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path

from lxml import etree

Edit = Callable[[etree._Element], None]


def rewrite_fmu(src: Path, dst: Path, *edits: Edit) -> Path:
    """Copy ``src`` to ``dst`` with ``edits`` applied to its ``modelDescription.xml`` root."""
    with zipfile.ZipFile(src) as zin:
        root = etree.fromstring(zin.read("modelDescription.xml"))
        for edit in edits:
            edit(root)
        md = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
        with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = md if info.filename == "modelDescription.xml" else zin.read(info)
                zout.writestr(info, data)
    return dst


def _variables(root: etree._Element) -> list[etree._Element]:
    return list(root.find("ModelVariables"))


def _fmi3(root: etree._Element) -> bool:
    return root.get("fmiVersion", "").startswith("3.")


def _renumber(root: etree._Element, old_index: dict[int, int | None]) -> None:
    for unknown in list(root.iter("Unknown")):
        new = old_index.get(int(unknown.get("index")))
        if new is None:
            unknown.getparent().remove(unknown)
        else:
            unknown.set("index", str(new))


def remove_variables(*names: str) -> Edit:
    """Drop variables (and their ``ModelStructure`` entries; indices renumbered)."""

    def edit(root: etree._Element) -> None:
        if _fmi3(root):  # FMI 3.0: ModelStructure names value references
            gone = set()
            for v in _variables(root):
                if v.get("name") in names:
                    gone.add(v.get("valueReference"))
                    v.getparent().remove(v)
            for entry in list(root.find("ModelStructure")):
                if entry.get("valueReference") in gone:
                    entry.getparent().remove(entry)
            return
        mapping: dict[int, int | None] = {}
        k = 0
        for i, sv in enumerate(_variables(root), start=1):
            if sv.get("name") in names:
                sv.getparent().remove(sv)
                mapping[i] = None
            else:
                k += 1
                mapping[i] = k
        _renumber(root, mapping)

    return edit


def make_local(*names: str) -> Edit:
    """Declare outputs ``local`` (and drop them from ``ModelStructure``: a valid FMU)."""

    def edit(root: etree._Element) -> None:
        drop = set()
        for i, sv in enumerate(_variables(root), start=1):
            if sv.get("name") in names:
                sv.set("causality", "local")
                drop.add(i)
        for part in ("Outputs", "InitialUnknowns"):
            node = root.find(f"ModelStructure/{part}")
            for unknown in list(node if node is not None else ()):
                if int(unknown.get("index")) in drop:
                    node.remove(unknown)

    return edit


def set_type(name: str, new_type: str, start: str | None = None) -> Edit:
    """Change a variable's type element (e.g. Real -> Integer); attributes kept but ``unit``."""

    def edit(root: etree._Element) -> None:
        for sv in _variables(root):
            if sv.get("name") == name:
                (el,) = list(sv)
                el.tag = new_type
                el.attrib.pop("unit", None)
                if start is not None:
                    el.set("start", start)
                if new_type != "Real" and sv.get("variability") == "continuous":
                    sv.set("variability", "discrete")

    return edit


def rename_unit(old: str, new: str) -> Edit:
    """Spell a unit differently (its definition and every use), same base units."""

    def edit(root: etree._Element) -> None:
        for u in root.iter("Unit"):
            if u.get("name") == old:
                u.set("name", new)
        for el in root.iter("Real"):
            if el.get("unit") == old:
                el.set("unit", new)

    return edit


def set_unit(name: str, unit: str, base: dict[str, str]) -> Edit:
    """Give one variable a unit ``unit`` defined by ``base`` (BaseUnit attributes)."""

    def edit(root: etree._Element) -> None:
        defs = root.find("UnitDefinitions")
        if all(u.get("name") != unit for u in defs):
            etree.SubElement(etree.SubElement(defs, "Unit", name=unit), "BaseUnit", base)
        for sv in _variables(root):
            if sv.get("name") == name:
                sv[0].set("unit", unit)

    return edit


def patch_python_fmu(src: Path, dst: Path, suffix: str, code: str) -> Path:
    """Copy a pythonfmu FMU of ours with ``code`` appended to its slave module.

    The module is renamed ``<module>_<suffix>`` (file and ``slavemodule.txt``) so
    that the copy loads next to the original in one process.
    """
    with zipfile.ZipFile(src) as zin:
        module = zin.read("resources/slavemodule.txt").decode().strip()
        renamed = f"{module}_{suffix}"
        with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == "resources/slavemodule.txt":
                    data = renamed.encode()
                elif info.filename == f"resources/{module}.py":
                    info.filename = f"resources/{renamed}.py"
                    data = data + b"\n\n" + code.encode() + b"\n"
                zout.writestr(info, data)
    return dst


#: Appended to CranePlant's adapter: report the swing angles and rates with the
#: opposite sign (a plant written to another convention).
FLIP_PLANT_SWING = """
_crane_read_outputs = CranePlant.read_outputs


def _flipped_read_outputs(self):
    out = dict(_crane_read_outputs(self))
    for name in ("alpha", "beta", "dalpha", "dbeta"):
        out[name] = -out[name]
    return out


CranePlant.read_outputs = _flipped_read_outputs
"""

#: Appended to AntiSwayController's adapter: read the swing angles and rates
#: with the opposite sign (a controller written to another convention).
FLIP_CONTROLLER_SWING = """
_crane_step_core = AntiSwayController.step_core


def _flipped_step_core(self, t, h, u):
    u = dict(u)
    for name in ("alpha", "beta", "dalpha", "dbeta"):
        u[name] = -u[name]
    return _crane_step_core(self, t, h, u)


AntiSwayController.step_core = _flipped_step_core
"""


def offset_outputs(cls: str, names: tuple[str, ...], offset: float) -> str:
    """Code appended to adapter ``cls``: add ``offset`` to the outputs ``names``."""
    return f"""
_crane_read_outputs = {cls}.read_outputs


def _offset_read_outputs(self):
    out = dict(_crane_read_outputs(self))
    for name in {names!r}:
        out[name] = out[name] + {offset!r}
    return out


{cls}.read_outputs = _offset_read_outputs
"""
