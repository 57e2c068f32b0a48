"""Liveliness: a token per driver and per controller, and a watcher for monitors.

A token disappears when its holder undeclares it, closes its session, or dies (the peer sees
the TCP connection drop within milliseconds; a silent network partition takes the Zenoh lease,
10 s by default).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

log = logging.getLogger(__name__)

OnChange = Callable[[str, bool], None]


def declare_token(session: zenoh.Session, key: str) -> zenoh.LivelinessToken:
    """Declare a liveliness token (e.g. ``CellKeys.alive_driver("sim")``); undeclare to leave."""
    return session.liveliness().declare_token(key)


class LivelinessWatcher:
    """Tracks the tokens matching ``key_expr``; calls ``on_change(key, alive)`` on each change.

    Tokens already present when the watcher starts are reported too (``alive=True``).
    """

    def __init__(
        self, session: zenoh.Session, key_expr: str, on_change: OnChange | None = None
    ) -> None:
        self.key_expr = key_expr
        self._on_change = on_change
        self._alive: set[str] = set()
        self._cond = threading.Condition()
        self._sub = session.liveliness().declare_subscriber(
            key_expr, zenoh.handlers.Callback(self._on_sample), history=True
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            if alive == (key in self._alive):
                return
            if alive:
                self._alive.add(key)
            else:
                self._alive.discard(key)
            self._cond.notify_all()
        if self._on_change is not None:
            try:
                self._on_change(key, alive)
            except Exception:
                log.exception("%s: liveliness callback failed", key)

    @property
    def alive(self) -> frozenset[str]:
        """The keys of the tokens present now."""
        with self._cond:
            return frozenset(self._alive)

    def is_alive(self, key: str) -> bool:
        """Whether the token ``key`` is present now."""
        with self._cond:
            return key in self._alive

    def wait(self, key: str, alive: bool = True, timeout: float = 1.0) -> bool:
        """Wait until token ``key`` is (or is no longer) present; False on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while (key in self._alive) != alive:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        """Undeclare the liveliness subscriber."""
        self._sub.undeclare()

    def __enter__(self) -> LivelinessWatcher:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
