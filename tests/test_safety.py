"""Safety, independent of the net: limits per sample, stale sensors, lost drivers."""

from __future__ import annotations

import time

import numpy as np

from controller.safety import Limits, Safety


def make(trips: list) -> Safety:
    return Safety({"wrist": Limits(50.0, 5.0, 0.05), "fixture": Limits(80.0, 8.0, 0.05)},
                  lambda reason, detail: trips.append((reason, detail)), period_s=0.002)


def test_within_limits_passes() -> None:
    trips: list = []
    s = make(trips)
    assert s.check("wrist", np.array([[10.0, 0, 0, 0, 0, 0], [0, 0, -49.0, 1, 1, 1]]))
    assert trips == []


def test_force_beyond_limit_trips_once_until_rearmed() -> None:
    trips: list = []
    s = make(trips)
    batch = np.zeros((10, 6))
    batch[7] = [0, 30, -45, 0, 0, 0]  # |f| = 54 N in one sample of the batch
    assert not s.check("wrist", batch)
    assert not s.check("wrist", batch)
    assert len(trips) == 1 and "wrist: force 54.1 N above 50 N" in trips[0][0]
    s.rearm()
    assert not s.check("wrist", batch)
    assert len(trips) == 2


def test_torque_beyond_limit_trips() -> None:
    trips: list = []
    s = make(trips)
    assert not s.check("fixture", np.array([[0, 0, 0, 0, 9.0, 0]]))
    assert "torque 9.00 Nm above 8 Nm" in trips[0][0]


def test_stale_sensor_trips_within_its_timeout() -> None:
    trips: list = []
    s = make(trips).start()
    try:
        s.watch(True)
        t0 = time.monotonic()
        deadline = t0 + 2.0
        while time.monotonic() < deadline and not trips:
            s.check("wrist", np.zeros((1, 6)))  # the wrist keeps publishing, the fixture is silent
            time.sleep(0.002)  # the wrist's pace, not a synchronisation
        elapsed = time.monotonic() - t0
        assert trips and trips[0][1]["sensor"] == "fixture"
        assert 0.05 <= elapsed < 0.5
    finally:
        s.close()


def test_no_stale_trip_while_not_watching() -> None:
    trips: list = []
    s = make(trips).start()
    try:
        time.sleep(0.15)  # a negative: three stale timeouts pass, and nothing may trip
        assert trips == []
    finally:
        s.close()


def test_driver_lost_trips() -> None:
    trips: list = []
    make(trips).driver_lost("sim")
    assert "driver 'sim' is gone" in trips[0][0]
