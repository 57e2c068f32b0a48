"""The discrete-event engine that executes nets.

Firing rule (documented at length in ``docs/petri.md``): the engine takes one event at a
time from its queue (external events, action completions, subnet outcomes; timers expire
as the clock reaches them). After each, it fires transitions **one at a time** until none
can fire: among the transitions that may fire it picks the highest priority, then the
earliest declared, whose guard is true; each firing is atomic and sees one snapshot of the
host's state. A transition may fire when its input and read places hold enough tokens, its
inhibitor places fewer than the arc weight, its output places stay within capacity, and:

- it has no ``on`` and no ``after`` (an *immediate* transition), or
- its ``after`` timeout has expired since it became enabled, or
- it has ``on: T`` and the current event has type ``T`` and the transition was already
  enabled when the event was taken; each such transition fires at most once per event.
  Events that an action or a subnet sends are *targeted*: only transitions that consume or
  read that place react, and they take that very token.

A token arriving in a place with an ``action`` starts it (:class:`ActionRun`); leaving
cancels it. A token arriving in a ``subnet`` place starts a child instance of that net; its
outcome is posted back as an event whose type is the outcome name. A token reaching a
``final`` place ends its net with that outcome; at the top level, the run.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import threading
from collections import deque
from collections.abc import Iterable
from typing import Any

from petri.clock import Clock, VirtualClock
from petri.compiled import CompiledNet, CTransition, compile_net
from petri.env import Environment
from petri.expr import EvalContext
from petri.model import Net
from petri.observers import Fault, Firing, Observer
from petri.records import ActionRun, Event

#: data of black tokens; shared, never mutated (token data is immutable once made)
EMPTY: dict[str, Any] = {}


class Token:
    """A token: its data (a dict, shared and never mutated) and the activity it runs."""

    __slots__ = ("activity", "data")

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = data
        self.activity: ActionRun | _Instance | None = None


class _Instance:
    """A running copy of a compiled net: its marking and enabling state."""

    __slots__ = ("active", "cnet", "due", "enabled", "epoch", "immediate", "marking", "outcome", "parent", "path")

    def __init__(self, cnet: CompiledNet, path: str, parent: tuple[_Instance, int, Token] | None) -> None:
        self.cnet = cnet
        self.path = path
        self.parent = parent
        self.marking: list[list[Token]] = [[] for _ in cnet.place_ids]
        n = len(cnet.transitions)
        self.enabled = [False] * n
        self.epoch = [0] * n
        self.immediate: set[int] = set()  #: enabled transitions without on/after
        self.due: set[int] = set()  #: enabled timed transitions whose timeout expired
        self.outcome: str | None = None
        self.active = True


def _structurally_enabled(m: list[list[Token]], ct: CTransition) -> bool:
    for p, w in ct.pre:
        if len(m[p]) < w:
            return False
    for p, w in ct.reads:
        if len(m[p]) < w:
            return False
    for p, w in ct.inhib:
        if len(m[p]) >= w:
            return False
    if ct.caps:  # most places have no capacity: skip building a generator
        return all(len(m[p]) + d <= cap for p, cap, d in ct.caps)
    return True


class Engine:
    """Executes a net: ``post`` events, then ``run_until_idle``/``run``/``step``.

    ``net`` is a :class:`~petri.model.Net` (validated and compiled here against ``env``;
    problems raise :class:`~petri.errors.NetError`) or an already compiled net. With
    ``env=None`` the net's ``uses:`` declarations are not checked against a host. ``clock``
    defaults to a :class:`~petri.clock.VirtualClock`. The engine is driven from one thread;
    :meth:`post`, :meth:`stop` and :meth:`ActionRun.finish` may be called from any thread.
    """

    def __init__(
        self,
        net: Net | CompiledNet,
        env: Environment | None = None,
        clock: Clock | None = None,
        observers: Iterable[Observer] = (),
    ) -> None:
        # without a host environment the net's own ``uses:`` declarations are taken on trust
        # (events can be posted by hand; undeclared functions fail safe at run time)
        self.cnet = net if isinstance(net, CompiledNet) else compile_net(net, env)
        self.env = env if env is not None else Environment()
        self.clock: Clock = clock if clock is not None else VirtualClock()
        self._observers: list[Observer] = list(observers)
        self._wants: frozenset[str] = frozenset()
        self._update_wants()
        self._ctx = EvalContext(self.env.functions, self.env.variables, self.env.contextual)
        self._cond = threading.Condition()
        self._inbox: deque[Event] = deque()
        self._timers: list[tuple[float, int, _Instance, int, int]] = []
        self._seq = itertools.count()
        self._current: Event | None = None
        self._receptive: dict[_Instance, set[int]] = {}
        self._root = _Instance(self.cnet, self.cnet.id, None)
        self._instances: list[_Instance] = [self._root]
        self._started = False
        self._stop = False
        self._record = False
        #: the root net's outcome once a token reaches one of its final places
        self.outcome: str | None = None
        #: number of firings so far (all instances)
        self.firings = 0

    # -- public API ------------------------------------------------------------------------

    def add_observer(self, observer: Observer) -> None:
        """Attach an observer (it sees what happens from now on)."""
        self._observers.append(observer)
        self._update_wants()

    def remove_observer(self, observer: Observer) -> None:
        """Detach an observer."""
        self._observers.remove(observer)
        self._update_wants()

    def _update_wants(self) -> None:
        # the per-firing records are built only if some observer overrides their callback
        self._wants = frozenset(
            name
            for name in ("on_fire", "on_marking")
            for obs in self._observers
            if getattr(type(obs), name, None) is not getattr(Observer, name)
        )

    @property
    def finished(self) -> bool:
        """True once the root net reached an outcome."""
        return self.outcome is not None

    def start(self) -> None:
        """Put the initial tokens in place (starting their actions and subnets). Called by
        the first ``run``/``run_until_idle``/``step`` if not called before."""
        if self._started:
            return
        self._started = True
        self._populate(self._root, None)

    def post(self, type: str, data: dict[str, Any] | None = None) -> int:
        """Queue an external event; thread-safe.

        Returns how many transitions could react to it in the current marking (enabled, with
        ``on: type``), so a host knows at once whether the net handles it; 0 once the run has
        ended (the event is then dropped) and before the run has started (no transition is
        enabled yet). The event is still queued when no transition can react now: the marking
        may change before it is taken.
        """
        with self._cond:
            if self.outcome is not None:
                return 0
            receptive = self.receptive(type)
        self._post_event(Event(type, data))
        return receptive

    def receptive(self, type: str) -> int:
        """How many transitions, in every running instance, are enabled and react to events
        of ``type`` in the current marking."""
        n = 0
        for inst in self._instances:
            if inst.active:
                enabled = inst.enabled
                n += sum(1 for r in inst.cnet.by_event.get(type, ()) if enabled[r])
        return n

    def stop(self) -> None:
        """Make a running :meth:`run` return after the current firing; thread-safe."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()

    def run_until_idle(self, max_firings: int | None = None) -> int:
        """Handle every queued event and due timer and fire until nothing can fire, without
        advancing the clock. Returns the number of firings (stops early at ``max_firings``,
        which guards against nets that fire forever)."""
        self.start()
        n = 0
        try_fire, advance = self._try_fire, self._advance
        while self.outcome is None:
            if try_fire() is not None:
                n += 1
                if max_firings is not None and n >= max_firings:
                    break
            elif not advance():
                break
        return n

    def step(self) -> Firing | None:
        """Fire exactly one transition (taking queued events and due timers as needed) and
        return it, or None if nothing can fire now. For single-stepping a paused run."""
        self.start()
        self._record = True
        try:
            while self.outcome is None:
                fired = self._try_fire()
                if fired is not None:
                    return fired if isinstance(fired, Firing) else None
                if not self._advance():
                    return None
            return None
        finally:
            self._record = False

    def run(
        self, until: float | None = None, timeout: float | None = None, max_firings: int | None = None
    ) -> str | None:
        """Run until the root net reaches an outcome (returned), :meth:`stop` is called,
        the clock reaches ``until`` (absolute) or ``timeout`` (relative) elapses, ``max_firings``
        firings happened (a guard against nets that fire for ever), or, with a virtual clock,
        nothing more can happen without an external event (returns None).

        With a virtual clock, idle time jumps to the next timer; with a wall clock, the
        engine waits for timers and for events posted from other threads.
        """
        self.start()
        deadline = until if timeout is None else self.clock.now() + timeout
        if until is not None and timeout is not None:
            deadline = min(until, self.clock.now() + timeout)
        clock = self.clock
        budget = max_firings
        try:
            while True:
                fired = self.run_until_idle(budget)
                if budget is not None:
                    budget -= fired
                    if budget <= 0:
                        break
                with self._cond:
                    if self.outcome is not None or self._stop:
                        break
                    if self._inbox:
                        continue
                    next_t = self._next_timer()
                    if isinstance(clock, VirtualClock):
                        if next_t is not None and (deadline is None or next_t <= deadline):
                            clock.advance_to(next_t)
                            continue
                        if deadline is not None:
                            clock.advance_to(deadline)
                        break
                    now = clock.now()
                    if deadline is not None and now >= deadline:
                        break
                    wake = min(t for t in (next_t, deadline) if t is not None) if (
                        next_t is not None or deadline is not None
                    ) else None
                    clock.wait(self._cond, None if wake is None else max(wake - now, 0.0))
        finally:
            with self._cond:
                self._stop = False
        return self.outcome

    # -- inspection ------------------------------------------------------------------------

    def instances(self) -> list[str]:
        """Paths of the running net instances (the root first, then subnets depth-first)."""
        return [i.path for i in self._instances]

    def marking(self, path: str | None = None) -> dict[str, int]:
        """Token counts of the non-empty places of instance ``path`` (default: the root)."""
        inst = self._instance(path)
        return {pid: len(toks) for pid, toks in zip(inst.cnet.place_ids, inst.marking, strict=True) if toks}

    def tokens(self, place: str, path: str | None = None) -> list[dict[str, Any]]:
        """The data of the tokens in ``place`` of instance ``path``, oldest first."""
        inst = self._instance(path)
        return [dict(t.data) for t in inst.marking[inst.cnet.place_index[place]]]

    def snapshot(self) -> dict[str, Any]:
        """The whole state as plain data (for a monitor joining late, or an event log):
        time, outcome, and per running instance its tokens' data by place and its enabled
        transitions."""
        return {
            "time": self.clock.now(),
            "outcome": self.outcome,
            "instances": {
                inst.path: {
                    "net": inst.cnet.id,
                    "tokens": {
                        pid: [dict(t.data) for t in toks]
                        for pid, toks in zip(inst.cnet.place_ids, inst.marking, strict=True)
                        if toks
                    },
                    "enabled": [ct.id for ct in inst.cnet.transitions if inst.enabled[ct.index]],
                }
                for inst in self._instances
            },
        }

    def enabled(self, path: str | None = None) -> list[str]:
        """Ids of the transitions of instance ``path`` whose arcs allow firing (guards,
        events and timeouts aside), in firing preference order."""
        inst = self._instance(path)
        return [ct.id for ct in inst.cnet.transitions if inst.enabled[ct.index]]

    def actions(self) -> list[ActionRun]:
        """The actions running now."""
        return [
            tok.activity
            for inst in self._instances
            for toks in inst.marking
            for tok in toks
            if isinstance(tok.activity, ActionRun)
        ]

    def pending(self) -> int:
        """Number of queued events."""
        with self._cond:
            return len(self._inbox)

    def next_timer(self) -> float | None:
        """Clock time of the next timeout, if any."""
        with self._cond:
            return self._next_timer()

    def _instance(self, path: str | None) -> _Instance:
        if path is None:
            return self._root
        for inst in self._instances:
            if inst.path == path:
                return inst
        raise KeyError(f"no running net instance {path!r}")

    # -- events and timers -----------------------------------------------------------------

    def _post_event(self, event: Event) -> bool:
        with self._cond:
            if self.outcome is not None:
                return False
            event.time = self.clock.now()
            self._inbox.append(event)
            self._cond.notify_all()
            return True

    def _next_timer(self) -> float | None:
        timers = self._timers
        while timers:
            t, _seq, inst, r, epoch = timers[0]
            if inst.active and inst.epoch[r] == epoch:
                return t
            heapq.heappop(timers)
        return None

    def _advance(self) -> bool:
        """Make progress other than a firing; False when there is nothing left to do now."""
        timers = self._timers
        if timers and timers[0][0] <= self.clock.now():
            now = self.clock.now()
            woke = False
            while timers and timers[0][0] <= now:
                _t, _seq, inst, r, epoch = heapq.heappop(timers)
                if inst.active and inst.epoch[r] == epoch and inst.enabled[r]:
                    inst.due.add(r)
                    woke = True
            if woke:
                return True
        self._current = None
        self._receptive.clear()
        with self._cond:
            if not self._inbox:
                return False
            event = self._inbox.popleft()
        self._take(event)
        return True

    def _take(self, event: Event) -> None:
        """Make ``event`` current: note the transitions receptive to it now."""
        receptive = self._receptive
        count = 0
        target = event._target
        if target is not None:
            inst, p, tok = target
            if inst.active and any(t is tok for t in inst.marking[p]):
                ts = inst.cnet.transitions
                ranks = {
                    r
                    for r in inst.cnet.by_event.get(event.type, ())
                    if inst.enabled[r] and p in ts[r].reacts_to
                }
                if ranks:
                    receptive[inst] = ranks
                    count = len(ranks)
        else:
            for inst in self._instances:
                ranks = {r for r in inst.cnet.by_event.get(event.type, ()) if inst.enabled[r]}
                if ranks:
                    receptive[inst] = ranks
                    count += len(ranks)
        self._current = event if count else None
        if self._observers:
            self._notify("on_event", event, count)

    def _schedule(self, inst: _Instance, ct: CTransition) -> None:
        r = ct.index
        inst.epoch[r] += 1
        inst.due.discard(r)
        if ct.after == 0:
            inst.due.add(r)
            return
        heapq.heappush(
            self._timers, (self.clock.now() + (ct.after or 0.0), next(self._seq), inst, r, inst.epoch[r])
        )

    # -- firing ----------------------------------------------------------------------------

    def _try_fire(self) -> Firing | bool | None:
        """Fire the best transition that can fire now; None if none can."""
        ctx = self._ctx
        ctx.begin_step()
        ctx.now = self.clock.now()
        receptive = self._receptive
        for inst in self._instances:
            rec = receptive.get(inst) if receptive else None
            if rec:
                cands = sorted(inst.immediate | inst.due | rec)
            elif inst.due:
                cands = sorted(inst.immediate | inst.due)
            elif not inst.immediate:
                continue
            elif len(inst.immediate) == 1:
                cands = inst.immediate
            else:
                cands = sorted(inst.immediate)
            ts = inst.cnet.transitions
            enabled = inst.enabled
            for r in cands:
                if not enabled[r]:
                    continue
                event = self._current if rec and r in rec else None
                fired = self._attempt(inst, ts[r], event)
                if fired is not None:
                    if event is not None and rec is not None:
                        rec.discard(r)
                    return fired
        return None

    def _attempt(self, inst: _Instance, ct: CTransition, event: Event | None) -> Firing | bool | None:
        """Evaluate ``ct``'s guard and bindings and, if they hold, fire it atomically."""
        m = inst.marking
        target_p, target_tok = -1, None
        if event is not None and event._target is not None and event._target[0] is inst:
            _i, target_p, target_tok = event._target
        # choose the tokens to consume (oldest first; a targeted event's own token first)
        taken: list[tuple[int, list[Token]]] = []
        first: dict[str, Any] | None = None
        merged: dict[str, Any] | None = None
        for p, w in ct.pre:
            lst = m[p]
            if p == target_p:
                if not any(t is target_tok for t in lst):
                    return None  # the event's token left meanwhile: the event is stale here
                chosen = [target_tok, *[t for t in lst if t is not target_tok][: w - 1]]
            else:
                chosen = lst[:w]
            taken.append((p, chosen))  # type: ignore[arg-type]
            for tok in chosen:
                d = tok.data  # type: ignore[union-attr]
                if d:
                    if first is None:
                        first = d
                    elif merged is None:
                        merged = {**first, **d}
                    else:
                        merged.update(d)
        data = merged if merged is not None else (first if first is not None else EMPTY)
        ctx = self._ctx
        ctx.token = data
        ctx.event = event.data if event is not None else None
        ctx.transition = ct.id
        ctx.path = inst.path
        if ct.needs_tokens:
            ids = inst.cnet.place_ids
            view = {ids[p]: m[p][0].data for p, _w in ct.reads if m[p]}
            view.update({ids[p]: chosen[0].data for p, chosen in taken if chosen})  # type: ignore[union-attr]
            ctx.tokens = view
        guard = ct.guard
        if guard is not None:
            try:
                if not guard(ctx):
                    return None
            except Exception as exc:  # fail safe: a guard that raises is false
                self._fault("guard", inst, ct.id, exc)
                return None
        if ct.bindings:
            out = dict(data)
            try:
                for name, fn in ct.bindings:
                    out[name] = fn(ctx)
            except Exception as exc:
                self._fault("binding", inst, ct.id, exc)
                return None
            data = out
        # parameters of actions the produced tokens will start: evaluated before committing,
        # so that a failing parameter leaves the marking untouched
        cnet = inst.cnet
        params: dict[int, dict[str, Any]] | None = None
        for p, _w in ct.post:
            ca = cnet.actions[p]
            if ca is not None and ca.exprs:
                ctx.token = data
                try:
                    values = dict(ca.literal)
                    for key, fn in ca.exprs:
                        values[key] = fn(ctx)
                except Exception as exc:
                    self._fault("params", inst, ct.id, exc)
                    return None
                if params is None:
                    params = {}
                params[p] = values
        # commit
        wants = self._wants
        observed = self._record or "on_fire" in wants
        for p, chosen in taken:
            lst = m[p]
            if target_tok is not None and p == target_p:
                for tok in chosen:
                    lst.remove(tok)  # type: ignore[arg-type]
            else:
                del lst[: len(chosen)]
            for tok in chosen:
                if tok.activity is not None:  # type: ignore[union-attr]
                    self._cancel_activity(tok)  # type: ignore[arg-type]
        finals = cnet.finals
        special = cnet.special
        reached: tuple[str, Token] | None = None
        for p, w in ct.post:
            lst = m[p]
            if not special[p]:
                if w == 1:
                    lst.append(Token(data))
                else:
                    lst.extend([Token(data) for _ in range(w)])
                continue
            for _ in range(w):
                tok = Token(data)
                lst.append(tok)
                if cnet.actions[p] is not None or cnet.subnets[p] is not None:
                    self._start_activity(inst, p, tok, params.get(p) if params else None)
                elif finals[p] is not None and reached is None:
                    reached = (finals[p], tok)  # type: ignore[assignment]
        self.firings += 1
        self._refresh(inst, ct)
        result: Firing | bool = True
        if observed:
            ids = cnet.place_ids
            result = Firing(
                time=ctx.now,
                path=inst.path,
                transition=ct.id,
                event=event.type if event is not None else None,
                consumed={ids[p]: [dict(t.data) for t in chosen] for p, chosen in taken},  # type: ignore[union-attr]
                produced={ids[p]: [dict(data)] * w for p, w in ct.post},
            )
            if "on_fire" in wants:
                self._notify("on_fire", result)
        if "on_marking" in wants:
            self._notify("on_marking", inst.path, self.marking(inst.path))
        if reached is not None:
            self._end(inst, reached[0], reached[1])
        return result

    def _refresh(self, inst: _Instance, ct: CTransition) -> None:
        """Recompute the enabling of the transitions the firing of ``ct`` may affect."""
        m = inst.marking
        enabled = inst.enabled
        ts = inst.cnet.transitions
        for r in ct.touch:
            t = ts[r]
            now = _structurally_enabled(m, t)
            if now != enabled[r]:
                enabled[r] = now
                if t.on is None:
                    if t.after is None:
                        if now:
                            inst.immediate.add(r)
                        else:
                            inst.immediate.discard(r)
                    elif now:
                        self._schedule(inst, t)
                    else:
                        inst.epoch[r] += 1
                        inst.due.discard(r)
        if ct.after is not None and enabled[ct.index]:
            self._schedule(inst, ct)  # fired and still enabled: its timeout starts again
        elif ct.after is not None:
            inst.due.discard(ct.index)

    def _refresh_all(self, inst: _Instance) -> None:
        for t in inst.cnet.transitions:
            r = t.index
            now = _structurally_enabled(inst.marking, t)
            inst.enabled[r] = now
            if now and t.on is None:
                if t.after is None:
                    inst.immediate.add(r)
                else:
                    self._schedule(inst, t)

    # -- activities, subnets, outcomes -----------------------------------------------------

    def _populate(self, inst: _Instance, base: dict[str, Any] | None) -> None:
        """Put an instance's initial tokens in place, then start their activities."""
        cnet = inst.cnet
        started: list[tuple[int, Token]] = []
        for p, initial in enumerate(cnet.initial):
            for tdata in initial:
                data = {**base, **tdata} if base else (tdata or EMPTY)
                tok = Token(data)
                inst.marking[p].append(tok)
                started.append((p, tok))
        self._refresh_all(inst)
        for p, tok in started:
            if not inst.active:
                return
            if cnet.actions[p] is not None or cnet.subnets[p] is not None:
                self._start_activity(inst, p, tok, None)
            elif cnet.finals[p] is not None:
                self._end(inst, cnet.finals[p], tok)  # type: ignore[arg-type]

    def _start_activity(self, inst: _Instance, p: int, tok: Token, params: dict[str, Any] | None) -> None:
        cnet = inst.cnet
        ca = cnet.actions[p]
        if ca is not None:
            if params is None:
                params = dict(ca.literal)
                if ca.exprs:
                    ctx = self._ctx
                    ctx.token = tok.data
                    try:
                        for key, fn in ca.exprs:
                            params[key] = fn(ctx)
                    except Exception as exc:
                        self._fault("params", inst, cnet.place_ids[p], exc)
                        self._post_event(Event("action.error", {"error": str(exc)}, target=(inst, p, tok)))
                        return
            run = ActionRun(self, (inst, p, tok), ca.action.name, params, self.clock.now())
            tok.activity = run
            if self._observers:
                self._notify("on_action_start", run)
            impl = self.env.actions.get(ca.action.name)
            if impl is not None and impl.start is not None:
                try:
                    impl.start(run)
                except Exception as exc:
                    self._fault("action", inst, cnet.place_ids[p], exc)
                    run.finish("action.error", {"error": f"{type(exc).__name__}: {exc}"})
            return
        sub = cnet.subnets[p]
        if sub is None:
            return
        child = _Instance(sub, f"{inst.path}/{cnet.place_ids[p]}", (inst, p, tok))
        tok.activity = child
        self._rebuild_instances()
        if self._observers:
            self._notify("on_subnet_start", child.path, sub.id)
        self._populate(child, tok.data or None)

    def _cancel_activity(self, tok: Token) -> None:
        activity, tok.activity = tok.activity, None
        if isinstance(activity, ActionRun):
            if not activity.active:  # already finished: nothing to cancel
                return
            activity.active = False
            if self._observers:
                self._notify("on_action_cancel", activity)
            impl = self.env.actions.get(activity.action)
            if impl is not None and impl.cancel is not None:
                try:
                    impl.cancel(activity)
                except Exception as exc:
                    inst, p, _t = activity._target
                    self._fault("action", inst, inst.cnet.place_ids[p], exc)
        elif isinstance(activity, _Instance):
            self._deactivate(activity)
            self._rebuild_instances()
            if self._observers:
                self._notify("on_subnet_cancel", activity.path)

    def _deactivate(self, inst: _Instance) -> None:
        inst.active = False
        for toks in inst.marking:
            for tok in toks:
                if tok.activity is not None:
                    self._cancel_activity(tok)

    def _end(self, inst: _Instance, outcome: str, tok: Token) -> None:
        """A token reached a final place of ``inst``: it ends with ``outcome``."""
        if not inst.active or inst.outcome is not None:
            return
        inst.outcome = outcome
        self._deactivate(inst)
        if self._observers:
            self._notify("on_outcome", inst.path, outcome)
        if inst.parent is None:
            self._rebuild_instances()
            with self._cond:
                self.outcome = outcome
                self._inbox.clear()
                self._cond.notify_all()
            return
        parent, p, ptok = inst.parent
        ptok.activity = None
        self._rebuild_instances()
        self._post_event(Event(outcome, {**tok.data, "outcome": outcome}, target=(parent, p, ptok)))

    def _rebuild_instances(self) -> None:
        order: list[_Instance] = []

        def visit(inst: _Instance) -> None:
            order.append(inst)
            for toks in inst.marking:
                for tok in toks:
                    if isinstance(tok.activity, _Instance) and tok.activity.active:
                        visit(tok.activity)

        if self._root.active:
            visit(self._root)
        self._instances = order
        for inst in list(self._receptive):
            if not inst.active:
                del self._receptive[inst]

    # -- observers -------------------------------------------------------------------------

    def _fault(self, kind: str, inst: _Instance, element: str, exc: BaseException) -> None:
        if self._observers:
            fault = Fault(self.clock.now(), kind, inst.path, element, f"{type(exc).__name__}: {exc}")
            self._notify("on_fault", fault)

    def _notify(self, method: str, *args: Any) -> None:
        for obs in list(self._observers):
            try:
                getattr(obs, method)(*args)
            except Exception as exc:  # a broken monitor must not stop the run
                if method == "on_fault":
                    continue
                fault = Fault(self.clock.now(), "observer", "", type(obs).__name__, f"{method}: {exc}")
                for other in list(self._observers):
                    if other is not obs:
                        with contextlib.suppress(Exception):
                            other.on_fault(fault)
