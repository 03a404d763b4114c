"""SSP 1.0 names and the step-size annotations of the three masters.

The namespaces, MIME types and file names of SSP 1.0, and how the base step,
the algorithm and the component steps are read from and written into
``ssc:Annotation`` elements: our own ``org.crane-cosim`` annotation
(``cc:Experiment baseStepSize algorithm``, ``cc:Component stepSize``) and the
``com.opensimulationplatform`` one that libcosim and Ecos read
(``osp:FixedStepAlgorithm baseStepSize``, ``osp:StepSizeHint value``).
When both are present they must agree (relative tolerance :data:`STEP_RTOL`);
ours wins. See ``docs/ssp.md``. Times are in seconds [s].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

from lxml import etree

from ..clock import TICK_TOLERANCE
from .names import NS_CC, NS_OSP, NS_SSC, NS_SSD, child, children, q

__all__ = [
    "ANNOTATION_TYPE",
    "DEFAULT_PARAMETER_SET",
    "OSP_ANNOTATION_TYPE",
    "add_component_step",
    "add_experiment_step",
    "read_component_step",
    "read_experiment_step",
]

#: ``type`` of our own ``ssc:Annotation`` (base step, algorithm, component step).
ANNOTATION_TYPE = "org.crane-cosim"
#: ``type`` of the OSP annotation read by libcosim and Ecos.
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
#: Name of the parameter set written for every component (Ecos applies sets by name).
DEFAULT_PARAMETER_SET = "default"

#: Relative tolerance of the step tests: the engine clock's (``master.clock``).
STEP_RTOL = TICK_TOLERANCE

#: ``read_float(element, attribute, what)``: the attribute as a finite float, or None
#: (a bad number is reported by the callable itself).
ReadFloat = Callable[[Any, str, str], "float | None"]
#: ``bad(message)``: record one problem line.
Bad = Callable[[str], None]


def _fmt_num(x: float) -> str:
    return repr(float(x))


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= STEP_RTOL * max(abs(a), abs(b))


def annotations_of(el: Any) -> list[Any]:
    """The ``ssc:Annotation`` children of ``el``'s ``ssd:Annotations``."""
    out = []
    for anns in children(el, "Annotations"):
        out.extend(children(anns, "Annotation"))
    return out


def _step_elements(el: Any, ours: str, osp: str) -> Iterator[tuple[bool, Any]]:
    """``(is ours, child)`` per annotation of ``el`` of our type or OSP's, in document order.

    ``child`` is the annotation's first ``ours`` (our type) or ``osp`` element
    (OSP's), or None.
    """
    for ann in annotations_of(el):
        typ = ann.get("type")
        if typ in (ANNOTATION_TYPE, OSP_ANNOTATION_TYPE):
            mine = typ == ANNOTATION_TYPE
            yield mine, child(ann, ours if mine else osp)


def read_experiment_step(
    exp: Any, read_float: ReadFloat, bad: Bad
) -> tuple[float | None, str | None]:
    """Base step [s] and algorithm from the annotations of ``ssd:DefaultExperiment``.

    Parameters
    ----------
    exp : lxml element
        The ``ssd:DefaultExperiment`` element.
    read_float, bad : callable
        See :data:`ReadFloat` and :data:`Bad`.

    Returns
    -------
    tuple
        ``(base_step, algorithm)``; None where no annotation gives one.
    """
    osp_base: float | None = None
    cc_base: float | None = None
    algo: str | None = None
    for ours, el in _step_elements(exp, "Experiment", "Algorithm"):
        if not ours:
            fixed = child(el, "FixedStepAlgorithm") if el is not None else None
            if fixed is not None:
                osp_base = read_float(fixed, "baseStepSize", "osp:FixedStepAlgorithm")
        elif el is None:
            bad(f"annotation {ANNOTATION_TYPE!r}: no cc:Experiment element")
        else:
            cc_base = read_float(el, "baseStepSize", "cc:Experiment")
            algo = el.get("algorithm", algo)
    return _agreed(cc_base, osp_base, "base step", OSP_ANNOTATION_TYPE, bad), algo


def read_component_step(el: Any, where: str, read_float: ReadFloat, bad: Bad) -> float | None:
    """Step size [s] of the component element ``el`` from its annotations (None: the base step).

    ``where`` (e.g. ``"component 'plant'"``) starts every message.
    """
    cc: float | None = None
    osp: float | None = None
    for ours, found in _step_elements(el, "Component", "StepSizeHint"):
        if found is not None and ours:
            cc = read_float(found, "stepSize", f"{where}: cc:Component")
        elif found is not None:
            osp = read_float(found, "value", f"{where}: osp:StepSizeHint")
    return _agreed(cc, osp, f"{where}: step size", f"{OSP_ANNOTATION_TYPE} StepSizeHint", bad)


def _agreed(
    cc: float | None, osp: float | None, what: str, osp_name: str, bad: Bad
) -> float | None:
    """Our annotation's value [s], else OSP's; ``bad`` when both are given and differ."""
    if cc is not None and osp is not None and not _close(cc, osp):
        bad(f"{what}: {ANNOTATION_TYPE} says {cc!r} s but {osp_name} says {osp!r} s")
    return cc if cc is not None else osp


def add_component_step(comp: Any, step_size: float) -> None:
    """Append both annotations of a component step [s] to the ``ssd:Component`` ``comp``."""
    anns = etree.SubElement(comp, q(NS_SSD, "Annotations"))
    a1 = etree.SubElement(anns, q(NS_SSC, "Annotation"), type=ANNOTATION_TYPE)
    etree.SubElement(a1, q(NS_CC, "Component"), stepSize=_fmt_num(step_size))
    a2 = etree.SubElement(anns, q(NS_SSC, "Annotation"), type=OSP_ANNOTATION_TYPE)
    etree.SubElement(a2, q(NS_OSP, "StepSizeHint"), value=_fmt_num(step_size))


def add_experiment_step(exp: Any, base_step: float, algorithm: str) -> None:
    """Append the base step [s] (NaN: none) and the algorithm to ``ssd:DefaultExperiment``."""
    anns = etree.SubElement(exp, q(NS_SSD, "Annotations"))
    if not math.isnan(base_step):
        a = etree.SubElement(anns, q(NS_SSC, "Annotation"), type=OSP_ANNOTATION_TYPE)
        alg = etree.SubElement(a, q(NS_OSP, "Algorithm"))
        etree.SubElement(alg, q(NS_OSP, "FixedStepAlgorithm"), baseStepSize=_fmt_num(base_step))
    a = etree.SubElement(anns, q(NS_SSC, "Annotation"), type=ANNOTATION_TYPE)
    ex = etree.SubElement(a, q(NS_CC, "Experiment"), algorithm=algorithm)
    if not math.isnan(base_step):
        ex.set("baseStepSize", _fmt_num(base_step))
