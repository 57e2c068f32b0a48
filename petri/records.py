"""Run-time records the engine hands to its host: queued events and running actions.

They live apart from :mod:`petri.engine` so that the modules describing what a host provides
(:mod:`petri.env`) and what observers receive (:mod:`petri.observers`) can name them without
importing the engine, which imports both of them.

A record points back at where it belongs through a *target*: the engine's instance of a net,
a place index and the token. The instance is the engine's own business; here it only needs a
``path`` and the place ids of its compiled net (:class:`_Instance`), and an action run needs
an engine that takes events (:class:`_Poster`).
"""

from __future__ import annotations

from typing import Any, Protocol


class _PlaceIds(Protocol):
    place_ids: list[str]


class _Instance(Protocol):
    path: str
    cnet: _PlaceIds


class _Poster(Protocol):
    def _post_event(self, event: Event) -> bool: ...


#: (net instance, place index, token) a targeted event or an action run belongs to
Target = tuple[_Instance, int, Any]


class Event:
    """An event in the queue: a type and a payload (``event`` in expressions)."""

    __slots__ = ("_target", "data", "time", "type")

    def __init__(
        self,
        type: str,
        data: dict[str, Any] | None = None,
        time: float = 0.0,
        target: Target | None = None,
    ) -> None:
        self.type = type
        self.data = data if data is not None else {}
        self.time = time
        self._target = target

    @property
    def place(self) -> str | None:
        """The place a targeted event (action or subnet completion) is for."""
        if self._target is None:
            return None
        inst, p, _tok = self._target
        return inst.cnet.place_ids[p]

    @property
    def path(self) -> str | None:
        """The instance path a targeted event is for."""
        return self._target[0].path if self._target is not None else None

    def __repr__(self) -> str:
        where = f" -> {self.path}:{self.place}" if self._target else ""
        return f"Event({self.type!r}, {self.data!r}{where})"


class ActionRun:
    """One running action: what the host's ``start`` receives and later finishes.

    The host calls :meth:`finish` (from any thread) when the activity completes; this posts a
    targeted event of type ``event_type`` that only transitions consuming (or reading) this
    place react to. After a cancel, ``finish`` does nothing and returns False.
    """

    __slots__ = ("_engine", "_target", "action", "active", "handle", "params", "path", "place", "started", "token")

    def __init__(
        self,
        engine: _Poster,
        target: Target,
        action: str,
        params: dict[str, Any],
        started: float,
    ) -> None:
        inst, p, tok = target
        self._engine = engine
        self._target = target
        self.path = inst.path  #: instance path of the net the place belongs to
        self.place = inst.cnet.place_ids[p]  #: place id
        self.action = action  #: action name
        self.params = params  #: parameters, ``=expr`` ones evaluated against the token
        self.token = tok.data  #: the arriving token's data
        self.started = started  #: clock time it started
        self.active = True  #: False once finished or cancelled
        #: free for the host to keep its own handle (a thread, a Zenoh query...)
        self.handle: Any = None

    def finish(self, event_type: str, data: dict[str, Any] | None = None) -> bool:
        """Report completion as event ``event_type`` with ``data``; thread-safe."""
        if not self.active:
            return False
        self.active = False
        return self._engine._post_event(Event(event_type, data, target=self._target))

    def __repr__(self) -> str:
        return f"ActionRun({self.action!r} at {self.path}:{self.place}, active={self.active})"
