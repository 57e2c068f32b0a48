"""State-space analysis of nets: reachability graph, boundedness, soundness, P-invariants.

The analysis looks at the net's P/T skeleton: **guards are free choices, events and timeouts
are ignored and token data is dropped**. That over-approximates what the controller can do:
every run of the real net is a path of the analysed graph, but the graph may hold paths a
guard would never allow. Inhibitor arcs, read arcs and capacities are respected exactly, and
a marking with a token on a ``final`` place ends the net (no successors).

* ``reachability(net)`` explores every reachable marking (fast numpy BFS); boundedness is
  settled first by a structural proof (linear programming, checked exactly) when one exists,
  else by stopping as soon as a marking strictly covers one of its ancestors, which proves the
  net unbounded; ``max_states`` stops the search in any case.
* Soundness (workflow-net sense, for nets with final places): from every reachable marking a
  final marking is reachable; an unbounded net is not sound.
* ``p_invariants(net)``: place weightings that no firing changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from petri._analysis_compile import Compiled, compile_net
from petri._analysis_explore import DEADLOCKS_KEPT, Explored, explore
from petri._analysis_invariants import nullspace_basis, semiflows, structural_bound_proof
from petri.model import Net

__all__ = [
    "JSON_LIST_CAP",
    "OVER_APPROXIMATION",
    "Reachability",
    "p_invariants",
    "reachability",
]

#: how many deadlocks / dead transitions ``to_json`` lists (the count is always exact)
JSON_LIST_CAP = DEADLOCKS_KEPT

OVER_APPROXIMATION = (
    "guards are taken as free choices and token data is ignored: "
    "the analysed state space over-approximates the controller's"
)


@dataclass
class Reachability:
    """What :func:`reachability` found.

    Counts are ``None`` when they are not known: the net is unbounded (``bounded is False``)
    or the search stopped at ``max_states`` (``complete is False``).
    """

    num_states: int | None
    num_edges: int | None
    #: the first deadlocks found (markings: place id -> tokens, non-empty places only)
    deadlocks: list[dict[str, int]]
    num_deadlocks: int | None
    #: transitions enabled in no reachable marking (None if the search was cut short)
    dead_transitions: list[str] | None
    max_tokens_in_place: int | None
    max_tokens_per_marking: int | None
    #: True: proven bounded; False: proven unbounded; None: unknown (stopped at max_states)
    bounded: bool | None
    #: workflow soundness; None when the net has no final place or the search was cut short
    sound: bool | None
    complete: bool
    explored_states: int
    max_states: int | None = None
    #: largest count per place (exact when complete)
    max_tokens_by_place: dict[str, int] = field(default_factory=dict)
    #: places a pumping sequence grows (witness of unboundedness)
    unbounded_places: list[str] = field(default_factory=list)
    #: True when boundedness came from a structural proof (holds for every initial marking)
    structurally_bounded: bool = False
    has_final_places: bool = False
    #: reachable markings from which no final marking can be reached (count; soundness)
    num_unsound: int | None = None

    def to_json(self) -> dict[str, Any]:
        """The summary of ``cell net analyze --json``: exactly the documented keys."""

        def capped(items: list[Any] | None, count: int | None) -> dict[str, Any] | None:
            if items is None or count is None:
                return None
            return {"count": count, "items": items[:JSON_LIST_CAP]}

        return {
            "states": self.num_states,
            "edges": self.num_edges,
            "deadlocks": capped(self.deadlocks, self.num_deadlocks),
            "dead_transitions": capped(
                self.dead_transitions, None if self.dead_transitions is None else len(self.dead_transitions)
            ),
            "max_tokens_in_place": self.max_tokens_in_place,
            "max_tokens_per_marking": self.max_tokens_per_marking,
            "bounded": self.bounded,
            "sound": self.sound,
        }


def _marking(c: Compiled, row: np.ndarray) -> dict[str, int]:
    return {c.place_ids[p]: int(v) for p, v in enumerate(row) if v}


def _coreachable_final(x: Explored) -> np.ndarray:
    """Per state: whether some final marking is reachable from it (backward BFS)."""
    assert x.src is not None and x.dst is not None and x.final_states is not None
    n = x.num_states
    ok = x.final_states.copy()
    order = np.argsort(x.dst, kind="stable")
    preds = x.src[order]
    starts = np.searchsorted(x.dst[order], np.arange(n + 1))
    frontier = np.flatnonzero(ok)
    while len(frontier):
        cnt = starts[frontier + 1] - starts[frontier]
        total = int(cnt.sum())
        if not total:
            break
        ex = np.cumsum(cnt) - cnt
        idx = np.arange(total) + np.repeat(starts[frontier] - ex, cnt)
        cand = np.unique(preds[idx])
        frontier = cand[~ok[cand]]
        ok[frontier] = True
    return ok


def reachability(net: Net, max_states: int | None = None) -> Reachability:
    """Explore the reachability graph of ``net`` (guards free, token data ignored).

    ``max_states`` bounds the search: past that many states it stops with ``complete=False``
    (counts ``None``). Unbounded nets are detected, not explored forever: the search stops
    with ``bounded=False`` once a marking strictly covers one of its ancestors.
    """
    if max_states is not None and max_states < 1:
        raise ValueError("max_states must be at least 1")
    c = compile_net(net)
    proof = structural_bound_proof(c)
    has_final = bool(c.final.any())
    x = explore(c, max_states=max_states, need_graph=has_final, check_cover=proof is None)
    unbounded = bool(x.unbounded_places)
    if unbounded:
        bounded: bool | None = False
    elif x.complete:
        bounded = True
    else:
        bounded = True if proof is not None else None
    known = x.complete and not unbounded
    sound: bool | None = None
    num_unsound = None
    if has_final:
        if unbounded:
            sound = False
        elif known:
            ok = _coreachable_final(x)
            num_unsound = int((~ok).sum())
            sound = num_unsound == 0
    return Reachability(
        num_states=x.num_states if known else None,
        num_edges=x.num_edges if known else None,
        deadlocks=[_marking(c, r) for r in x.deadlocks],
        num_deadlocks=x.num_deadlocks if known else None,
        dead_transitions=[c.trans_ids[t] for t in np.flatnonzero(~x.fired)] if known else None,
        max_tokens_in_place=int(x.max_in_place.max(initial=0)) if known else None,
        max_tokens_per_marking=x.max_total if known else None,
        bounded=bounded,
        sound=sound,
        complete=x.complete,
        explored_states=x.num_states,
        max_states=max_states,
        max_tokens_by_place={c.place_ids[p]: int(v) for p, v in enumerate(x.max_in_place)},
        unbounded_places=[c.place_ids[p] for p in x.unbounded_places],
        structurally_bounded=proof is not None,
        has_final_places=has_final,
        num_unsound=num_unsound,
    )


def p_invariants(net: Net, nonnegative: bool = True) -> list[dict[str, int]]:
    """P-invariants of ``net``: place weightings ``y`` that no firing changes (``y . C = 0``).

    Each is a sparse ``{place id: non-zero integer weight}``. With ``nonnegative`` (default) it
    returns the minimal non-negative P-semiflows (Farkas algorithm) when that computation stays
    small, and otherwise, as with ``nonnegative=False``, an integer basis of the whole space
    of invariants (exact rational elimination; weights may be negative).
    """
    c = compile_net(net)
    found = semiflows(c) if nonnegative else None
    if found is None:
        found = nullspace_basis(c)
    return [{c.place_ids[p]: v for p, v in sorted(y.items())} for y in found]
