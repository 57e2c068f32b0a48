"""Timing rules shared by drivers and the controller: the watchdog and sim lock-step.

* :class:`Watchdog` (every driver): no command and no heartbeat for ``timeout_s`` -> hold.
  Measured on the sim clock in lock-step mode, on the wall (monotonic) clock otherwise.
* :class:`LockstepGate` (the sim): while a controller's liveliness token is present and the
  sim is not ``--realtime``, the sim never steps past ``t_ack + lookahead_s``, where ``t_ack``
  is the latest time the controller acknowledged in a :class:`Heartbeat`.
* :class:`HeartbeatSender` (the controller): acknowledges processed sim time every
  ``period_s`` of sim time, and repeats the last heartbeat every ``resend_s`` of wall time so
  a lost sample never deadlocks the pair and a real driver's watchdog stays fed.
"""

from __future__ import annotations

import itertools
import threading
import time

import zenoh

from bus import qos
from bus.keys import CellKeys
from bus.messages.common import Heartbeat
from bus.pubsub import Publisher

WATCHDOG_S = 0.1
LOOKAHEAD_S = 0.02
HEARTBEAT_PERIOD_S = 0.01
HEARTBEAT_RESEND_S = 0.02


class Watchdog:
    """Expires ``timeout_s`` after the last :meth:`feed` (and before the first one)."""

    def __init__(self, timeout_s: float = WATCHDOG_S) -> None:
        if timeout_s <= 0:
            raise ValueError("timeout_s must be > 0")
        self.timeout_s = timeout_s
        self._last: float | None = None

    def feed(self, now: float) -> None:
        """A valid command or a heartbeat arrived at ``now`` (driver clock, s)."""
        if self._last is None or now > self._last:
            self._last = now

    def expired(self, now: float) -> bool:
        """True if the arm must hold: nothing fed it within ``timeout_s`` before ``now``."""
        # 1 ns slack: 1.1 - 1.0 is 0.10000000000000009 in float64, which is not a timeout.
        return self._last is None or now - self._last > self.timeout_s + 1e-9

    def reset(self) -> None:
        """Forget the last feed (e.g. after a sim reset, whose clock restarts)."""
        self._last = None


class LockstepGate:
    """The sim's side of lock-step: how far sim time may advance.

    Call :meth:`controller_present` from a liveliness watcher on ``alive/controller``,
    :meth:`on_heartbeat` for every heartbeat, and :meth:`wait_for` before each step batch.
    In ``realtime`` mode the gate never blocks.
    """

    def __init__(self, lookahead_s: float = LOOKAHEAD_S, *, realtime: bool = False) -> None:
        if lookahead_s <= 0:
            raise ValueError("lookahead_s must be > 0 (at least one heartbeat period)")
        self.lookahead_s = lookahead_s
        self.realtime = realtime
        self._present = False
        self._t_ack = 0.0
        self._reached = 0.0  # the furthest sim time allowed since the last restart
        self._cond = threading.Condition()

    @property
    def active(self) -> bool:
        """Lock-step is on: a controller is connected and the sim is not real-time."""
        with self._cond:
            return self._present and not self.realtime

    def controller_present(self, present: bool, now: float) -> None:
        """The controller token appeared/disappeared at sim time ``now``."""
        with self._cond:
            if present and not self._present:
                # Until its first heartbeat the controller gets `lookahead`; a heartbeat that
                # overtook the token (they travel on different keys) is kept.
                self._t_ack = max(self._t_ack, now)
            self._present = present
            self._cond.notify_all()

    def on_heartbeat(self, hb: Heartbeat) -> bool:
        """Record an acknowledgement (never moves backwards); False if it is stale.

        A heartbeat acknowledging a time the sim has not reached since its last
        :meth:`restart` was sent before a reset (the controller's resend thread can race the
        reset reply): it is ignored, and the caller should not feed its watchdog with it.
        """
        with self._cond:
            if not self.realtime and hb.t_ack > self._reached + 1e-9:
                return False
            if hb.t_ack > self._t_ack:
                self._t_ack = hb.t_ack
                self._cond.notify_all()
            return True

    def restart(self, now: float = 0.0) -> None:
        """The sim clock restarted (reset): acknowledged time restarts with it."""
        with self._cond:
            self._t_ack = now
            self._reached = now
            self._cond.notify_all()

    @property
    def reached(self) -> float:
        """The furthest sim time allowed since the last restart (what a controller can at most
        have acknowledged)."""
        with self._cond:
            return self._reached

    def limit(self) -> float | None:
        """The sim time not to step past, or None when free-running."""
        with self._cond:
            if not self._present or self.realtime:
                return None
            return self._t_ack + self.lookahead_s

    def wait_for(self, t_next: float, timeout: float | None = None) -> bool:
        """Block until stepping to ``t_next`` is allowed; False if ``timeout`` s passed first."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while (
                self._present
                and not self.realtime
                and t_next > self._t_ack + self.lookahead_s + 1e-12
            ):
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(left)
            self._reached = max(self._reached, t_next)
            return True


class HeartbeatSender:
    """The controller's heartbeat: call :meth:`processed` as samples are consumed.

    A heartbeat goes out when acknowledged time advanced by ``period_s`` and, from a
    background thread started by :meth:`start`, at least every ``resend_s`` of wall time.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: CellKeys,
        *,
        period_s: float = HEARTBEAT_PERIOD_S,
        resend_s: float = HEARTBEAT_RESEND_S,
    ) -> None:
        self.period_s = period_s
        self.resend_s = resend_s
        self._pub = Publisher(session, keys.ctl_heartbeat, Heartbeat, qos_profile=qos.HEARTBEAT)
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self._t_ack = 0.0
        self._sent_t: float | None = None
        self._sent_wall = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def t_ack(self) -> float:
        """The latest acknowledged time."""
        return self._t_ack

    def processed(self, t: float) -> None:
        """Everything up to driver/sim time ``t`` has been processed."""
        with self._lock:
            if t > self._t_ack:
                self._t_ack = t
            due = self._sent_t is None or self._t_ack - self._sent_t >= self.period_s - 1e-12
        if due:
            self.beat()

    def beat(self) -> None:
        """Send a heartbeat now with the latest acknowledged time."""
        with self._lock:
            hb = Heartbeat(seq=next(self._seq) % 2**32, t_ack=self._t_ack, wall=time.time())
            self._sent_t, self._sent_wall = self._t_ack, time.monotonic()
            self._pub.put(hb)

    def restart(self, t: float = 0.0) -> None:
        """The driver clock restarted (sim reset): acknowledge from ``t`` again."""
        with self._lock:
            self._t_ack, self._sent_t = t, None

    def _run(self) -> None:
        while not self._stop.wait(self.resend_s / 2):
            if time.monotonic() - self._sent_wall >= self.resend_s:
                self.beat()

    def start(self) -> HeartbeatSender:
        """Start the wall-clock resend thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="heartbeat", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread and undeclare the publisher."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._pub.close()

    def __enter__(self) -> HeartbeatSender:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
