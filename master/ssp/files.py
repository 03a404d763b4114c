"""Safe reading of SSP files: XML without entities or network, schema checks, zip extraction.

Only a file that cannot be read at all (missing, not XML, unsafe archive)
raises :class:`~crane_cosim.master.errors.SystemFileError`; schema violations are returned
as problem lines (:func:`schema_problems`).
"""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from lxml import etree

from ..errors import SystemFileError
from ..safezip import MAX_TOTAL_BYTES, archive_problem
from .names import NS_SSD, NS_SSV

__all__ = [
    "MAX_ARCHIVE_BYTES",
    "MAX_SCHEMA_ERRORS",
    "SCHEMA_DIR",
    "safe_extract",
    "schema_problems",
]

#: Largest total uncompressed size of an extracted archive [bytes] (``master.safezip``).
MAX_ARCHIVE_BYTES = MAX_TOTAL_BYTES


#: Folder of the SSP 1.0 XML schemas (BSD-2, Modelica Association; see its LICENSE.txt).
SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas" / "ssp1"
#: Largest number of schema errors reported per file (the rest are counted).
MAX_SCHEMA_ERRORS = 5
_SCHEMAS: dict[str, Any] = {}
_SCHEMA_FILES = {
    NS_SSD: "SystemStructureDescription.xsd",
    NS_SSV: "SystemStructureParameterValues.xsd",
}


def _schema(ns: str) -> Any | None:
    """The compiled SSP 1.0 schema of namespace ``ns`` (None if we have none)."""
    if ns not in _SCHEMA_FILES:
        return None
    if ns not in _SCHEMAS:
        parser = etree.XMLParser(resolve_entities=False, no_network=True)
        doc = etree.parse(str(SCHEMA_DIR / _SCHEMA_FILES[ns]), parser)
        _SCHEMAS[ns] = etree.XMLSchema(doc)
    return _SCHEMAS[ns]


def schema_problems(root: Any, label: str) -> list[str]:
    """Violations of the SSP 1.0 XML schema by the document of ``root``, one line each.

    Only documents whose root is in the SSD or SSV namespace are checked (a
    file read without namespace declarations has nothing to check against).

    Parameters
    ----------
    root : lxml element
        Root of the parsed document.
    label : str
        File name used in the messages.

    Returns
    -------
    list of str
        ``"<label>:<line>: SSP 1.0 schema: <message>"``; at most
        :data:`MAX_SCHEMA_ERRORS`, then one line counting the rest.
    """
    tag = root.tag if isinstance(root.tag, str) else ""
    ns = tag[1:].split("}", 1)[0] if tag.startswith("{") else ""
    schema = _schema(ns)
    if schema is None:
        return []
    try:
        if schema.validate(root.getroottree()):
            return []
    except etree.Error as exc:  # libxml2 gives up, e.g. on an entity in element-only content
        ent = next(root.iter(etree.Entity), None)
        if ent is not None:  # never expanded (resolve_entities=False), so never valid content
            return [
                f"{label}:{ent.sourceline}: SSP 1.0 schema: entity reference {ent.text} cannot "
                "be validated (entities are never expanded: write out what it stands for)"
            ]
        return [f"{label}: SSP 1.0 schema: cannot validate ({' '.join(str(exc).split())})"]
    errors = list(schema.error_log)
    out = [
        f"{label}:{e.line}: SSP 1.0 schema: {' '.join(e.message.split())}"
        for e in errors[:MAX_SCHEMA_ERRORS]
    ]
    if len(errors) > MAX_SCHEMA_ERRORS:
        out.append(f"{label}: SSP 1.0 schema: {len(errors) - MAX_SCHEMA_ERRORS} more error(s)")
    return out


def _parse_xml(path: Path) -> Any:
    """Parse an XML file safely (no entities, no network); SystemFileError if unreadable."""
    if not path.is_file():
        raise SystemFileError(path, "file not found")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SystemFileError(path, f"cannot read: {exc.strerror or exc}") from None
    strict = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        root = etree.fromstring(data, strict)
    except etree.XMLSyntaxError as exc:
        if "Namespace prefix" not in str(exc):
            raise SystemFileError(path, f"not well-formed XML: {exc}") from None
        # Files written without xmlns declarations (seen in the wild, e.g. the .ssv files
        # of Ecos' examples): accept the literal prefixes.
        lenient = etree.XMLParser(
            resolve_entities=False, no_network=True, huge_tree=False, recover=True
        )
        try:
            root = etree.fromstring(data, lenient)
        except (etree.XMLSyntaxError, ValueError) as exc2:
            raise SystemFileError(path, f"not well-formed XML: {exc2}") from None
        # recover=True would also repair real syntax errors: only the prefixes are forgiven
        other = [
            e
            for e in lenient.error_log
            if e.level >= etree.ErrorLevels.ERROR
            and e.type != etree.ErrorTypes.NS_ERR_UNDEFINED_NAMESPACE
        ]
        if other:
            e = other[0]
            raise SystemFileError(
                path, f"not well-formed XML: {e.message} (line {e.line})"
            ) from None
    except ValueError as exc:  # e.g. an encoding declaration lxml refuses
        raise SystemFileError(path, f"not well-formed XML: {exc}") from None
    if root is None:
        raise SystemFileError(path, "not well-formed XML")
    return root


def safe_extract(archive: str | os.PathLike[str], dest: str | os.PathLike[str]) -> Path:
    """Extract a zip archive (an ``.ssp`` or an ``.fmu``) into ``dest``, refusing unsafe entries.

    Refused by the policy of :mod:`crane_cosim.master.safezip`: absolute paths, drive
    letters, ``..`` components, symbolic links, too many entries, more than
    :data:`MAX_ARCHIVE_BYTES` uncompressed, zip bombs; also a file that is
    not a zip archive or is truncated.

    Returns
    -------
    Path
        ``dest``.

    Raises
    ------
    SystemFileError
        Naming the archive and the offending entry.
    """
    _safe_extract(Path(archive), Path(dest))
    return Path(dest)


def _safe_extract(archive: Path, dest: Path, max_bytes: int = MAX_ARCHIVE_BYTES) -> None:
    """Extract ``archive`` into ``dest``, refusing entries that could escape it.

    Rejected: absolute paths, drive letters, ``..`` components, symbolic links and
    archives larger than ``max_bytes`` uncompressed.
    """
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SystemFileError(archive, f"not a zip archive: {exc}") from None
    root = dest.resolve()
    with zf:
        infos = zf.infolist()
        problem = archive_problem(zf, max_bytes)  # the one zip policy (crane_cosim.master.safezip)
        if problem:
            raise SystemFileError(archive, problem)
        for info in infos:  # defence in depth: resolve every target inside dest
            parts = PurePosixPath(info.filename.replace("\\", "/")).parts
            target = (root / Path(*parts)).resolve() if parts else root
            if target != root and root not in target.parents:
                raise SystemFileError(
                    archive, f"unsafe entry {info.filename!r} escapes the extraction folder"
                )
        for info in infos:
            parts = PurePosixPath(info.filename.replace("\\", "/")).parts
            if not parts:
                continue
            target = root.joinpath(*parts)
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                with zf.open(info) as src, open(target, "wb") as dst:
                    shutil.copyfileobj(src, dst)
            except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as exc:
                raise SystemFileError(archive, f"cannot extract {info.filename!r}: {exc}") from None
