"""Clocks for the engine: virtual time for tests and simulation, wall time for live runs.

With a :class:`VirtualClock` the engine jumps straight to the next timer when it has nothing
else to do, so a 30 s timeout fires in microseconds of CPU; with a :class:`WallClock` it
waits for the timer (or for an event posted from another thread).
"""

from __future__ import annotations

import threading
import time


class VirtualClock:
    """Simulated time, advanced only by the engine (or the test) when idle."""

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    def now(self) -> float:
        """The current simulated time, in seconds."""
        return self._now

    def advance_to(self, t: float) -> None:
        """Move time forward to ``t`` (never backwards)."""
        if t > self._now:
            self._now = t

    def advance(self, dt: float) -> None:
        """Move time forward by ``dt`` seconds."""
        self.advance_to(self._now + dt)

    def wait(self, cond: threading.Condition, timeout: float | None) -> None:
        """Virtual time does not wait: advance by ``timeout`` (an idle engine's next timer)."""
        if timeout is not None:
            self.advance(timeout)


class WallClock:
    """Monotonic real time, in seconds since the clock was created."""

    virtual = False

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        """Seconds since this clock was created."""
        return time.monotonic() - self._t0

    def wait(self, cond: threading.Condition, timeout: float | None) -> None:
        """Block on ``cond`` (held by the caller) until notified or ``timeout`` elapses."""
        cond.wait(timeout)


Clock = VirtualClock | WallClock
