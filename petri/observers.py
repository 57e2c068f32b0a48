"""Observers: how monitors and event logs watch an engine without it knowing them.

Subclass :class:`Observer` and override what you need; pass instances to
``Engine(..., observers=[...])`` or :meth:`~petri.engine.Engine.add_observer`. Callbacks run
synchronously in the engine's thread, after the change they report, and must not call back
into the engine except :meth:`~petri.engine.Engine.post` (and ``ActionRun.finish``). An
observer that raises is reported to the others' ``on_fault`` and otherwise ignored, so a
broken monitor never stops a run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from petri.records import ActionRun, Event


@dataclass(frozen=True)
class Firing:
    """One firing: which transition of which net instance, when, on which event."""

    time: float
    path: str  #: instance path: the root net id, then ``/place`` per subnet level
    transition: str
    event: str | None  #: type of the event it fired on, if any
    consumed: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  #: place -> token data
    produced: dict[str, list[dict[str, Any]]] = field(default_factory=dict)


@dataclass(frozen=True)
class Fault:
    """Something failed without stopping the run: a guard, binding or action parameter that
    raised (the transition did not fire), an action that failed to start, an observer."""

    time: float
    kind: str  #: ``guard``, ``binding``, ``params``, ``action``, ``observer``
    path: str
    element: str  #: transition or place id (or observer class name)
    message: str


class Observer:
    """Base class with do-nothing callbacks."""

    def on_event(self, event: Event, receptive: int) -> None:
        """An event was taken from the queue; ``receptive`` transitions may fire on it
        (0: it is dropped)."""

    def on_fire(self, firing: Firing) -> None:
        """A transition fired."""

    def on_marking(self, path: str, marking: dict[str, int]) -> None:
        """The marking of instance ``path`` changed (token counts of non-empty places)."""

    def on_action_start(self, run: ActionRun) -> None:
        """A place started an action for an arriving token."""

    def on_action_cancel(self, run: ActionRun) -> None:
        """A running action was cancelled because its token left (or the net ended)."""

    def on_subnet_start(self, path: str, net: str) -> None:
        """A subnet instance started at ``path``."""

    def on_subnet_cancel(self, path: str) -> None:
        """A subnet instance was cancelled before reaching an outcome."""

    def on_outcome(self, path: str, outcome: str) -> None:
        """Instance ``path`` reached a final place (for the root: the run ends)."""

    def on_fault(self, fault: Fault) -> None:
        """Something failed safe (see :class:`Fault`)."""


class Recorder(Observer):
    """Keeps everything it sees in lists: the event log of tests and short runs."""

    def __init__(self) -> None:
        self.events: list[tuple[str, int]] = []
        self.firings: list[Firing] = []
        self.markings: list[tuple[str, dict[str, int]]] = []
        self.started: list[ActionRun] = []
        self.cancelled: list[ActionRun] = []
        self.subnets: list[tuple[str, str]] = []
        self.outcomes: list[tuple[str, str]] = []
        self.faults: list[Fault] = []

    def on_event(self, event: Event, receptive: int) -> None:
        self.events.append((event.type, receptive))

    def on_fire(self, firing: Firing) -> None:
        self.firings.append(firing)

    def on_marking(self, path: str, marking: dict[str, int]) -> None:
        self.markings.append((path, marking))

    def on_action_start(self, run: ActionRun) -> None:
        self.started.append(run)

    def on_action_cancel(self, run: ActionRun) -> None:
        self.cancelled.append(run)

    def on_subnet_start(self, path: str, net: str) -> None:
        self.subnets.append((path, net))

    def on_outcome(self, path: str, outcome: str) -> None:
        self.outcomes.append((path, outcome))

    def on_fault(self, fault: Fault) -> None:
        self.faults.append(fault)

    @property
    def fired(self) -> list[str]:
        """Ids of the fired transitions, in order."""
        return [f.transition for f in self.firings]
