"""Safety, independent of the net: limits on every sample, stale sensors, lost drivers.

:class:`Safety` checks each F/T batch as it arrives (before anything else looks at it) and a
watchdog thread checks, on the wall clock, that every sensor keeps publishing. A violation
calls ``on_trip(reason, detail)`` once; the controller then stops every arm at once and goes
to ``faulted``. ``rearm()`` (at the start of a cycle) allows the next trip.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Limits:
    """Limits of one sensor."""

    force_n: float
    torque_nm: float
    stale_s: float


class Safety:
    """Per-sample limit checks and a stale-sensor watchdog.

    ``limits`` maps each sensor to its :class:`Limits`. The watchdog only runs while
    :meth:`watch` is on (a sensor is not expected to publish while the driver resets).
    """

    def __init__(
        self,
        limits: Mapping[str, Limits],
        on_trip: Callable[[str, dict[str, Any]], None],
        period_s: float = 0.005,
    ) -> None:
        self.limits = dict(limits)
        self._on_trip = on_trip
        self._period = period_s
        self._last_seen: dict[str, float] = {}
        self._tripped = False
        self._watching = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def tripped(self) -> bool:
        return self._tripped

    def rearm(self) -> None:
        """Allow the next trip (a new cycle)."""
        with self._lock:
            self._tripped = False

    def watch(self, on: bool) -> None:
        """Start or stop expecting samples; switching on restarts every sensor's timer."""
        with self._lock:
            now = time.monotonic()
            self._last_seen = {s: now for s in self.limits}
            self._watching = on

    def check(self, sensor: str, wrench: np.ndarray) -> bool:
        """Check a batch ``(n, 6)`` of ``sensor``; True if it is within limits."""
        lim = self.limits.get(sensor)
        self._last_seen[sensor] = time.monotonic()
        if lim is None or len(wrench) == 0:
            return True
        if len(wrench) == 1:  # one sample per message (a real driver at 1 kHz): skip numpy's overhead
            fx, fy, fz, tx, ty, tz = wrench[0].tolist()
            if fx * fx + fy * fy + fz * fz <= lim.force_n**2 and tx * tx + ty * ty + tz * tz <= lim.torque_nm**2:
                return True
        f2 = np.einsum("ij,ij->i", wrench[:, :3], wrench[:, :3])
        t2 = np.einsum("ij,ij->i", wrench[:, 3:], wrench[:, 3:])
        if f2.max() <= lim.force_n**2 and t2.max() <= lim.torque_nm**2:
            return True
        i = int(np.argmax(np.maximum(f2 / lim.force_n**2, t2 / lim.torque_nm**2)))
        f, t = float(np.sqrt(f2[i])), float(np.sqrt(t2[i]))
        what = (f"force {f:.1f} N above {lim.force_n:g} N" if f > lim.force_n
                else f"torque {t:.2f} Nm above {lim.torque_nm:g} Nm")
        self._trip(f"{sensor}: {what}", {"sensor": sensor, "force_n": f, "torque_nm": t})
        return False

    def driver_lost(self, driver: str) -> None:
        """The driver's liveliness token went away."""
        self._trip(f"driver {driver!r} is gone (liveliness lost)", {"driver": driver})

    def _trip(self, reason: str, detail: dict[str, Any]) -> None:
        with self._lock:
            if self._tripped:
                return
            self._tripped = True
        self._on_trip(reason, detail)

    # -- stale-sensor watchdog ------------------------------------------------------------------

    def start(self) -> Safety:
        """Start the watchdog thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="safety-watchdog", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            if not self._watching or self._tripped:
                continue
            now = time.monotonic()
            for sensor, lim in self.limits.items():
                silent = now - self._last_seen.get(sensor, now)
                if silent > lim.stale_s:
                    self._trip(f"{sensor}: no sample for {silent * 1e3:.0f} ms (limit {lim.stale_s * 1e3:.0f} ms)",
                               {"sensor": sensor, "silent_s": silent})
                    break
