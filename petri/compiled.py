"""A net compiled for execution: index arrays instead of dicts, closures instead of text.

Compilation validates the net (raising :class:`~petri.errors.NetError` with every problem),
then numbers places in declaration order and transitions in *firing preference order*
(priority descending, then declaration order), so that "the best enabled transition" is
simply the smallest enabled index. Guards, bindings and action parameters become closures
once; each place lists the transitions whose enabling it affects, so that a firing
re-examines only those.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from petri.env import Environment
from petri.errors import NetError
from petri.expr import Evaluator, ExprError, parse
from petri.model import Action, Net
from petri.validate import check_net, expr_pos


class CTransition:
    """A transition in compiled form (see :class:`CompiledNet`)."""

    __slots__ = (
        "after",
        "bindings",
        "caps",
        "decl",
        "guard",
        "id",
        "index",
        "inhib",
        "needs_tokens",
        "on",
        "post",
        "pre",
        "pre_places",
        "priority",
        "reacts_to",
        "reads",
        "touch",
    )

    def __init__(self) -> None:
        self.id = ""
        self.index = 0  #: rank: position in firing preference order
        self.decl = 0  #: position in declaration order
        self.priority = 0
        self.pre: tuple[tuple[int, int], ...] = ()  #: (place, weight) consumed
        self.post: tuple[tuple[int, int], ...] = ()  #: (place, weight) produced
        self.reads: tuple[tuple[int, int], ...] = ()
        self.inhib: tuple[tuple[int, int], ...] = ()
        #: (place, capacity, net change) for output places with a capacity
        self.caps: tuple[tuple[int, int, int], ...] = ()
        self.on: str | None = None
        self.after: float | None = None
        self.guard: Evaluator | None = None
        self.bindings: tuple[tuple[str, Evaluator], ...] = ()
        #: guard or bindings read ``tokens`` (data per input place)
        self.needs_tokens = False
        self.pre_places: frozenset[int] = frozenset()
        #: places whose targeted events (action/subnet completions) it reacts to
        self.reacts_to: frozenset[int] = frozenset()
        #: ranks of the transitions whose enabling its firing may change
        self.touch: tuple[int, ...] = ()


@dataclass
class CAction:
    """A place's action in compiled form: literal parameters and compiled ``=expr`` ones."""

    action: Action
    literal: dict[str, Any]
    exprs: tuple[tuple[str, Evaluator], ...]


@dataclass
class CompiledNet:
    """An executable net: built by :func:`compile_net`."""

    net: Net
    place_ids: list[str]
    place_index: dict[str, int]
    transitions: list[CTransition]  #: in firing preference order
    transition_index: dict[str, int]
    #: place -> ranks of transitions whose enabling depends on its token count
    affected: list[tuple[int, ...]]
    initial: list[list[dict[str, Any]]]
    actions: list[CAction | None]
    subnets: list[CompiledNet | None]
    finals: list[str | None]
    capacity: list[int | None]
    #: event type -> ranks of transitions with that ``on``
    by_event: dict[str, tuple[int, ...]] = field(default_factory=dict)
    #: per place: True if an arriving token starts something or ends the net
    special: list[bool] = field(default_factory=list)

    @property
    def id(self) -> str:
        return self.net.id


def compile_net(net: Net, env: Environment | None = None) -> CompiledNet:
    """Validate ``net`` against ``env`` and compile it (and its subnets)."""
    problems = check_net(net, env)
    if problems:
        raise NetError.collect(problems)
    return _Compiler().compile(net, {})


