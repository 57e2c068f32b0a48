"""Insecure by exception: a cell without ``bus.security`` stays on this machine.

Without keys, anyone who reaches a cell's Zenoh port can command it (pause, swap, estop) and
forge its sensor streams. The shipped cells listen on loopback only; ``cell run`` refuses to
listen anywhere else without ``bus.security`` unless told ``--allow-insecure-listen``.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Mapping
from typing import Any

from controller.cellschema.bus import DEFAULT_ENDPOINT, parse_endpoint

_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe", "vsock")


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` can only be reached from this machine (loopback or a local socket)."""
    proto, host, _port = parse_endpoint(endpoint)
    if proto in _LOCAL_PROTOCOLS:
        return True
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def listen_endpoints(bus: Mapping[str, Any], endpoint: str | None = None) -> list[str]:
    """Where the processes ``cell run`` starts listen: ``bus.listen``, else the endpoint the
    driver listens on (``--endpoint`` or ``bus.endpoint``)."""
    if endpoint:
        return [endpoint]
    listen = bus.get("listen")
    if listen:
        return [listen] if isinstance(listen, str) else list(listen)
    return [str(bus.get("endpoint", DEFAULT_ENDPOINT))]


def insecure_listen(bus: Mapping[str, Any], endpoint: str | None = None) -> str | None:
    """Why this ``bus:`` block is unsafe to run (it listens beyond loopback with no
    ``security``), or ``None``."""
    if bus.get("security"):
        return None
    wide = [ep for ep in listen_endpoints(bus, endpoint) if not is_loopback(ep)]
    if not wide:
        return None
    return (f"listens on {', '.join(wide)} without bus.security: anyone who reaches it could "
            "command the cell and forge its sensors (cell keys init KEYDIR, then --keys KEYDIR; "
            "or --allow-insecure-listen)")
