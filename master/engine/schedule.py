"""Integer time (:class:`~crane_cosim.master.clock.Clock`, re-exported) and the Gauss-Seidel order.

The clock lives in :mod:`crane_cosim.master.clock`, a module that imports nothing of the
master, so that the SSP reader checks step sizes with the engine's own rule.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Sequence

from crane_cosim.master.clock import TICK_TOLERANCE, Clock
from crane_cosim.master.errors import ConfigError

__all__ = [
    "TICK_TOLERANCE",
    "Clock",
    "gauss_seidel_order",
]


def _sccs(nodes: Sequence[str], succ: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components (Tarjan), each as a list of nodes."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(comp)

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def _kahn(
    members: Sequence[str],
    edges: Iterable[tuple[str, str]],
    rank: dict[str, int],
    on_stuck,
) -> list[str]:
    """Topological order of ``members``, ties by ``rank``; ``on_stuck(rest)`` picks a node."""
    member_set = set(members)
    indeg = {m: 0 for m in members}
    succ: dict[str, list[str]] = {m: [] for m in members}
    for a, b in edges:
        if a in member_set and b in member_set and a != b:
            succ[a].append(b)
            indeg[b] += 1
    heap = [(rank[m], m) for m in members if indeg[m] == 0]
    heapq.heapify(heap)
    order: list[str] = []
    done: set[str] = set()
    while len(order) < len(members):
        if not heap:
            rest = [m for m in members if m not in done]
            pick = on_stuck(rest, succ)
            indeg[pick] = 0
            heap.append((rank[pick], pick))
        _, v = heapq.heappop(heap)
        if v in done:
            continue
        done.add(v)
        order.append(v)
        for w in succ[v]:
            if w in done:
                continue
            indeg[w] -= 1
            if indeg[w] == 0:
                heapq.heappush(heap, (rank[w], w))
    return order


def gauss_seidel_order(
    names: Sequence[str],
    links: Iterable[tuple[str, str, bool]],
    *,
    strict: bool = False,
) -> list[str]:
    """Order the components for Gauss-Seidel stepping.

    Parameters
    ----------
    names : sequence of str
        Component names in declaration order (used to break ties).
    links : iterable of (str, str, bool)
        ``(source, destination, feedthrough)`` per connection; ``feedthrough``
        says that the source output may depend directly on the source's inputs
        (True also when undeclared).
    strict : bool
        If True, a loop made only of feedthrough links (an algebraic loop) is
        a :class:`~crane_cosim.master.errors.ConfigError`; otherwise it is broken before the
        first-declared component of the loop.

    Returns
    -------
    list of str
        The components, every source before its destinations except across
        the links that close a loop. Rule: strongly connected components in
        topological order; inside one, the topological order of the
        feedthrough links only, so loops are cut at outputs of components
        without direct feedthrough (their delayed value is exact at the
        communication point).
    """
    names = list(names)
    rank = {n: i for i, n in enumerate(names)}
    links = list(links)
    if strict:
        for a, b, ft in links:
            if a == b and ft:
                raise ConfigError(
                    f"algebraic loop: {a!r} feeds its own input through a direct-feedthrough "
                    "output (strict Gauss-Seidel ordering)"
                )
    succ: dict[str, list[str]] = {n: [] for n in names}
    for a, b, _ in links:
        if a != b and b not in succ[a]:
            succ[a].append(b)
    comps = _sccs(names, succ)
    comp_of = {m: i for i, c in enumerate(comps) for m in c}
    comp_names = [f"#{i}" for i in range(len(comps))]
    comp_rank = {f"#{i}": min(rank[m] for m in c) for i, c in enumerate(comps)}
    comp_edges = {
        (f"#{comp_of[a]}", f"#{comp_of[b]}") for a, b, _ in links if comp_of[a] != comp_of[b]
    }

    def never(rest, succ):  # pragma: no cover - the condensation is acyclic
        raise AssertionError("condensation has a cycle")

    order: list[str] = []
    strong = [(a, b) for a, b, ft in links if ft]

    def break_loop(rest: list[str], succ: dict[str, list[str]]) -> str:
        loop = sorted(rest, key=rank.__getitem__)
        if strict:
            raise ConfigError(
                "algebraic loop of direct-feedthrough connections between "
                + ", ".join(repr(m) for m in loop)
                + " cannot be ordered (strict Gauss-Seidel ordering)"
            )
        return loop[0]

    for cname in _kahn(comp_names, comp_edges, comp_rank, never):
        members = sorted(comps[int(cname[1:])], key=rank.__getitem__)
        if len(members) == 1:
            order.extend(members)
            continue
        order.extend(_kahn(members, strong, rank, break_loop))
    return order
