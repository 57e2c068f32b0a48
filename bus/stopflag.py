"""A stop request that a signal handler can make.

A handler that calls ``threading.Event.set()`` can deadlock the process: Python runs
handlers in the main thread between bytecodes, so the handler may interrupt the main thread
while it holds that Event's own (non-reentrant) lock, inside ``set``, ``wait`` or ``clear``,
and then wait for it forever; a handler is interrupted by the next signal the same way.
Seen live (faulthandler stack of a sim orphaned by its parent's SIGKILL): the stop handler,
inside ``Event.set()``, was interrupted by another signal, whose handler called ``set()`` again
and waited for good for the lock the first one held. :class:`StopFlag` takes no lock: ``set``
writes one byte to a pipe, which wakes every :meth:`StopFlag.wait` at once.
"""

from __future__ import annotations

import contextlib
import os
import select
import time


class StopFlag:
    """Set once, never cleared; the parts of ``threading.Event`` a stop request needs."""

    def __init__(self) -> None:
        self._set = False
        self._r, self._w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)

    def set(self) -> None:
        """Request the stop; safe in a signal handler and from any thread."""
        if self._set:
            return
        self._set = True
        # a full or closed pipe changes nothing: the flag is what is read
        with contextlib.suppress(OSError):
            os.write(self._w, b"\0")

    def is_set(self) -> bool:
        """Whether the stop was requested."""
        return self._set

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the stop is requested or ``timeout`` s passed; returns :meth:`is_set`."""
        if self._set:
            return True
        try:
            select.select([self._r], [], [], timeout)
        except (OSError, ValueError):  # closed under us: still honour the timeout
            if timeout is not None:
                time.sleep(timeout)
        return self._set

    def close(self) -> None:
        """Release the pipe (also done when the flag is collected)."""
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._r = self._w = -1

    def __del__(self) -> None:
        if getattr(self, "_r", -1) >= 0:
            self.close()
