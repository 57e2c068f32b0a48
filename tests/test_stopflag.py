"""bus.stopflag: a stop request a signal handler can make without taking a lock."""

from __future__ import annotations

import signal
import threading
import time

from bus.stopflag import StopFlag


def test_wait_times_out_unset_and_returns_at_once_when_set() -> None:
    flag = StopFlag()
    t0 = time.monotonic()
    assert flag.wait(0.05) is False and not flag.is_set()
    assert time.monotonic() - t0 >= 0.04
    flag.set()
    flag.set()  # twice: still set, nothing blocks
    assert flag.is_set() and flag.wait() is True and flag.wait(0) is True


def test_a_set_from_another_thread_wakes_every_waiter() -> None:
    flag = StopFlag()
    woke: list[float] = []

    def waiter() -> None:
        flag.wait(30)
        woke.append(time.monotonic())

    threads = [threading.Thread(target=waiter) for _ in range(3)]
    for t in threads:
        t.start()
    t0 = time.monotonic()
    flag.set()
    for t in threads:
        t.join(10)
    assert len(woke) == 3 and max(woke) - t0 < 5


def test_handlers_interrupting_handlers_and_waits_never_deadlock() -> None:
    """A burst of SIGALRM, each handler setting the flag, while the main thread waits on it
    and sets it itself: a lock inside set() would be taken twice by one thread here."""
    flags = [StopFlag() for _ in range(200)]
    current = [flags[0]]
    calls = [0]

    def handler(_sig: int, _frame: object) -> None:
        calls[0] += 1
        current[0].set()

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, 0.0002, 0.0002)
    try:
        for flag in flags:
            current[0] = flag
            flag.wait(1)
            flag.set()
            assert flag.is_set()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert calls[0] >= len(flags)


def test_a_closed_flag_still_honours_its_timeout() -> None:
    flag = StopFlag()
    flag.close()
    t0 = time.monotonic()
    assert flag.wait(0.05) is False
    assert time.monotonic() - t0 >= 0.04
    flag.set()
    assert flag.is_set()