class _Compiler:
    def __init__(self) -> None:
        self.done: dict[int, CompiledNet] = {}

    def expr(self, source: str, base: Any, what: str, net: Net) -> Any:
        try:
            return parse(source)
        except ExprError as exc:  # validation already caught these; keep the position anyway
            raise NetError(f"{what}: {exc.message}", expr_pos(base, exc.line, exc.col), net.source) from None

    def compile(self, net: Net, scope: dict[str, Net]) -> CompiledNet:
        if id(net) in self.done:
            return self.done[id(net)]
        scope = {**scope, **net.subnets}
        place_ids = list(net.places)
        pidx = {pid: i for i, pid in enumerate(place_ids)}
        decl = list(net.transitions.values())
        order = sorted(range(len(decl)), key=lambda i: (-decl[i].priority, i))
        cts: list[CTransition] = []
        for rank, i in enumerate(order):
            t = decl[i]
            ct = CTransition()
            ct.id, ct.index, ct.decl, ct.priority = t.id, rank, i, t.priority
            ct.pre = tuple((pidx[a.place], a.weight) for a in t.inputs)
            ct.post = tuple((pidx[a.place], a.weight) for a in t.outputs)
            ct.reads = tuple((pidx[a.place], a.weight) for a in t.reads)
            ct.inhib = tuple((pidx[a.place], a.weight) for a in t.inhibitors)
            delta: dict[int, int] = {}
            for p, w in ct.pre:
                delta[p] = delta.get(p, 0) - w
            for p, w in ct.post:
                delta[p] = delta.get(p, 0) + w
            ct.caps = tuple(
                (p, cap, delta[p])
                for p, _w in ct.post
                if (cap := net.places[place_ids[p]].capacity) is not None and delta[p] > 0
            )
            ct.on, ct.after = t.on, t.after
            context: set[str] = set()
            if t.guard is not None:
                g = self.expr(t.guard, t.key_pos.get("guard", t.pos), f"transition '{t.id}': guard", net)
                context |= g.context
                ct.guard = g.fn
            binds = []
            for name, source in t.bindings.items():
                b = self.expr(source, t.key_pos.get(f"set.{name}", t.pos), f"transition '{t.id}': set.{name}", net)
                context |= b.context
                binds.append((name, b.fn))
            ct.bindings = tuple(binds)
            ct.needs_tokens = "tokens" in context
            ct.pre_places = frozenset(p for p, _w in ct.pre)
            ct.reacts_to = frozenset(p for p, _w in (*ct.pre, *ct.reads))
            cts.append(ct)
        affected: list[list[int]] = [[] for _ in place_ids]
        for ct in cts:
            for p in {p for p, _w in (*ct.pre, *ct.reads, *ct.inhib)} | {p for p, _c, _d in ct.caps}:
                affected[p].append(ct.index)
        for ct in cts:
            ct.touch = tuple(sorted({r for p, _w in (*ct.pre, *ct.post) for r in affected[p]}))
        by_event: dict[str, list[int]] = {}
        for ct in cts:
            if ct.on is not None:
                by_event.setdefault(ct.on, []).append(ct.index)
        actions: list[CAction | None] = []
        for place in net.places.values():
            if place.action is None:
                actions.append(None)
                continue
            literal, exprs = {}, []
            for key, value in place.action.params.items():
                if isinstance(value, str) and value.startswith("="):
                    e = self.expr(value[1:], place.key_pos.get("action", place.pos), f"place '{place.id}': action param '{key}'", net)
                    exprs.append((key, e.fn))
                else:
                    literal[key] = value
            actions.append(CAction(place.action, literal, tuple(exprs)))
        compiled = CompiledNet(
            net=net,
            place_ids=place_ids,
            place_index=pidx,
            transitions=cts,
            transition_index={ct.id: ct.index for ct in cts},
            affected=[tuple(sorted(a)) for a in affected],
            initial=[[dict(tok) for tok in p.initial] for p in net.places.values()],
            actions=actions,
            subnets=[],
            finals=[p.final for p in net.places.values()],
            capacity=[p.capacity for p in net.places.values()],
            by_event={k: tuple(v) for k, v in by_event.items()},
        )
        compiled.special = [
            p.action is not None or p.subnet is not None or p.final is not None
            for p in net.places.values()
        ]
        self.done[id(net)] = compiled
        compiled.subnets = [
            self.compile(scope[p.subnet], scope) if p.subnet else None for p in net.places.values()
        ]
        return compiled
