"""SSP 1.0 namespaces, MIME types and file names, and element-name helpers."""

from __future__ import annotations

from typing import Any

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS_CC = "https://crane-cosim.org/SSP/annotations"
NSMAP = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV, "osp": NS_OSP, "cc": NS_CC}

FMU_MIME = "application/x-fmu-sharedlibrary"
SSV_MIME = "application/x-ssp-parameter-set"
SSD_NAME = "SystemStructure.ssd"


def q(ns: str, tag: str) -> str:
    """Clark name ``{ns}tag`` of an element."""
    return f"{{{ns}}}{tag}"


def local(el: Any) -> str:
    """Local name of an element (namespace URI and any literal prefix stripped)."""
    tag = el.tag
    if not isinstance(tag, str):  # comments, processing instructions
        return ""
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def children(el: Any, name: str) -> list[Any]:
    """Children of ``el`` with local name ``name``."""
    return [c for c in el if local(c) == name]


def child(el: Any, name: str) -> Any | None:
    """First child of ``el`` with local name ``name`` (None if there is none)."""
    found = children(el, name)
    return found[0] if found else None
