"""Validation: every problem with a net's meaning, each located ``FILE:LINE:COL``.

:func:`check_net` checks a net already read (:func:`petri.files.validate` reads a file first,
collecting the format problems of its reader, then calls it): unknown places in arcs,
bad weights, ids used twice, unknown event types, functions, variables and actions,
expression syntax, subnets that are unknown or run themselves, places no transition
touches, transitions that would fire forever. It returns the problems instead of raising, so
a command (``cell validate``) can print them all.

A host name (event type, function, variable, action) is known when the host
:class:`~petri.env.Environment` provides it or the net (or an enclosing net) declares it in
``uses:``; with an environment, what a net declares must also be provided.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from petri.env import Environment
from petri.errors import NetError
from petri.expr import ExprError, NameUse, parse
from petri.model import KINDS, Net, SourcePos

#: event types the engine itself posts
BUILTIN_EVENTS = ("action.error",)


def check_net(net: Net, env: Environment | None = None) -> list[NetError]:
    """Every semantic problem of ``net`` (already read), sorted by position."""
    checker = _Checker(env)
    checker.net(net, scope_uses={k: set() for k in KINDS}, scope_subnets={}, chain=())
    return unique_sorted(checker.problems)


def check_expressions(net: Net, env: Environment | None = None) -> list[NetError]:
    """The problems of every expression of ``net`` and its subnets (guards, bindings, ``=``
    action parameters): syntax, forbidden constructs, costs (:mod:`petri.expr`'s limits),
    ``event`` read without an ``on``, and host names neither declared in ``uses:`` nor
    provided by ``env``. :func:`check_net` makes these checks and the structural ones; this
    is for nets checked outside a host, whose structure may be anything (``cell net analyze``
    of a PNML model with isolated places)."""
    checker = _Checker(env)
    checker.expressions(net, {k: set() for k in KINDS}, ())
    return unique_sorted(checker.problems)


def unique_sorted(problems: Iterable[NetError]) -> list[NetError]:
    """``problems`` without repeats, in :meth:`NetError.sort_key` order."""
    return sorted(set(problems), key=NetError.sort_key)


def _hint(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, sorted(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def expr_pos(base: SourcePos | None, line: int, col: int) -> SourcePos | None:
    """Position of offset (``line``, ``col``) of an expression whose text starts at ``base``."""
    if base is None:
        return None
    if line <= 1:
        return SourcePos(base.file, base.line, base.col + col)
    # later lines exist only in block scalars, whose lines share the first one's indentation
    return SourcePos(base.file, base.line + line - 1, base.col + col)


class _Checker:
    def __init__(self, env: Environment | None) -> None:
        self.env = env
        self.problems: list[NetError] = []
        self.checked: set[int] = set()

    def add(self, message: str, pos: SourcePos | None, net: Net) -> None:
        self.problems.append(NetError(message, pos, net.source))

    def net(
        self,
        net: Net,
        scope_uses: dict[str, set[str]],
        scope_subnets: dict[str, Net],
        chain: tuple[int, ...],
    ) -> None:
        uses = {k: scope_uses[k] | set(net.uses.get(k, ())) for k in KINDS}
        known = {k: uses[k] | (self.env.names(k) if self.env else set()) for k in KINDS}
        known["events"] |= set(BUILTIN_EVENTS)
        subnets = {**scope_subnets, **net.subnets}
        chain = (*chain, id(net))
        if self.env is not None:
            for kind in KINDS:
                for name in net.uses.get(kind, ()):
                    if name not in self.env.names(kind):
                        self.add(
                            f"net '{net.id}' uses {kind[:-1]} '{name}', which the host does not provide",
                            net.key_pos.get(f"uses.{kind}.{name}", net.pos),
                            net,
                        )
        self.places(net, known, subnets, chain)
        self.transitions(net, known, subnets)
        for sub in net.subnets.values():
            if id(sub) not in chain:
                self.net(sub, uses, subnets, chain)

    def expressions(self, net: Net, scope_uses: dict[str, set[str]], chain: tuple[int, ...]) -> None:
        """Only the expression checks of :meth:`net` (see :func:`check_expressions`)."""
        uses = {k: scope_uses[k] | set(net.uses.get(k, ())) for k in KINDS}
        known = {k: uses[k] | (self.env.names(k) if self.env else set()) for k in KINDS}
        chain = (*chain, id(net))
        for pid, place in net.places.items():
            if place.action is not None:
                apos = place.key_pos.get("action", place.action.pos or place.pos)
                for key, value in place.action.params.items():
                    if isinstance(value, str) and value.startswith("="):
                        self.expr(value[1:], apos, f"place '{pid}': action param '{key}'", known, net)
        for tid, t in net.transitions.items():
            where = f"transition '{tid}'"
            if t.guard is not None:
                self.expr(t.guard, t.key_pos.get("guard", t.pos), f"{where}: guard", known, net, t.on is not None)
            for field_name, source in t.bindings.items():
                base = t.key_pos.get(f"set.{field_name}", t.key_pos.get("set", t.pos))
                self.expr(source, base, f"{where}: set.{field_name}", known, net, t.on is not None)
        for sub in net.subnets.values():
            if id(sub) not in chain:
                self.expressions(sub, uses, chain)

    def places(
        self, net: Net, known: dict[str, set[str]], subnets: dict[str, Net], chain: tuple[int, ...]
    ) -> None:
        touched = {
            arc.place
            for t in net.transitions.values()
            for arc in (*t.inputs, *t.outputs, *t.inhibitors, *t.reads)
        }
        for pid, place in net.places.items():
            where = f"place '{pid}'"
            if pid in net.transitions:
                self.add(f"id '{pid}' names both a place and a transition", place.pos, net)
            if pid not in touched and len(net.places) > 1:
                self.add(f"{where} is not connected to any transition", place.pos, net)
            if place.capacity is not None:
                if place.capacity < 1:
                    self.add(f"{where}: capacity must be at least 1", place.key_pos.get("capacity", place.pos), net)
                elif len(place.initial) > place.capacity:
                    self.add(
                        f"{where} starts with {len(place.initial)} tokens, above its capacity {place.capacity}",
                        place.key_pos.get("tokens", place.pos),
                        net,
                    )
            kinds = [k for k in ("action", "subnet", "final") if getattr(place, k) is not None]
            if len(kinds) > 1:
                self.add(
                    f"{where} has both {kinds[0]} and {kinds[1]}; a place runs one activity or is final",
                    place.key_pos.get(kinds[1], place.pos),
                    net,
                )
            if place.action is not None:
                apos = place.key_pos.get("action", place.action.pos or place.pos)
                if place.action.name not in known["actions"]:
                    self.add(
                        f"{where}: unknown action '{place.action.name}'{_hint(place.action.name, known['actions'])}"
                        " (declare it in uses.actions or register it with the host)",
                        apos,
                        net,
                    )
                for key, value in place.action.params.items():
                    if isinstance(value, str) and value.startswith("="):
                        self.expr(value[1:], apos, f"{where}: action param '{key}'", known, net)
            if place.subnet is not None:
                spos = place.key_pos.get("subnet", place.pos)
                sub = subnets.get(place.subnet)
                if sub is None:
                    self.add(f"{where}: unknown subnet '{place.subnet}'{_hint(place.subnet, subnets)}", spos, net)
                elif self.reaches(sub, id(net), subnets, set()) or id(sub) in chain:
                    self.add(f"{where}: subnet '{place.subnet}' runs itself (subnet cycle)", spos, net)
                elif not any(p.final for p in sub.places.values()):
                    self.add(f"{where}: subnet '{place.subnet}' has no final place, so it never ends", spos, net)
                else:
                    self.outcomes_handled(net, pid, place.subnet, sub, spos)

    def outcomes_handled(self, net: Net, pid: str, name: str, sub: Net, pos: SourcePos | None) -> None:
        """Each outcome of a subnet place's net needs a transition waiting for it (or a
        timeout leaving the place), else the token would stay there for ever."""
        leaving = [
            t for t in net.transitions.values() if any(a.place == pid for a in (*t.inputs, *t.reads))
        ]
        if any(t.after is not None for t in leaving):
            return
        handled = {t.on for t in leaving}
        for outcome in dict.fromkeys(p.final for p in sub.places.values() if p.final):
            if outcome not in handled:
                self.add(
                    f"place '{pid}': outcome '{outcome}' of subnet '{name}' is awaited by no "
                    f"transition leaving the place (add one with on: {outcome})",
                    pos,
                    net,
                )

    def reaches(self, net: Net, target: int, scope: dict[str, Net], seen: set[int]) -> bool:
        """Whether running ``net`` can (transitively) run the net with id ``target``."""
        if id(net) in seen:
            return False
        seen.add(id(net))
        scope = {**scope, **net.subnets}
        for place in net.places.values():
            sub = scope.get(place.subnet) if place.subnet else None
            if sub is not None and (id(sub) == target or self.reaches(sub, target, scope, seen)):
                return True
        return False

    def transitions(self, net: Net, known: dict[str, set[str]], subnets: dict[str, Net]) -> None:
        for tid, t in net.transitions.items():
            where = f"transition '{tid}'"
            seen: dict[tuple[str, str], int] = {}
            for label, arcs in (
                ("input", t.inputs),
                ("output", t.outputs),
                ("inhibitor", t.inhibitors),
                ("read", t.reads),
            ):
                for arc in arcs:
                    pos = arc.pos or t.pos
                    if arc.place not in net.places:
                        self.add(
                            f"{where}: {label} arc to unknown place '{arc.place}'{_hint(arc.place, net.places)}",
                            pos,
                            net,
                        )
                    if not isinstance(arc.weight, int) or isinstance(arc.weight, bool) or arc.weight < 1:
                        self.add(f"{where}: {label} arc weight must be an integer >= 1, not {arc.weight!r}", pos, net)
                    if (label, arc.place) in seen:
                        self.add(f"{where}: two {label} arcs to place '{arc.place}'", pos, net)
                    seen[(label, arc.place)] = 1
            if t.on is not None and t.after is not None:
                self.add(f"{where}: 'on' and 'after' exclude each other", t.key_pos.get("after", t.pos), net)
            if t.after is not None and t.after < 0:
                self.add(f"{where}: after must be >= 0", t.key_pos.get("after", t.pos), net)
            if not t.inputs and t.on is None and t.after is None:
                self.add(
                    f"{where} has no input places and waits for no event or time: it would fire forever",
                    t.pos,
                    net,
                )
            if t.on is not None:
                events = set(known["events"])
                for arc in (*t.inputs, *t.reads):
                    place = net.places.get(arc.place)
                    sub = subnets.get(place.subnet) if place is not None and place.subnet else None
                    if sub is not None:
                        events |= {p.final for p in sub.places.values() if p.final}
                if t.on not in events:
                    self.add(
                        f"{where}: unknown event type '{t.on}'{_hint(t.on, events)}"
                        " (declare it in uses.events, or it is an outcome of a subnet it consumes from)",
                        t.key_pos.get("on", t.pos),
                        net,
                    )
            has_event = t.on is not None
            if t.guard is not None:
                self.expr(t.guard, t.key_pos.get("guard", t.pos), f"{where}: guard", known, net, has_event)
            for field_name, source in t.bindings.items():
                base = t.key_pos.get(f"set.{field_name}", t.key_pos.get("set", t.pos))
                self.expr(source, base, f"{where}: set.{field_name}", known, net, has_event)

    def expr(
        self,
        source: str,
        base: SourcePos | None,
        where: str,
        known: dict[str, set[str]],
        net: Net,
        has_event: bool = True,
    ) -> None:
        try:
            expr = parse(source)
        except ExprError as exc:
            self.add(f"{where}: {exc.message}", expr_pos(base, exc.line, exc.col), net)
            return
        if not has_event and "event" in expr.context:
            self.add(f"{where} reads 'event', but the transition waits for none (no 'on')", base, net)
        for use in expr.uses:
            self.name_use(use, base, where, known, net)

    def name_use(
        self, use: NameUse, base: SourcePos | None, where: str, known: dict[str, set[str]], net: Net
    ) -> None:
        kind = "functions" if use.kind == "function" else "variables"
        if use.name not in known[kind]:
            self.add(
                f"{where}: unknown {use.kind} '{use.name}'{_hint(use.name, known[kind])}"
                f" (declare it in uses.{kind} or register it with the host)",
                expr_pos(base, use.line, use.col),
                net,
            )
