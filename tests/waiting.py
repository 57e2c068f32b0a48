"""Waiting in tests: on a condition, with a deadline, never a fixed sleep.

A fixed ``time.sleep`` either wastes time on a fast machine or is too short on a loaded one
(two cores shared by several test runs); a wait on the condition itself is both quick and
patient, and when it fails it says what it waited for.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

import zenoh

T = TypeVar("T")

POLL_S = 0.01
"""How often a condition is checked again (not a synchronisation: the deadline is)."""


def wait_until(predicate: Callable[[], T], timeout: float, what: str, *, every: float = POLL_S) -> T:
    """Return ``predicate()``'s first truthy value, checked every ``every`` s; raise an
    :class:`AssertionError` naming ``what`` if it is still falsy after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)


def eventually(predicate: Callable[[], object], timeout: float, *, every: float = POLL_S) -> bool:
    """Whether ``predicate()`` became truthy within ``timeout`` s (for ``assert eventually(...)``
    and for callers that go on either way); :func:`wait_until` is the form that names what."""
    try:
        wait_until(predicate, timeout, "a condition", every=every)
    except AssertionError:
        return False
    return True


def subscriber_known(session: zenoh.Session, key: str, timeout: float = 10.0) -> None:
    """Wait until ``session`` knows a subscriber matching ``key`` (its declaration arrived), so
    what is published on ``key`` from now on reaches it."""
    probe = session.declare_publisher(key)
    try:
        wait_until(lambda: probe.matching_status.matching, timeout, f"a subscriber on {key}")
    finally:
        probe.undeclare()


def queryable_known(session: zenoh.Session, key: str, timeout: float = 10.0) -> None:
    """Wait until ``session`` knows a queryable serving ``key``, so a query reaches it."""
    probe = session.declare_querier(key)
    try:
        wait_until(lambda: probe.matching_status.matching, timeout, f"a queryable on {key}")
    finally:
        probe.undeclare()
