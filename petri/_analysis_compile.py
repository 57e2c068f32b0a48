"""The net as the analysis sees it: integer vectors and per-transition enabling intervals.

Analysis abstracts a net to its P/T skeleton: guards are free choices, events and timeouts are
ignored, token data is dropped (a token is a token). What stays is exact:

* normal input arcs consume ``weight`` tokens (and need them), output arcs produce them;
  several arcs between the same place and transition add up;
* a read arc needs ``weight`` tokens and consumes none;
* an inhibitor arc disables the transition while the place holds ``>= weight`` tokens;
* a capacity forbids a firing whose result would exceed it on an output place;
* a marking with a token on a ``final`` place ends the net: it has no successors.

Every transition thus becomes, per place, an interval ``lo <= m[p] <= hi`` of markings that
enable it and a change ``delta[p]`` its firing makes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from petri.errors import NetError
from petri.model import Net

#: upper bound meaning "no upper bound" (fits int64 comparisons)
UNBOUNDED = np.iinfo(np.int64).max


@dataclass
class Compiled:
    """Index-based form of a net for exploration."""

    place_ids: list[str]
    trans_ids: list[str]
    m0: np.ndarray  #: initial marking, int64 (P,)
    #: per transition: {place index: lower bound}, {place index: upper bound}, {place: change}
    lo: list[dict[int, int]]
    hi: list[dict[int, int]]
    delta: list[dict[int, int]]
    pre: list[dict[int, int]]  #: consumed tokens (normal input arcs, summed)
    final: np.ndarray  #: bool (P,), places whose marking ends the net
    capacity: dict[int, int]

    @property
    def num_places(self) -> int:
        return len(self.place_ids)

    @property
    def num_transitions(self) -> int:
        return len(self.trans_ids)

    def can_ever_fire(self, t: int) -> bool:
        """False when the transition's own conditions contradict each other."""
        return all(self.lo[t].get(p, 0) <= h for p, h in self.hi[t].items())

    def incidence(self) -> np.ndarray:
        """The incidence matrix C (P x T, int64): ``C[p, t]`` = change of ``p`` when ``t`` fires."""
        c = np.zeros((self.num_places, self.num_transitions), dtype=np.int64)
        for t, d in enumerate(self.delta):
            for p, v in d.items():
                c[p, t] = v
        return c


def compile_net(net: Net) -> Compiled:
    """Build the :class:`Compiled` form of ``net`` (places and transitions in declaration order)."""
    place_ids = list(net.places)
    index = {p: i for i, p in enumerate(place_ids)}
    m0 = np.array([net.places[p].initial_count for p in place_ids], dtype=np.int64)
    capacity = {
        index[p]: pl.capacity for p, pl in net.places.items() if pl.capacity is not None
    }
    los, his, deltas, pres = [], [], [], []
    for t in net.transitions.values():
        for a in (*t.inputs, *t.outputs, *t.inhibitors, *t.reads):
            if a.place not in index:
                raise NetError(
                    f"transition {t.id!r}: arc to unknown place {a.place!r}", a.pos or t.pos, net.source
                )
            if a.weight < 1:
                raise NetError(f"transition {t.id!r}: arc weight must be >= 1", a.pos or t.pos, net.source)
        pre: dict[int, int] = {}
        post: dict[int, int] = {}
        for a in t.inputs:
            pre[index[a.place]] = pre.get(index[a.place], 0) + a.weight
        for a in t.outputs:
            post[index[a.place]] = post.get(index[a.place], 0) + a.weight
        lo = dict(pre)
        for a in t.reads:
            p = index[a.place]
            lo[p] = max(lo.get(p, 0), a.weight)
        hi: dict[int, int] = {}
        for a in t.inhibitors:
            p = index[a.place]
            hi[p] = min(hi.get(p, UNBOUNDED), a.weight - 1)
        for p, w in post.items():
            if p in capacity:
                hi[p] = min(hi.get(p, UNBOUNDED), capacity[p] - w + pre.get(p, 0))
        delta = {p: post.get(p, 0) - pre.get(p, 0) for p in pre.keys() | post.keys()}
        los.append(lo)
        his.append(hi)
        deltas.append({p: v for p, v in sorted(delta.items()) if v})
        pres.append(pre)
    final = np.array([net.places[p].final is not None for p in place_ids], dtype=bool)
    return Compiled(
        place_ids=place_ids,
        trans_ids=list(net.transitions),
        m0=m0,
        lo=los,
        hi=his,
        delta=deltas,
        pre=pres,
        final=final,
        capacity=capacity,
    )
