"""What the cell runtime talks to: its output ports.

The runtime (:mod:`controller.runtime`) has no Zenoh in it. Everything it sends leaves through
an :class:`Outputs` object: arm commands through one :class:`ArmPort` per arm, and its state
(``state``, ``marking``, ``skills``, ``events``) through :meth:`Outputs.publish`. The bus
adapter (:mod:`controller.busadapter`) implements these on Zenoh; :class:`LocalPorts` keeps
them in memory, for running a cell in-process (tests, offline analysis of a recording).
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from bus.messages import Command

#: the ``ctl`` channels the runtime publishes on
CHANNELS = ("state", "marking", "skills", "events")


class ArmPort(Protocol):
    """Where one arm's commands go: ``send`` returns at once with the command's id and
    reports the driver's reply (a value, or a ``CommandError``/``BusTimeout``) to
    ``on_reply`` later, on any thread; a command that already has an id keeps it. ``halt``
    sends a stop the fastest way the port has (on the bus: a publication, no reply) and returns
    it with its id; the caller then also ``send``s it, for the reply."""

    def send(self, cmd: Command, on_reply: Callable[[Any], None] | None = None) -> int: ...

    def halt(self, cmd: Command) -> Command: ...


class Outputs(Protocol):
    """The runtime's outputs."""

    def arm(self, name: str) -> ArmPort:
        """The port of arm ``name`` (asked once per arm when the runtime is built)."""
        ...

    def publish(self, channel: str, msg: Any) -> None:
        """Publish ``msg`` on ``channel`` (one of :data:`CHANNELS`); must not block."""
        ...


@dataclass(frozen=True)
class SentCommand:
    """A command that left the runtime through :class:`LocalPorts`."""

    arm: str
    id: int
    cmd: Command
    halt: bool = False  #: sent as a halt (a safety stop's fast path)


class LocalArm:
    """An in-process arm port: records every command and accepts it.

    Ids count from 1 per port, so two in-process runs of the same inputs send the same ids.
    ``on_send(sent)`` (if given) sees every command as it is sent, e.g. to answer it.
    """

    def __init__(self, name: str, log: list[SentCommand], lock: threading.Lock,
                 on_send: Callable[[SentCommand], None] | None = None) -> None:
        self.name = name
        self._ids = itertools.count(1)
        self._log = log
        self._lock = lock
        self._on_send = on_send

    def send(self, cmd: Command, on_reply: Callable[[Any], None] | None = None) -> int:
        return self._record(cmd, halt=False)

    def halt(self, cmd: Command) -> Command:
        cid = self._record(cmd, halt=True)
        return replace(cmd, id=cid)

    def _record(self, cmd: Command, *, halt: bool) -> int:
        cid = getattr(cmd, "id", 0) or next(self._ids)
        sent = SentCommand(self.name, cid, cmd, halt)
        with self._lock:
            self._log.append(sent)
        if self._on_send is not None:
            self._on_send(sent)
        return cid


class LocalPorts:
    """Outputs kept in memory: ``commands`` (every arm command, in order) and ``published``
    (per channel, every message in order)."""

    def __init__(self, on_send: Callable[[SentCommand], None] | None = None) -> None:
        self._lock = threading.Lock()
        self.commands: list[SentCommand] = []
        self.published: dict[str, list[Any]] = {c: [] for c in CHANNELS}
        self._arms: dict[str, LocalArm] = {}
        self._on_send = on_send

    def arm(self, name: str) -> LocalArm:
        if name not in self._arms:
            self._arms[name] = LocalArm(name, self.commands, self._lock, self._on_send)
        return self._arms[name]

    def publish(self, channel: str, msg: Any) -> None:
        if channel not in self.published:
            raise ValueError(f"unknown channel {channel!r}; expected one of {CHANNELS}")
        with self._lock:
            self.published[channel].append(msg)

    def events(self, kind: str | None = None) -> list[Any]:
        """The published events (``bus.messages.Event``), of one ``kind`` if given."""
        with self._lock:
            return [e for e in self.published["events"] if kind is None or e.kind == kind]
