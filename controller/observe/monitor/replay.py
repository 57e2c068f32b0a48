"""Replaying a recorded run: the steps, and re-publishing them.

:func:`replay_steps` turns the run log (``events.jsonl``) into the messages the controller
published during the run: a ``ctl.state`` per lifecycle change, a ``ctl.marking`` at each
cycle start and after the firings of each driver time (the controller publishes once per
tick), and a ``ctl.event`` per event (hardware commands, which the controller logs but does
not publish, are left out). :func:`recording_steps` adds what only the run's recording
(``run.mcap``) holds: the running skills and every F/T batch. :func:`merge` interleaves both
by wall time; :class:`Publisher` puts them on the bus under a replay cell id, paced by those
wall times, so that ``cell monitor`` shows the run as if live, sparklines included.
"""

from __future__ import annotations

import bisect
import heapq
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from bus import qos
from bus.keys import CellKeys
from bus.liveliness import declare_token
from bus.messages import ActiveSkills, ControllerState, Event, Marking, WrenchBatch
from bus.messages.ctl import EVENT_KINDS, LIFECYCLE
from bus.pubsub import EVENTS_HISTORY, StatePublisher
from bus.pubsub import Publisher as StreamPublisher
from petri.model import Net

_META = ("seq", "wall", "t", "type", "name", "cycle")


@dataclass(frozen=True)
class Step:
    """One message to re-publish: ``kind`` is ``state``, ``marking``, ``event`` (from the run
    log), ``skills`` or ``ft`` (from the recording; ``ft``'s payload: ``sensor`` and the
    batch's sample ``rows``)."""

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
        from controller.observe.netpicture import marking_at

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


def recording_steps(path: Path, events: Sequence[Mapping[str, Any]] = ()) -> Iterator[Step]:
    """The skills and F/T steps of the recording ``path``, each sensor's in log-time order (a
    batch's step is made when its last sample is read: sort by ``wall`` to interleave sensors
    exactly); each F/T step is one bus batch as the driver sent it. ``events`` (the run log)
    gives each step its cycle."""
    from controller.observe.recording.reader import read_messages

    starts = [(float(r.get("wall", 0.0) or 0.0), int(r.get("cycle", 0))) for r in events if r.get("type") == "cycle"]
    walls = [w for w, _ in starts]

    def cycle_at(wall: float) -> int:
        i = bisect.bisect_right(walls, wall) - 1
        return starts[i][1] if i >= 0 else 0

    open_batch: dict[str, list[dict[str, Any]]] = {}  # sensor -> rows of the batch being read
    last_ns: dict[str, int] = {}

    def flush(sensor: str) -> Step:
        rows = open_batch.pop(sensor)
        wall = last_ns[sensor] / 1e9
        return Step(wall, cycle_at(wall), float(rows[-1]["t"]), "ft", {"sensor": sensor, "rows": rows})

    for m in read_messages(path, None):
        if m.topic.startswith("/ft/"):
            sensor = m.topic[4:]
            rows = open_batch.get(sensor)
            if rows is not None and rows[-1].get("seq") != m.data.get("seq"):
                yield flush(sensor)
            open_batch.setdefault(sensor, []).append(m.data)
            last_ns[sensor] = m.log_ns
        elif m.topic == "/ctl/skills":
            wall = m.log_ns / 1e9
            yield Step(wall, cycle_at(wall), float(m.data.get("t", 0.0)), "skills",
                       {"skills": m.data.get("skills", [])})
    for sensor in list(open_batch):
        yield flush(sensor)


def merge(*streams: Iterable[Step]) -> Iterator[Step]:
    """Steps of several sorted streams in wall-time order (ties: the earlier stream first)."""
    return heapq.merge(*streams, key=lambda s: s.wall)


class Publisher:
    """Publishes replay steps as the controller of ``cell_id`` would (its latest-state keys,
    ``ctl/events`` with history, its liveliness token) and, for ``sensors``, as its driver
    published the F/T streams. Close it when done."""

    def __init__(self, session: zenoh.Session, cell_id: str, sensors: Iterable[str] = ()) -> None:
        self.keys = CellKeys(cell_id)
        self._state = StatePublisher(session, self.keys.ctl_state, ControllerState)
        self._marking = StatePublisher(session, self.keys.ctl_marking, Marking)
        self._events = StatePublisher(session, self.keys.ctl_events, Event, history=EVENTS_HISTORY)
        self._skills = StatePublisher(session, self.keys.ctl_skills, ActiveSkills)
        # declared up front: a publisher declared mid-replay loses its first batches while
        # the network learns of it. Blocking, unlike a live driver's: a replay at full speed
        # bursts, and it has no deadline to keep but every batch to deliver
        self._ft = {s: StreamPublisher(session, self.keys.ft(s), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP)
                    for s in sensors}
        self._session = session
        self._token = declare_token(session, self.keys.alive_controller)
        self._seq = {"state": 0, "marking": 0, "event": 0, "skills": 0, "ft": 0}

    def put(self, step: Step) -> None:
        """Publish one step."""
        self._seq[step.kind] += 1
        seq = self._seq[step.kind]
        if step.kind == "state":
            self._state.put(ControllerState(t=step.t, seq=seq, **step.payload))
        elif step.kind == "marking":
            self._marking.put(Marking(t=step.t, seq=seq, places={k: tuple(v) for k, v in step.payload["places"].items()}))
        elif step.kind == "skills":
            self._skills.put(ActiveSkills.from_dict({"t": step.t, "seq": seq, "skills": step.payload["skills"]}))
        elif step.kind == "ft":
            from controller.observe.recording.topics import batch_of

            sensor = step.payload["sensor"]
            pub = self._ft.get(sensor)
            if pub is None:
                pub = self._ft[sensor] = StreamPublisher(self._session, self.keys.ft(sensor), WrenchBatch)
            pub.put(batch_of(step.payload["rows"]))
        else:
            self._events.put(Event(t=step.t, seq=seq, **step.payload))

    def close(self) -> None:
        """Undeclare everything (the monitor then shows the replay as gone)."""
        self._token.undeclare()
        for pub in (self._state, self._marking, self._events, self._skills, *self._ft.values()):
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
