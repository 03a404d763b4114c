"""Wiring of an execution: resolved connections, published buffers, bound exchange calls.

Built once when an :class:`~crane_cosim.master.engine.execution.Execution` is made:

- :func:`resolve_links` checks every connection against the slaves' variables;
- :func:`resolve_parameters` checks and converts the parameter values;
- :func:`bind_exchange` lays out one published buffer per kind (every output,
  every connected source, every observed variable, each component's slice
  contiguous), binds each component's batched reader into its slice, and each
  component's input gathers (``ndarray.take`` of the published buffers into
  its input buffers; none when the sources already lie in one run of a
  published buffer, in order: its writer then sends from there) and batched
  writers;
- :func:`coerce` converts a parameter value to its variable's kind.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
from crane_cosim.master.errors import ConfigError
from crane_cosim.master.system import Connection

from .algorithms import Link, Node
from .slave import BUFFER_DTYPES, Variable

__all__ = [
    "KINDS",
    "bind_exchange",
    "coerce",
    "resolve_links",
    "resolve_observed",
    "resolve_parameters",
]

#: Variable kinds that are exchanged and published.
KINDS = ("real", "integer", "boolean")


def resolve_links(
    by_name: Mapping[str, Node], connections: Sequence[Connection], problems: list[str]
) -> tuple[list[Link], dict[tuple[str, str], Connection]]:
    """The connections as :data:`Link` s; what is wrong is appended to ``problems``.

    Returns
    -------
    links : list of Link
        One per valid connection, in declaration order.
    sources_of : dict
        ``(component, input) -> connection`` feeding it.
    """
    links: list[Link] = []
    sources_of: dict[tuple[str, str], Connection] = {}
    for c in connections:
        src = by_name.get(c.start_component)
        dst = by_name.get(c.end_component)
        if src is None or dst is None:
            missing = c.start_component if src is None else c.end_component
            problems.append(f"connection {c}: no component {missing!r}")
            continue
        sv = src.slave.variables.get(c.start_variable)
        dv = dst.slave.variables.get(c.end_variable)
        if sv is None:
            problems.append(f"connection {c}: {src.name!r} has no variable {c.start_variable!r}")
        if dv is None:
            problems.append(f"connection {c}: {dst.name!r} has no variable {c.end_variable!r}")
        if sv is None or dv is None:
            continue
        if sv.causality not in ("output", "local", "parameter", "calculatedParameter"):
            problems.append(f"connection {c}: start has causality {sv.causality!r}")
        if dv.causality != "input":
            problems.append(f"connection {c}: end has causality {dv.causality!r}, not input")
        if sv.kind != dv.kind:
            problems.append(f"connection {c}: {sv.kind} output to {dv.kind} input")
        elif sv.kind not in KINDS:
            problems.append(f"connection {c}: {sv.kind} variables cannot be connected")
        key = (dst.name, dv.name)
        if key in sources_of:
            problems.append(f"connection {c}: input already fed by {sources_of[key]}")
        sources_of[key] = c
        links.append((src, sv, dst, dv))
    return links, sources_of


def resolve_parameters(
    by_name: Mapping[str, Node],
    parameters: Mapping[str, Mapping[str, Any]],
    problems: list[str],
) -> list[tuple[Node, Variable, Any]]:
    """``(node, variable, value)`` per parameter, coerced; problems appended to ``problems``."""
    out: list[tuple[Node, Variable, Any]] = []
    for cname, values in parameters.items():
        node = by_name[cname]
        for vname, value in values.items():
            var = node.slave.variables.get(vname)
            if var is None:
                problems.append(f"parameter {cname}.{vname}: no such variable")
                continue
            try:
                out.append((node, var, coerce(value, var, f"parameter {cname}")))
            except ConfigError as exc:
                problems.append(exc.message)
    return out


def resolve_observed(
    observers: Sequence[Any],
    resolve: Callable[[str], tuple[Node, Variable]],
    problems: list[str],
) -> list[tuple[Node, Variable]]:
    """The variables the observers list in ``variables`` (None: none extra), resolved."""
    observed: list[tuple[Node, Variable]] = []
    for obs in observers:
        names = getattr(obs, "variables", None)
        if names is None:
            continue
        for full in names:
            try:
                node, var = resolve(full)
            except ConfigError as exc:
                problems.append(exc.message)
                continue
            if var.kind not in KINDS:
                problems.append(f"variable {full!r}: {var.kind} variables cannot be observed")
                continue
            observed.append((node, var))
    return observed


def bind_exchange(
    nodes: Sequence[Node], links: Sequence[Link], observed: Sequence[tuple[Node, Variable]]
) -> tuple[dict[str, np.ndarray], dict[tuple[str, str], tuple[str, int]]]:
    """Lay out the published buffers and bind every node's readers, gathers and writers.

    Returns
    -------
    out : dict of str to ndarray
        The published buffer of each kind.
    index : dict
        ``(component, variable) -> (kind, position in out[kind])``.
    """
    # -- read lists and published buffers ------------------------------
    reads: dict[int, dict[str, list[Variable]]] = {n.index: {k: [] for k in KINDS} for n in nodes}

    def want(node: Node, var: Variable) -> None:
        lst = reads[node.index][var.kind]
        if var not in lst:
            lst.append(var)

    for n in nodes:
        for var in n.slave.variables.values():
            if var.causality == "output" and var.kind in KINDS:
                want(n, var)
    for src, sv, _, _ in links:
        want(src, sv)
    for node, var in observed:
        want(node, var)
    out: dict[str, np.ndarray] = {}
    index: dict[tuple[str, str], tuple[str, int]] = {}
    for kind in KINDS:
        total = sum(len(reads[n.index][kind]) for n in nodes)
        out[kind] = np.zeros(total, dtype=BUFFER_DTYPES[kind])
        pos = 0
        for n in nodes:
            vlist = reads[n.index][kind]
            if not vlist:
                continue
            view = out[kind][pos : pos + len(vlist)]
            n.readers.append(n.slave.reader(kind, [v.reference for v in vlist], view))
            for j, v in enumerate(vlist):
                index[(n.name, v.name)] = (kind, pos + j)
            pos += len(vlist)

    # -- input gathers and writers ------------------------------------
    for n in nodes:
        for kind in KINDS:
            mine = [(s, sv, dv) for s, sv, d, dv in links if d is n and dv.kind == kind]
            if not mine:
                continue
            idx = np.array([index[(s.name, sv.name)][1] for s, sv, _ in mine], np.intp)
            refs = [dv.reference for _, _, dv in mine]
            first = int(idx[0])
            if np.array_equal(idx, np.arange(first, first + len(idx))):
                # the sources lie in one run of the published buffer, in order: the
                # writer sends from there (nothing changes it between gather and write)
                n.writers.append(n.slave.writer(kind, refs, out[kind][first : first + len(idx)]))
                continue
            buf = np.zeros(len(mine), dtype=BUFFER_DTYPES[kind])
            # out[kind].take(idx, out=buf, mode="clip"), called without a Python frame
            n.gathers.append(partial(out[kind].take, idx, None, buf, "clip"))
            n.writers.append(n.slave.writer(kind, refs, buf))
    return out, index


def coerce(value: Any, var: Variable, where: str) -> Any:
    """Convert a parameter/input value to the variable's kind (ConfigError if impossible)."""
    kind = var.kind
    bad = ConfigError(f"{where}: value {value!r} does not fit {kind} variable {var.name!r}")
    if kind == "string":
        if not isinstance(value, str):
            raise bad
        return value
    if isinstance(value, str):
        raise bad
    if kind == "boolean":
        if isinstance(value, bool) or value in (0, 1):
            return bool(value)
        raise bad
    if kind == "integer":
        if isinstance(value, bool):
            raise bad
        if isinstance(value, float) and not value.is_integer():
            raise bad
        iv = int(value)
        if not -(2**31) <= iv < 2**31:
            raise bad
        return iv
    if isinstance(value, bool):
        raise bad
    fv = float(value)
    if not math.isfinite(fv):
        raise bad
    return fv
