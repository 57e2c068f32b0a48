"""The bus side of the monitor: subscriptions that feed a :class:`MonitorModel`.

Reads only: the latest-state keys with history (a monitor that joins late gets the current
state at once), ``ctl/events`` with its 256-event history, the F/T streams and the liveliness
tokens of one cell or of every cell (``'*'``). It declares no publisher, no queryable and no
token, and sends no query but the history requests of the advanced subscribers.
"""

from __future__ import annotations

import time
from typing import Any

import zenoh

from bus.errors import BusKeyError
from bus.keys import PREFIX, CellKeys, cell_of, parse_alive_key
from bus.liveliness import LivelinessWatcher
from bus.messages import ActiveSkills, ControllerState, Event, Marking, WrenchBatch
from bus.pubsub import EVENTS_HISTORY, Subscription, subscribe, subscribe_state
from controller.observe.monitor.model import MonitorModel

ALL = "*"


class MonitorFeed:
    """Subscribes for ``cell`` (a cell id, or ``'*'`` for every cell) and fills ``model``.

    Close it (or use it as a context manager) before closing the session.
    """

    def __init__(self, session: zenoh.Session, cell: str = ALL, model: MonitorModel | None = None,
                 *, ft: bool = True) -> None:
        if cell != ALL:
            CellKeys(cell)  # validates the id: a bad one is a BusKeyError, never a wider key
        self.cell = cell
        self.model = model or MonitorModel()
        base = f"{PREFIX}/{cell}"
        self._subs: list[Subscription] = [
            subscribe_state(session, f"{base}/ctl/state", ControllerState, self._route("on_state")),
            subscribe_state(session, f"{base}/ctl/marking", Marking, self._route("on_marking")),
            subscribe_state(session, f"{base}/ctl/skills", ActiveSkills, self._route("on_skills")),
            subscribe_state(session, f"{base}/ctl/events", Event, self._route("on_event"),
                            history=EVENTS_HISTORY),
        ]
        if ft:
            self._subs.append(subscribe(session, f"{base}/hw/ft/*/wrench", WrenchBatch, self._on_wrench))
        self._alive = LivelinessWatcher(session, f"{base}/alive/**", self._on_alive)

    def _route(self, method: str) -> Any:
        def on_msg(key: str, msg: Any) -> None:
            try:
                cell = cell_of(key)
            except BusKeyError:
                return
            getattr(self.model.cell(cell), method)(msg)
        return on_msg

    def _on_wrench(self, key: str, msg: WrenchBatch) -> None:
        parts = key.split("/")
        try:
            cell = cell_of(key)
        except BusKeyError:
            return
        if len(parts) == 7:  # petricell/v1/<cell>/hw/ft/<sensor>/wrench
            self.model.cell(cell).on_wrench(parts[5], msg.t, msg.wrench)

    def _on_alive(self, key: str, alive: bool) -> None:
        try:
            k = parse_alive_key(key)
        except BusKeyError:
            return
        self.model.cell(k.cell_id).on_alive(k.role, k.name, alive)

    def wait_for_controller(self, cell: str, timeout: float) -> bool:
        """Wait until ``cell``'s controller token is present and its ``ctl.state`` arrived."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.model.get(cell)
            if m is not None and m.controller_alive and m.has_state():
                return True
            time.sleep(0.01)
        return False

    def wait_for_any(self, timeout: float) -> bool:
        """Wait until some cell's controller is present and has said its state."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(m.controller_alive and m.has_state() for m in self.model.cells()):
                return True
            time.sleep(0.01)
        return False

    def settle(self, quiet_s: float = 0.3, limit_s: float = 2.0) -> None:
        """Wait until no message arrived for ``quiet_s`` (history replies come in a burst),
        at most ``limit_s``."""
        deadline = time.monotonic() + limit_s
        while time.monotonic() < deadline:
            newest = max((m.updated_wall for m in self.model.cells()), default=0.0)
            if time.time() - newest >= quiet_s:
                return
            time.sleep(0.02)

    def close(self) -> None:
        """Undeclare every subscription."""
        for sub in self._subs:
            sub.close()
        self._alive.close()

    def __enter__(self) -> MonitorFeed:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
