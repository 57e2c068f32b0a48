"""A Zenoh entity one thread may undeclare while others still use it.

zenoh-python's ``undeclare()`` raises ``RuntimeError: Already borrowed`` when another thread
is inside ``put()`` or ``get()`` on the same object, and leaves it declared (measured: 50 of
50 publishers, 39 of 50 queriers closed mid-use; it failed a CI run of tests/test_skills.py).
A :class:`Guarded` entity takes one lock around each use and around the undeclare; a use after
the close is refused by the owner (see :class:`bus.pubsub.Publisher`, :class:`bus.rpc.CommandClient`).
"""

from __future__ import annotations

import threading
from typing import Any


class Guarded:
    """``entity`` and the lock its users hold while they call it (``with g.lock:``)."""

    __slots__ = ("closed", "entity", "lock")

    def __init__(self, entity: Any) -> None:
        self.entity = entity
        self.lock = threading.Lock()
        self.closed = False

    def put(self, data: bytes) -> None:
        """``entity.put(data)``, unless closed (another thread's shutdown: nothing is sent)."""
        with self.lock:
            if not self.closed:
                self.entity.put(data)

    def close(self) -> None:
        """Undeclare once, after any use in progress (idempotent)."""
        with self.lock:
            if self.closed:
                return
            self.closed = True
            self.entity.undeclare()
