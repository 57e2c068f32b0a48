"""The controller's lifecycle, a :mod:`transitions` state machine.

::

    idle -> starting -> running <-> paused -> stopping -> done
                 \\________\\___________\\________\\___> faulted (from anywhere)
                          running <-> teaching (an operator demonstrates: cell teach)

A fault the net handles returns to ``running`` (``recover``); one it does not handle ends the
cycle, and the next cycle goes through ``starting`` again (``restart``).
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum

from transitions import Machine, MachineError


class State(StrEnum):
    """Lifecycle states, as published on the bus."""

    IDLE = "idle"
    STARTING = "starting"
    RUNNING = "running"
    PAUSED = "paused"
    TEACHING = "teaching"
    STOPPING = "stopping"
    DONE = "done"
    FAULTED = "faulted"


_TRANSITIONS = [
    {"trigger": "start", "source": State.IDLE, "dest": State.STARTING},
    {"trigger": "started", "source": State.STARTING, "dest": State.RUNNING},
    {"trigger": "pause", "source": State.RUNNING, "dest": State.PAUSED},
    {"trigger": "resume", "source": State.PAUSED, "dest": State.RUNNING},
    {"trigger": "teach", "source": State.RUNNING, "dest": State.TEACHING},
    {"trigger": "taught", "source": State.TEACHING, "dest": State.RUNNING},
    {"trigger": "stop", "source": [State.STARTING, State.RUNNING, State.PAUSED, State.TEACHING, State.FAULTED],
     "dest": State.STOPPING},
    {"trigger": "finished", "source": State.STOPPING, "dest": State.DONE},
    {"trigger": "fault", "source": "*", "dest": State.FAULTED},
    {"trigger": "recover", "source": State.FAULTED, "dest": State.RUNNING},
    {"trigger": "restart", "source": [State.FAULTED, State.RUNNING, State.TEACHING], "dest": State.STARTING},
]


class LifecycleError(Exception):
    """A trigger that the current state does not allow (e.g. ``resume`` while running)."""


class Lifecycle:
    """The controller's lifecycle. Triggers are methods: ``start()``, ``pause()``, ...

    ``apply("pause", reason)`` fires a trigger by name. ``on_change(old, new, reason)`` is called after every state change, so the run log can
    fsync and the bus can publish it.
    """

    TRIGGERS = ("start", "started", "pause", "resume", "teach", "taught", "stop", "finished", "fault",
                "recover", "restart")

    def __init__(self, on_change: Callable[[State, State, str], None] | None = None) -> None:
        self.state: State = State.IDLE
        self.reason = ""
        self._on_change = on_change
        self._machine = Machine(
            model=self,
            states=list(State),
            initial=State.IDLE,
            transitions=_TRANSITIONS,
            auto_transitions=False,
            # "fault" from faulted re-enters faulted; that is a no-op, not a change to report
            after_state_change=self._changed,
            before_state_change=self._remember,
        )
        self._previous = State.IDLE

    def _remember(self, reason: str = "") -> None:
        self._previous = self.state

    def _changed(self, reason: str = "") -> None:
        self.reason = reason
        if self._on_change is not None and self._previous != self.state:
            self._on_change(self._previous, self.state, reason)

    def apply(self, name: str, reason: str = "") -> None:
        """Fire the lifecycle trigger ``name``; raise :class:`LifecycleError` if not allowed."""
        if name not in self.TRIGGERS:
            raise LifecycleError(f"unknown lifecycle trigger {name!r}")
        try:
            getattr(self, name)(reason)
        except MachineError as exc:
            raise LifecycleError(f"cannot {name} while {self.state}") from exc

    def allows(self, name: str) -> bool:
        """Whether trigger ``name`` is allowed in the current state."""
        return name in self.TRIGGERS and bool(self._machine.get_triggers(self.state).count(name))
