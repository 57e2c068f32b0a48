"""A plain dictionary BFS over marking tuples: the reference the fast explorer is checked against.

Slow (one Python step per edge) but short enough to read and trust; tests compare it with
:mod:`petri._analysis_explore` on small nets.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from petri._analysis_compile import Compiled


@dataclass
class ReferenceGraph:
    """The whole reachability graph, markings in BFS order (index 0 is the initial one)."""

    markings: list[tuple[int, ...]]
    edges: list[tuple[int, int, int]] = field(default_factory=list)  #: (source, transition, target)
    complete: bool = True


def enabled(c: Compiled, m: tuple[int, ...], t: int) -> bool:
    """Whether transition ``t`` may fire in marking ``m`` (token data and guards ignored)."""
    return all(m[p] >= lo for p, lo in c.lo[t].items()) and all(
        m[p] <= hi for p, hi in c.hi[t].items()
    )


def fire(c: Compiled, m: tuple[int, ...], t: int) -> tuple[int, ...]:
    """The marking after firing ``t`` (which must be enabled) in ``m``."""
    out = list(m)
    for p, d in c.delta[t].items():
        out[p] += d
    return tuple(out)


def is_final(c: Compiled, m: tuple[int, ...]) -> bool:
    """Whether a token sits on a final place (the net has ended)."""
    return any(m[p] for p in range(len(m)) if c.final[p])


def reference_graph(c: Compiled, max_states: int | None = None) -> ReferenceGraph:
    """Explore every reachable marking breadth-first (stops, incomplete, past ``max_states``)."""
    m0 = tuple(int(x) for x in c.m0)
    index = {m0: 0}
    graph = ReferenceGraph(markings=[m0])
    queue = deque([m0])
    transitions = [t for t in range(c.num_transitions) if c.can_ever_fire(t)]
    while queue:
        m = queue.popleft()
        src = index[m]
        if is_final(c, m):
            continue
        for t in transitions:
            if not enabled(c, m, t):
                continue
            n = fire(c, m, t)
            dst = index.get(n)
            if dst is None:
                if max_states is not None and len(index) >= max_states:
                    graph.complete = False
                    return graph
                dst = index[n] = len(graph.markings)
                graph.markings.append(n)
                queue.append(n)
            graph.edges.append((src, t, dst))
    return graph
