"""The F/T ring buffers skills and guards read."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from skills.readings import Readings, SensorHistory


@settings(max_examples=60, deadline=None)
@given(capacity=st.integers(2, 40), batches=st.lists(st.integers(1, 15), min_size=1, max_size=30),
       seconds=st.sampled_from([0.0, 0.002, 0.007, 0.02, 1.0]), seed=st.integers(0, 1000))
def test_window_matches_a_brute_force_reference(capacity: int, batches: list[int], seconds: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = SensorHistory(capacity)
    ts: list[float] = []
    ws: list[np.ndarray] = []
    t = 0.0
    for n in batches:
        bt = t + 0.001 * np.arange(1, n + 1)
        t = float(bt[-1])
        bw = rng.normal(size=(n, 6))
        h.extend(bt, bw)
        ts += list(bt)
        ws += list(bw)
    keep_t, keep_w = np.array(ts[-capacity:]), np.array(ws[-capacity:])
    expected = keep_w[keep_t >= t - seconds + 1e-12]
    got = h.window(seconds)
    assert got.shape == expected.shape
    assert np.allclose(got, expected)
    assert np.allclose(h.latest(), ws[-1])


def test_readings_latest_mean_force_and_clear() -> None:
    r = Readings(["wrist", "fixture"], history_s=0.1, rate_hz=1000)
    assert r.force("wrist") == 0.0 and r.last_time("wrist") == -np.inf
    r.add("wrist", np.array([0.001, 0.002]), np.array([[3.0, 4.0, 0, 0, 0, 0], [0, 0, 5.0, 0, 0, 0]]))
    assert r.force("wrist") == 5.0
    assert np.allclose(r.mean("wrist", 0.01), [1.5, 2.0, 2.5, 0, 0, 0])
    r.clear()
    assert r.force("wrist") == 0.0 and len(r.window("wrist", 1.0)) == 0
