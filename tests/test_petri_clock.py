"""Clocks: virtual time moves only when told; wall time is monotonic."""

from __future__ import annotations

import threading
import time

from petri import VirtualClock, WallClock


def test_virtual_clock_moves_forward_only() -> None:
    clock = VirtualClock(5.0)
    assert clock.now() == 5.0
    clock.advance(2.5)
    clock.advance_to(1.0)
    assert clock.now() == 7.5
    clock.wait(threading.Condition(), 0.5)  # waiting is advancing
    assert clock.now() == 8.0


def test_wall_clock_waits_and_can_be_woken() -> None:
    clock = WallClock()
    cond = threading.Condition()
    t0 = clock.now()
    with cond:
        clock.wait(cond, 0.02)
    assert clock.now() - t0 >= 0.015
    waker = threading.Timer(0.02, lambda: (cond.acquire(), cond.notify_all(), cond.release()))
    start = time.monotonic()
    waker.start()
    with cond:
        clock.wait(cond, 5.0)
    waker.join()
    assert time.monotonic() - start < 2.0
