"""The cell file's ``bus:`` block: how a process of the cell opens its Zenoh session.

The keys are those :func:`bus.session.open_session` reads (see docs/protocol.md §1);
endpoints are parsed here (``tcp/host:port``, ``udp/...``, ``unixsock-stream/PATH``, ...), so a
typo is a located error before anything starts.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    field_validator,
)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: Zenoh link protocols addressed as ``host:port``
IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
#: Zenoh link protocols addressed by a path or device name
PATH_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
#: keys the bus options set; passing them through ``zenoh:`` would silently fight them
OWNED_ZENOH_KEYS = ("mode", "listen/endpoints", "connect/endpoints", "scouting/multicast/enabled")

_HOST = re.compile(r"\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+")


def parse_endpoint(text: str) -> tuple[str, str, int | None]:
    """``(protocol, host-or-path, port)`` of a Zenoh endpoint; ``ValueError`` if it is not one.

    The ``?metadata`` and ``#config`` parts Zenoh allows after the address are kept out of
    the address and not checked here (Zenoh checks them when the session opens).
    """
    if not isinstance(text, str) or "/" not in text:
        raise ValueError(f"{text!r} is not an endpoint like {DEFAULT_ENDPOINT!r} (PROTOCOL/ADDRESS)")
    proto, address = text.split("/", 1)
    address = re.split(r"[?#]", address, maxsplit=1)[0]
    if proto in PATH_PROTOCOLS:
        if not address:
            raise ValueError(f"{text!r}: {proto} needs an address after '{proto}/'")
        return proto, address, None
    if proto not in IP_PROTOCOLS:
        known = ", ".join((*IP_PROTOCOLS, *PATH_PROTOCOLS))
        raise ValueError(f"{text!r}: unknown protocol {proto!r} (known: {known})")
    host, sep, port = address.rpartition(":")
    if not sep or not host:
        raise ValueError(f"{text!r}: {proto} needs HOST:PORT, e.g. {DEFAULT_ENDPOINT!r}")
    if not _HOST.fullmatch(host):
        raise ValueError(f"{text!r}: {host!r} is not a host name or address")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{text!r}: port {port!r} must be a number in [0, 65535]")
    return proto, host.strip("[]"), int(port)


def _endpoint(value: str) -> str:
    parse_endpoint(value)
    return value


def _listify(value: Any) -> Any:
    # bus.session takes one endpoint as a plain string too
    return [value] if isinstance(value, str) else value


Endpoint = Annotated[str, Field(strict=True), AfterValidator(_endpoint)]
Endpoints = Annotated[list[Endpoint], BeforeValidator(_listify)]


class SecuritySpec(BaseModel):
    """``bus.security``: the key directory (``cell keys init``) every process of the cell
    opens its session with: mutual TLS as its own identity, the directory's Zenoh ACL."""

    model_config = ConfigDict(extra="forbid")

    keys: Annotated[str, Field(strict=True, min_length=1)]


class BusSpec(BaseModel):
    """The ``bus:`` block; every key optional (see docs/protocol.md §1 for the defaults)."""

    model_config = ConfigDict(extra="forbid")

    mode: Literal["peer", "client", "router"] = "peer"
    endpoint: Endpoint = Field(default=DEFAULT_ENDPOINT, description="the driver listens here, the rest connect")
    listen: Endpoints | None = None
    connect: Endpoints | None = None
    multicast_scouting: StrictBool = False
    security: SecuritySpec | None = None
    #: bytes; Zenoh drops a larger message before buffering it (bus.session's default: 16 MiB)
    max_message_size: Annotated[int, Field(strict=True, ge=1024)] | None = None
    #: any other Zenoh configuration key, passed through (nested mappings become ``a/b/c``)
    zenoh: dict[str, Any] = Field(default_factory=dict)

    @field_validator("zenoh", mode="before")
    @classmethod
    def _zenoh(cls, value: Any) -> Any:
        if value is None:
            return {}
        if isinstance(value, dict):
            for key in _flat_keys("", value):
                if not key or "//" in key:
                    raise ValueError("keys must be non-empty strings")
                if key.strip("/") in OWNED_ZENOH_KEYS:
                    raise ValueError(f"{key}: set it with the bus option instead (mode, listen, connect, multicast_scouting)")
        return value

    def settings(self) -> dict[str, Any]:
        """The keys written in the cell file, as :func:`bus.session.open_session` takes them."""
        return self.model_dump(mode="json", exclude_unset=True, exclude_none=True)

    # ``dict(spec.bus)`` is :meth:`settings` (dict() reads keys() and [] of a mapping)
    def keys(self) -> list[str]:
        """The keys written in the cell file."""
        return list(self.settings())

    def __getitem__(self, key: str) -> Any:
        return self.settings()[key]


def _flat_keys(prefix: str, value: dict[Any, Any]) -> list[str]:
    out: list[str] = []
    for k, v in value.items():
        if not isinstance(k, str) or not k:
            return [""]
        path = f"{prefix}/{k}" if prefix else k
        out += _flat_keys(path, v) if isinstance(v, dict) and v else [path]
    return out
