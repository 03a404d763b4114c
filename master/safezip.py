"""One zip-safety policy for every archive the master opens (``.fmu`` and ``.ssp``).

Every place that reads an archive (``crane-cosim validate``, the system
check before a run, ``--swap``, the extraction of an FMU for a run and of an
``.ssp``) calls :func:`archive_problem` first, so the same archive is
refused in the same words whatever the command. Refused:

- an entry whose name escapes the extraction folder (absolute, a drive
  letter, a ``..`` component) or that is a symbolic link;
- more than :data:`MAX_MEMBERS` entries;
- more than :data:`MAX_TOTAL_BYTES` uncompressed in total;
- an entry larger than :data:`MAX_RATIO_FROM` bytes that expands more than
  :data:`MAX_RATIO` times (a zip bomb: Deflate alone reaches about 1000);
- a ``modelDescription.xml`` larger than :data:`MAX_XML_BYTES` (read into memory).

The sizes are those the archive declares; :mod:`zipfile` never delivers more
bytes than an entry declares and checks the CRC at its end, so a lying
header ends in an error, not in more data.
"""

from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path, PurePosixPath

__all__ = [
    "MAX_MEMBERS",
    "MAX_RATIO",
    "MAX_RATIO_FROM",
    "MAX_TOTAL_BYTES",
    "MAX_XML_BYTES",
    "archive_problem",
    "entry_problem",
    "open_archive",
]

#: Largest number of entries of an archive.
MAX_MEMBERS = 65_536
#: Largest total uncompressed size of an archive [bytes].
MAX_TOTAL_BYTES = 4 * 1024**3
#: Largest expansion (uncompressed / compressed size) of one large entry.
MAX_RATIO = 250
#: Entries up to this uncompressed size [bytes] may expand more (tiny files compress well).
MAX_RATIO_FROM = 1024**2
#: Largest ``modelDescription.xml`` / ``SystemStructure.ssd`` read into memory [bytes].
MAX_XML_BYTES = 64 * 1024**2
_XML_NAMES = ("modelDescription.xml", "SystemStructure.ssd")


def entry_problem(info: zipfile.ZipInfo) -> str | None:
    """Why the name or type of one entry is unsafe (None if it is safe)."""
    name = info.filename
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or ".." in parts:
        return f"unsafe entry {name!r} escapes the extraction folder"
    if stat.S_ISLNK(info.external_attr >> 16):
        return f"unsafe entry {name!r} is a symbolic link"
    return None


def archive_problem(zf: zipfile.ZipFile, total_limit: int = MAX_TOTAL_BYTES) -> str | None:
    """The first reason to refuse ``zf`` under the policy above (None: safe to read).

    Parameters
    ----------
    zf : zipfile.ZipFile
        The open archive (only its directory is read).
    total_limit : int
        Largest total uncompressed size [bytes].
    """
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        return f"has {len(infos)} entries, more than the limit of {MAX_MEMBERS}"
    total = 0
    for info in infos:
        bad = entry_problem(info)
        if bad:
            return bad
        size = info.file_size
        total += size
        if total > total_limit:
            return f"uncompressed size exceeds the limit of {total_limit} bytes"
        if size > MAX_RATIO_FROM and size > MAX_RATIO * max(1, info.compress_size):
            ratio = size / max(1, info.compress_size)
            return (
                f"entry {info.filename!r} expands {ratio:.0f} times ({info.compress_size} -> "
                f"{size} bytes), more than the limit of {MAX_RATIO} (a zip bomb?)"
            )
        if info.filename in _XML_NAMES and size > MAX_XML_BYTES:
            return f"entry {info.filename!r} is {size} bytes, more than the limit {MAX_XML_BYTES}"
    return None


def open_archive(path: str | os.PathLike[str]) -> tuple[zipfile.ZipFile | None, str | None]:
    """Open ``path`` as a zip archive and check it: ``(zf, None)`` or ``(None, problem)``.

    Never raises for a bad file: a missing, unreadable, truncated or unsafe
    archive gives its problem (the caller closes ``zf``).
    """
    p = Path(path)
    try:
        zf = zipfile.ZipFile(p)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        return None, f"is not a zip archive (or it is truncated): {why}"
    except Exception as exc:  # zipfile raises assorted errors on hostile directories
        return None, f"is not a zip archive: {type(exc).__name__}: {exc}"
    try:
        problem = archive_problem(zf)
    except Exception as exc:  # pragma: no cover - the directory was read at open
        problem = f"cannot be read: {exc}"
    if problem is not None:
        zf.close()
        return None, problem
    return zf, None
