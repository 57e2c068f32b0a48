"""The state of monitored cells, fed by bus messages; no terminal, no bus, thread-safe.

:class:`CellModel` holds what one cell's controller last said (lifecycle, marking, active
skills, recent events, classifier decisions), whether its controller and drivers hold their
liveliness tokens, and a decimated force-norm history per F/T sensor. :class:`MonitorModel`
holds one per cell id seen. The feed (:mod:`controller.observe.monitor.feed`) calls the ``on_*``
methods from Zenoh threads; the renderer and ``--once --json`` read :meth:`CellModel.snapshot`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np

from bus.messages import ActiveSkills, ControllerState, Event, Marking

#: events kept per cell (the controller's history cache holds 256)
EVENTS_KEPT = 256
#: decisions kept per cell
DECISIONS_KEPT = 32
#: force-norm points kept per sensor (one per F/T batch: 10 ms at the sim's 1 kHz / 10)
FT_POINTS = 400
#: a clock this far (s) behind the newest time seen has restarted (a new cycle's epoch)
CLOCK_RESTART_S = 1.0


class CellModel:
    """What is known of one cell. Every method may be called from any thread."""

    def __init__(self, cell_id: str) -> None:
        self.cell_id = cell_id
        self._lock = threading.Lock()
        self.state: ControllerState | None = None
        self.marking: Marking | None = None
        self.skills: ActiveSkills | None = None
        self.events: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self.decisions: deque[Event] = deque(maxlen=DECISIONS_KEPT)
        self.controller_alive: bool | None = None  # None: never seen
        self.drivers: dict[str, bool] = {}
        self.ft: dict[str, deque[tuple[float, float]]] = {}
        self.t = 0.0  # newest controller/driver clock time seen
        self.gone_wall: float | None = None
        self.comebacks = 0
        self.updated_wall = 0.0

    # -- inputs ----------------------------------------------------------------------------

    def _advance(self, t: float) -> None:
        # the driver clock restarts with each cycle (a sim reset): a time far behind is the
        # new epoch; a little behind is a message that crossed another on its way
        if t >= self.t or t < self.t - CLOCK_RESTART_S:
            self.t = t

    def _seen(self, t: float) -> None:
        self._advance(float(t))
        self.updated_wall = time.time()

    def on_state(self, msg: ControllerState) -> None:
        """A ``ctl.state`` message."""
        with self._lock:
            self.state = msg
            self._seen(msg.t)

    def on_marking(self, msg: Marking) -> None:
        """A ``ctl.marking`` message."""
        with self._lock:
            self.marking = msg
            self._seen(msg.t)

    def on_skills(self, msg: ActiveSkills) -> None:
        """A ``ctl.skills`` message."""
        with self._lock:
            self.skills = msg
            self._seen(msg.t)

    def on_event(self, msg: Event) -> None:
        """A ``ctl.event`` message (history first, then live)."""
        with self._lock:
            # a controller that restarted counts from 1 again; the same controller's history
            # and live streams can overlap by a message at the join: drop exact repeats
            if any(e.seq == msg.seq and e.t == msg.t and e.kind == msg.kind for e in list(self.events)[-8:]):
                return
            self.events.append(msg)
            if msg.kind == "decision":
                self.decisions.append(msg)
            self._seen(msg.t)

    def on_wrench(self, sensor: str, t: np.ndarray, wrench: np.ndarray) -> None:
        """An F/T batch: its mean force norm becomes one point of the sensor's history."""
        norm = float(np.linalg.norm(np.asarray(wrench)[:, :3], axis=1).mean())
        with self._lock:
            hist = self.ft.get(sensor)
            if hist is None:
                hist = self.ft[sensor] = deque(maxlen=FT_POINTS)
            hist.append((float(t[-1]), norm))
            # the driver clock, but not updated_wall: that says when the controller last spoke
            self._advance(float(t[-1]))

    def on_alive(self, role: str, name: str, alive: bool) -> None:
        """A liveliness token appeared or disappeared (``role``: controller or driver)."""
        with self._lock:
            if role == "controller":
                if alive and self.controller_alive is False:
                    self.comebacks += 1
                self.controller_alive = alive
                self.gone_wall = None if alive else time.time()
            else:
                self.drivers[name] = alive
            self.updated_wall = time.time()

    # -- reading ---------------------------------------------------------------------------

    @property
    def gone(self) -> bool:
        """Whether the controller's token disappeared (and has not come back)."""
        return self.controller_alive is False

    def has_state(self) -> bool:
        """Whether any ``ctl.state`` arrived."""
        return self.state is not None

    def snapshot(self, events: int = 20) -> dict[str, Any]:
        """A JSON-ready picture of the cell: ``lifecycle``, ``marking`` (place -> tokens),
        ``active_skills`` (with ``elapsed_s`` on the cell's clock), ``last_events`` (newest
        last), ``decisions``, ``ft`` (sensor -> latest force norm), ``alive``, ``drivers``."""
        with self._lock:
            st = self.state
            skills = []
            for s in self.skills.skills if self.skills is not None else ():
                skills.append({"place": s.place, "skill": s.skill, "arm": s.arm,
                               "started_t": s.started_t, "elapsed_s": round(max(0.0, self.t - s.started_t), 3),
                               "params": s.params})
            return {
                "cell": self.cell_id,
                "alive": self.controller_alive,
                "drivers": dict(sorted(self.drivers.items())),
                "lifecycle": st.lifecycle if st else None,
                "net": st.net if st else None,
                "cycle": st.cycle if st else None,
                "reason": st.reason if st else None,
                "t": self.t,
                "marking": {p: list(toks) for p, toks in (self.marking.places.items() if self.marking else ())},
                "active_skills": skills,
                "last_events": [_event_json(e) for e in list(self.events)[-events:]] if events else [],
                "decisions": [
                    {"t": e.t, "transition": e.name, "classifier": e.data.get("classifier"),
                     "label": e.data.get("label"), "confidence": e.data.get("confidence")}
                    for e in self.decisions
                ],
                "ft": {s: round(h[-1][1], 3) for s, h in sorted(self.ft.items()) if h},
            }

    def force_history(self, sensor: str) -> list[float]:
        """The sensor's force-norm points, oldest first."""
        with self._lock:
            return [v for _, v in self.ft.get(sensor, ())]

    def sensors(self) -> list[str]:
        """The F/T sensors seen."""
        with self._lock:
            return sorted(self.ft)


def _event_json(e: Event) -> dict[str, Any]:
    return {"t": e.t, "seq": e.seq, "kind": e.kind, "name": e.name, "data": e.data}


class MonitorModel:
    """Every cell seen, by id; cells appear when any of their messages or tokens arrives."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._cells: dict[str, CellModel] = {}

    def cell(self, cell_id: str) -> CellModel:
        """The model of ``cell_id`` (created on first use)."""
        with self._lock:
            model = self._cells.get(cell_id)
            if model is None:
                model = self._cells[cell_id] = CellModel(cell_id)
            return model

    def get(self, cell_id: str) -> CellModel | None:
        """The model of ``cell_id`` if seen."""
        with self._lock:
            return self._cells.get(cell_id)

    def cells(self) -> list[CellModel]:
        """Every cell seen, sorted by id."""
        with self._lock:
            return [self._cells[k] for k in sorted(self._cells)]
