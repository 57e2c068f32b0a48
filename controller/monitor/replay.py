"""Replaying a recorded run from its ``events.jsonl``: the steps, and re-publishing them.

:func:`replay_steps` turns the log into the messages the controller published during the run:
a ``ctl.state`` per lifecycle change, a ``ctl.marking`` at each cycle start and after the
firings of each driver time (the controller publishes once per tick), and a
``ctl.event`` per event (hardware commands, which the controller logs but does not publish,
are left out). :class:`Publisher` puts them on the bus under a replay cell id, paced by the
records' wall times, so that ``cell monitor`` shows the run as if live.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from bus.keys import CellKeys
from bus.liveliness import declare_token
from bus.messages import ControllerState, Event, Marking
from bus.messages.ctl import EVENT_KINDS, LIFECYCLE
from bus.pubsub import EVENTS_HISTORY, StatePublisher
from petri.model import Net

_META = ("seq", "wall", "t", "type", "name", "cycle")


@dataclass(frozen=True)
class Step:
    """One message to re-publish: ``kind`` is ``state``, ``marking`` or ``event``."""

    wall: float
    cycle: int
    t: float
    kind: str
    payload: dict[str, Any]


class _Marking:
    """The marking of the current cycle, firing by firing (:func:`marking_at`'s rules)."""

    def __init__(self, net: Net) -> None:
        self.net = net
        self.records: list[Mapping[str, Any]] = []

    def start(self, rec: Mapping[str, Any]) -> None:
        self.records = [{**rec, "cycle": 0}]

    def fire(self, rec: Mapping[str, Any]) -> None:
        self.records.append(rec)

    def current(self) -> dict[str, list[Any]]:
        from controller.netpicture import marking_at

        return marking_at(self.net, self.records, 0, None, final_tokens=False)[0]


def replay_steps(net: Net, events: Iterable[Mapping[str, Any]]) -> Iterator[Step]:
    """The messages of the run, in order (see the module docstring)."""
    mk = _Marking(net)
    pending: tuple[int, float, float] | None = None  # a marking to publish: (cycle, t, wall)
    cycle = 0
    for rec in events:
        kind = str(rec.get("type", ""))
        t = float(rec.get("t", 0.0) or 0.0)
        wall = float(rec.get("wall", 0.0) or 0.0)
        # the controller publishes once per tick, after all of the tick's firings (events of
        # the same tick, e.g. a subnet's outcome, come between them)
        if pending is not None and (t != pending[1] or kind in ("cycle", "cycle.end")):
            yield Step(pending[2], pending[0], pending[1], "marking", {"places": mk.current()})
            pending = None
        if kind == "cycle":
            cycle = int(rec.get("cycle", 0))
            mk.start(rec)
            pending = (cycle, t, wall)
            yield Step(wall, cycle, t, "event", {"kind": "log", "name": "cycle", "data": _data(rec)})
            continue
        if kind == "lifecycle":
            new = str(rec.get("new", ""))
            if new in LIFECYCLE:
                yield Step(wall, cycle, t, "state", {"lifecycle": new, "net": net.id, "cycle": int(rec.get("cycle", cycle)),
                                                     "reason": rec.get("reason") or None})
                yield Step(wall, cycle, t, "event", {"kind": "lifecycle", "name": new,
                                                     "data": {"old": rec.get("old"), "reason": rec.get("reason")}})
            continue
        if kind == "command" and "msg" in rec:
            continue  # a hardware command: logged, never published by the controller
        if kind == "firing":
            mk.fire(rec)
            pending = (cycle, t, wall)
        if kind in EVENT_KINDS:
            yield Step(wall, cycle, t, "event", {"kind": kind, "name": str(rec.get("name", ""))[:256], "data": _data(rec)})
        elif kind == "cycle.end":
            yield Step(wall, cycle, t, "event", {"kind": "log", "name": "cycle.end", "data": _data(rec)})
    if pending is not None:
        yield Step(pending[2], pending[0], pending[1], "marking", {"places": mk.current()})


def _data(rec: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in rec.items() if k not in _META}


class Publisher:
    """Publishes replay steps as the controller of ``cell_id`` would (its latest-state keys,
    ``ctl/events`` with history, its liveliness token). Close it when done."""

    def __init__(self, session: zenoh.Session, cell_id: str) -> None:
        self.keys = CellKeys(cell_id)
        self._state = StatePublisher(session, self.keys.ctl_state, ControllerState)
        self._marking = StatePublisher(session, self.keys.ctl_marking, Marking)
        self._events = StatePublisher(session, self.keys.ctl_events, Event, history=EVENTS_HISTORY)
        self._token = declare_token(session, self.keys.alive_controller)
        self._seq = {"state": 0, "marking": 0, "event": 0}

    def put(self, step: Step) -> None:
        """Publish one step."""
        self._seq[step.kind] += 1
        seq = self._seq[step.kind]
        if step.kind == "state":
            self._state.put(ControllerState(t=step.t, seq=seq, **step.payload))
        elif step.kind == "marking":
            self._marking.put(Marking(t=step.t, seq=seq, places={k: tuple(v) for k, v in step.payload["places"].items()}))
        else:
            self._events.put(Event(t=step.t, seq=seq, **step.payload))

    def close(self) -> None:
        """Undeclare everything (the monitor then shows the replay as gone)."""
        self._token.undeclare()
        for pub in (self._state, self._marking, self._events):
            pub.close()


def pace(steps: Iterable[Step], speed: float, sink: Callable[[Step], None],
         sleep: Callable[[float], None] = time.sleep) -> int:
    """Hand each step to ``sink`` at its recorded wall time divided by ``speed``
    (``speed <= 0``: as fast as possible); return how many steps."""
    n = 0
    start_wall: float | None = None
    start_mono = time.monotonic()
    for step in steps:
        if speed > 0:
            if start_wall is None:
                start_wall = step.wall
            due = start_mono + (step.wall - start_wall) / speed
            left = due - time.monotonic()
            if left > 0:
                sleep(left)
        sink(step)
        n += 1
    return n
