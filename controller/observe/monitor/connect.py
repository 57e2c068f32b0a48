"""Joining a cell's Zenoh network from a tool (monitor, ``cell ctl``): session and waits."""

from __future__ import annotations

import time

import zenoh

from bus.session import DEFAULT_ENDPOINT, open_session

__all__ = ["DEFAULT_ENDPOINT", "open_tool_session", "wait_for_queryable"]


def open_tool_session(endpoint: str, keys: str | None = None,
                      identity: str | None = None, mode: str = "peer") -> zenoh.Session:
    """A peer session connected to ``endpoint`` (listening on an ephemeral loopback port so
    the cell's other peers reach it); raises :class:`bus.errors.BusConfigError`.

    ``keys``: a key directory (``cell keys init``): the session is on mutual TLS as
    ``identity`` with the cell's ACL (docs/security.md §3). ``mode="client"``: through a
    router (peers behind a Zenoh router are not brokered to each other; clients are routed).
    """
    bus: dict[str, object] = {"endpoint": endpoint, "mode": mode}
    if keys is not None:
        bus["security"] = {"keys": str(keys)}
    return open_session(bus, identity=identity)


def wait_for_queryable(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether a queryable serving ``key`` is known to this session within ``timeout`` s.

    A fresh session learns the other peers' declarations a moment after it opens: a query
    sent before that finds nobody and gets no reply.
    """
    querier = session.declare_querier(key)
    try:
        deadline = time.monotonic() + timeout
        while True:
            if querier.matching_status.matching:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
    finally:
        querier.undeclare()
