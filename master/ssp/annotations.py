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
from collections.abc import Callable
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
    for ann in annotations_of(exp):
        typ = ann.get("type")
        if typ == OSP_ANNOTATION_TYPE:
            alg = child(ann, "Algorithm")
            fixed = child(alg, "FixedStepAlgorithm") if alg is not None else None
            if fixed is not None:
                osp_base = read_float(fixed, "baseStepSize", "osp:FixedStepAlgorithm")
        elif typ == ANNOTATION_TYPE:
            ex = child(ann, "Experiment")
            if ex is None:
                bad(f"annotation {ANNOTATION_TYPE!r}: no cc:Experiment element")
                continue
            cc_base = read_float(ex, "baseStepSize", "cc:Experiment")
            a = ex.get("algorithm")
            if a is not None:
                algo = a
    if cc_base is not None and osp_base is not None and not _close(cc_base, osp_base):
        bad(
            f"base step: {ANNOTATION_TYPE} says {cc_base!r} s but {OSP_ANNOTATION_TYPE} "
            f"says {osp_base!r} s"
        )
    return (cc_base if cc_base is not None else osp_base), algo


def read_component_step(el: Any, where: str, read_float: ReadFloat, bad: Bad) -> float | None:
    """Step size [s] of the component element ``el`` from its annotations (None: the base step).

    ``where`` (e.g. ``"component 'plant'"``) starts every message.
    """
    cc: float | None = None
    osp: float | None = None
    for ann in annotations_of(el):
        typ = ann.get("type")
        if typ == ANNOTATION_TYPE:
            c = child(ann, "Component")
            if c is not None:
                cc = read_float(c, "stepSize", f"{where}: cc:Component")
        elif typ == OSP_ANNOTATION_TYPE:
            h = child(ann, "StepSizeHint")
            if h is not None:
                osp = read_float(h, "value", f"{where}: osp:StepSizeHint")
    if cc is not None and osp is not None and not _close(cc, osp):
        bad(
            f"{where}: step size: {ANNOTATION_TYPE} says {cc!r} s but "
            f"{OSP_ANNOTATION_TYPE} StepSizeHint says {osp!r} s"
        )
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
