"""The latest F/T readings of every sensor, with a short history.

The controller feeds each :class:`bus.messages.WrenchBatch` in; skills and guards read
``latest(sensor)`` and ``window(sensor, seconds)``. A ring buffer per sensor keeps the last
few seconds so that "wait until the force settles" needs no extra subscription.
"""

from __future__ import annotations

import numpy as np


class SensorHistory:
    """A ring buffer of ``(t, wrench)`` samples of one sensor."""

    def __init__(self, capacity: int) -> None:
        self.t = np.zeros(capacity)
        self.wrench = np.zeros((capacity, 6))
        self.capacity = capacity
        self.count = 0  #: samples ever added
        self.last_t = -np.inf

    def extend(self, t: np.ndarray, wrench: np.ndarray) -> None:
        n = len(t)
        if n >= self.capacity:
            t, wrench, n = t[-self.capacity :], wrench[-self.capacity :], self.capacity
        start = self.count % self.capacity
        first = min(n, self.capacity - start)
        self.t[start : start + first] = t[:first]
        self.wrench[start : start + first] = wrench[:first]
        if first < n:
            self.t[: n - first] = t[first:]
            self.wrench[: n - first] = wrench[first:]
        self.count += n
        self.last_t = float(t[-1])

    def latest(self) -> np.ndarray | None:
        if self.count == 0:
            return None
        return self.wrench[(self.count - 1) % self.capacity].copy()

    def window(self, seconds: float) -> np.ndarray:
        """The samples of the last ``seconds`` (oldest first), shape (n, 6).

        Samples arrive in time order, so each of the ring's two segments is sorted: a binary
        search finds the window's start without reordering the whole buffer.
        """
        if self.count == 0:
            return np.zeros((0, 6))
        cut = self.last_t - seconds + 1e-12
        if self.count < self.capacity:
            n = self.count
            return self.wrench[int(np.searchsorted(self.t[:n], cut)):n]
        end = self.count % self.capacity  # the oldest sample; the newest is just before it
        newer_t = self.t[:end]
        if end and newer_t[0] < cut:
            return self.wrench[int(np.searchsorted(newer_t, cut)):end]
        j = end + int(np.searchsorted(self.t[end:], cut))
        return np.concatenate((self.wrench[j:], self.wrench[:end])) if end else self.wrench[j:]


class Readings:
    """Latest readings of the cell's F/T sensors (tared, sensor frame; see protocol §5)."""

    def __init__(self, sensors: list[str], history_s: float = 4.0, rate_hz: float = 1000.0) -> None:
        self.sensors = list(sensors)
        cap = max(16, int(history_s * rate_hz))
        self._hist = {name: SensorHistory(cap) for name in self.sensors}

    def clear(self) -> None:
        """Forget every sample (the driver clock restarted)."""
        cap = next(iter(self._hist.values())).capacity if self._hist else 16
        self._hist = {name: SensorHistory(cap) for name in self.sensors}

    def add(self, sensor: str, t: np.ndarray, wrench: np.ndarray) -> None:
        """Append a batch of samples of ``sensor``."""
        self._hist[sensor].extend(t, wrench)

    def has(self, sensor: str) -> bool:
        return sensor in self._hist

    def latest(self, sensor: str) -> np.ndarray:
        """The newest wrench of ``sensor`` (zeros before the first sample)."""
        w = self._hist[sensor].latest()
        return np.zeros(6) if w is None else w

    def last_time(self, sensor: str) -> float:
        """Time of the newest sample of ``sensor`` (-inf before the first)."""
        return self._hist[sensor].last_t

    def window(self, sensor: str, seconds: float) -> np.ndarray:
        """Samples of ``sensor`` over the last ``seconds``, shape (n, 6)."""
        return self._hist[sensor].window(seconds)

    def mean(self, sensor: str, seconds: float) -> np.ndarray:
        """Mean wrench of ``sensor`` over the last ``seconds``."""
        w = self.window(sensor, seconds)
        return w.mean(axis=0) if len(w) else self.latest(sensor)

    def force(self, sensor: str) -> float:
        """Force magnitude |f| of the newest sample (seed 002, eq. 6)."""
        w = self.latest(sensor)
        return float(np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]))
