"""Messages shared by every key: replies (ack/error) and the controller heartbeat."""

# fld() is our dataclass field specifier (it wraps dataclasses.field), not a shared default.
# ruff: noqa: RUF009

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from bus.codec import BinaryMessage, JsonMessage, register, unpack
from bus.errors import MessageError
from bus.schema import Enum, Float, Int, Json, Opt, Str, fld

ERROR_CODES = ("malformed", "rejected", "unsupported", "faulted", "busy", "internal")
"""Error reply codes: ``malformed`` (the command did not decode or validate), ``rejected``
(valid but not acceptable now or beyond this driver's limits), ``unsupported`` (a message this
server does not implement), ``faulted`` (the server is in a fault/estop state), ``busy``,
``internal`` (a bug in the server)."""

PRIMITIVES = ("pick_up", "place", "free_air", "insertion", "extraction", "unknown")
"""Task primitives (seed 003); motion commands may carry one so the sim can label truth."""

ID = Int(0, 2**32 - 1)


@register
@dataclass(frozen=True)
class Ack(JsonMessage):
    """Reply to an accepted command. ``t`` is the server's clock when it accepted it."""

    TYPE: ClassVar[str] = "ack"
    id: int = fld(ID)
    t: float = fld(Float())
    detail: dict[str, Any] = fld(Json(object_only=True), default_factory=dict)


@register
@dataclass(frozen=True)
class ErrorReply(JsonMessage):
    """Reply to a refused command (sent with ``reply_err``); nothing was changed."""

    TYPE: ClassVar[str] = "error"
    code: str = fld(Enum(*ERROR_CODES))
    reason: str = fld(Str(1000))
    id: int | None = fld(Opt(ID), default=None)


_HEARTBEAT = struct.Struct("<Idd")


@register
@dataclass(frozen=True)
class Heartbeat(BinaryMessage):
    """Controller heartbeat: keeps drivers' watchdogs fed and acknowledges stream time.

    ``t_ack``: the driver/sim time (s) up to which the controller has processed samples
    (lock-step); ``wall``: the sender's wall clock (Unix time, s), for latency diagnostics.
    """

    TYPE: ClassVar[str] = "heartbeat"
    TYPE_ID: ClassVar[int] = 3
    seq: int = fld(ID)
    t_ack: float = fld(Float(lo=0.0))
    wall: float = fld(Float(lo=0.0))

    def _pack(self) -> bytes:
        return _HEARTBEAT.pack(self.seq, self.t_ack, self.wall)

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        if len(body) != _HEARTBEAT.size:
            raise_length("heartbeat", _HEARTBEAT.size, len(body))
        return cls(*unpack(_HEARTBEAT, body, 0, "heartbeat"))


def raise_length(what: str, want: int, got: int) -> None:
    """Raise the one-line error for a binary body of the wrong length."""
    raise MessageError(f"payload: {what} body must be {want} bytes, got {got}")
