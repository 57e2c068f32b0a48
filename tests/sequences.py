"""Synthetic labelled F/T series with known states, for the sequence-model tests.

An insertion-like course: no contact (near zero force), chamfer crossing (rising Fz, lateral
force), insertion (steady friction), full insertion (large Fz), each a regime of its own force
level and noise, with random durations per series. ``rate_hz`` sets the sample rate; the same
``seed`` at two rates gives the same course in time.
"""

from __future__ import annotations

import numpy as np

STATES = ("NC", "CC", "I", "FI")
#: per state: mean wrench (fx, fy, fz, mx, my, mz) and noise sd
LEVELS = {
    "NC": (np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.3),
    "CC": (np.array([4.0, -3.0, -12.0, 0.4, 0.5, 0.0]), 1.5),
    "I": (np.array([1.0, 1.0, -6.0, 0.1, 0.1, 0.05]), 0.6),
    "FI": (np.array([0.5, 0.5, -30.0, 0.05, 0.05, 0.0]), 1.0),
}


def insertion(seed: int, rate_hz: float = 500.0, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """One series ``(T, 6)`` and its labels ``(T,)`` (strings); durations ~0.5-1.2 s per state."""
    rng = np.random.default_rng(seed)
    durations = rng.uniform(0.5, 1.2, size=len(STATES)) * scale
    edges = np.concatenate([[0.0], np.cumsum(durations)])
    t = np.arange(0.0, edges[-1], 1.0 / rate_hz)
    k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(STATES) - 1)
    means = np.stack([LEVELS[s][0] for s in STATES])[k]
    sds = np.array([LEVELS[s][1] for s in STATES])[k]
    # noise that is white at 1 kHz-ish but the same course at any rate: a smooth wobble plus white
    wobble = np.sin(2 * np.pi * rng.uniform(0.5, 2.0) * t + rng.uniform(0, 6.3))[:, None]
    x = means * (1.0 + 0.1 * wobble) + rng.normal(size=(len(t), 6)) * sds[:, None] * np.array([1, 1, 1, 0.1, 0.1, 0.1])
    return x, np.array(STATES)[k]


def campaign(seeds: range | list[int], rate_hz: float = 500.0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Series and labels for each seed."""
    pairs = [insertion(s, rate_hz) for s in seeds]
    return [p[0] for p in pairs], [p[1] for p in pairs]


PRIMITIVES = ("free_air", "insert", "extract", "place")
#: per primitive: velocity (vx, vy, vz) in m/s and wrench (fx..mz) means
_PRIM = {
    "free_air": (np.array([0.15, -0.1, 0.05]), np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])),
    "insert": (np.array([0.0, 0.0, -0.03]), np.array([3.0, -2.0, -25.0, 0.4, 0.3, 0.0])),
    "extract": (np.array([0.0, 0.0, 0.04]), np.array([-2.0, 2.0, 12.0, -0.3, -0.2, 0.0])),
    "place": (np.array([0.0, 0.0, -0.005]), np.array([0.0, 0.0, -40.0, 0.0, 0.0, 0.1])),
}


def demonstration(seed: int, rate_hz: float = 200.0, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A demonstration ``(T, 9)`` (velocity then wrench) of ``n`` random primitives of 1-2.5 s,
    each with its operator's speed and noise; labels ``(T,)``."""
    rng = np.random.default_rng(seed)
    order = rng.choice(PRIMITIVES, size=n)
    parts, labels = [], []
    speed = rng.uniform(0.7, 1.3)
    for p in order:
        k = max(2, int(rng.uniform(1.0, 2.5) * rate_hz))
        v, w = _PRIM[str(p)]
        x = np.hstack([np.tile(v * speed, (k, 1)), np.tile(w, (k, 1))])
        x += rng.normal(size=x.shape) * np.r_[0.01, 0.01, 0.01, 1.0, 1.0, 1.5, 0.05, 0.05, 0.02]
        parts.append(x)
        labels += [str(p)] * k
    return np.vstack(parts), np.array(labels)
