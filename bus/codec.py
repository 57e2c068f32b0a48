"""Wire encodings: strict JSON for commands and state, a compact binary frame for streams.

JSON messages are one object ``{"msg": <type>, "v": <schema version>, ...fields}``.
Binary messages start with a 4-byte header ``b"PC"``, type id (u8), schema version (u8),
followed by little-endian fields (see ``docs/protocol.md``).
"""

from __future__ import annotations

import dataclasses
import json
import struct
from collections.abc import Mapping
from typing import Any, ClassVar, Self, TypeVar

import zenoh

from bus.errors import MessageError
from bus.schema import Record

JSON_ENCODING = zenoh.Encoding.APPLICATION_JSON
BINARY_ENCODING = zenoh.Encoding.APPLICATION_OCTET_STREAM
MAGIC = b"PC"
HEADER = struct.Struct("<2sBB")
JSON_MAX_BYTES = 1 << 20
BINARY_MAX_BYTES = 64 << 20

Bytesish = bytes | bytearray | memoryview | zenoh.ZBytes

M = TypeVar("M", bound="Message")


def as_bytes(data: Any) -> bytes:
    """The raw bytes of a payload (``bytes``, ``bytearray``, ``memoryview`` or ``ZBytes``)."""
    if isinstance(data, bytes):
        return data
    if isinstance(data, (bytearray, memoryview)):
        return bytes(data)
    if isinstance(data, zenoh.ZBytes):
        return data.to_bytes()
    if data is None:
        raise MessageError("payload: missing (empty query or sample)")
    raise MessageError(f"payload: must be bytes, got {type(data).__name__}")


def _reject_constant(name: str) -> Any:
    raise MessageError(f"payload: {name} is not allowed in JSON")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise MessageError(f"{k}: duplicate field")
        out[k] = v
    return out


def parse_json(data: Any) -> dict[str, Any]:
    """Strictly parse a JSON object: UTF-8, size-limited, no NaN/Infinity, no duplicate keys."""
    raw = as_bytes(data)
    if len(raw) > JSON_MAX_BYTES:
        raise MessageError(f"payload: larger than {JSON_MAX_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise MessageError("payload: not UTF-8 text") from None
    try:
        obj = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise MessageError(f"payload: invalid JSON ({exc.msg} at char {exc.pos})") from None
    except RecursionError:
        raise MessageError("payload: JSON nested too deeply") from None
    if not isinstance(obj, dict):
        raise MessageError(f"payload: must be a JSON object, got {type(obj).__name__}")
    return obj


def dump_json(obj: Mapping[str, Any]) -> bytes:
    """Compact JSON bytes (NaN never allowed)."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")


class Message(Record):
    """Base of every bus message: a validated frozen dataclass with a wire encoding."""

    TYPE: ClassVar[str]
    VERSION: ClassVar[int] = 1
    ENCODING: ClassVar[zenoh.Encoding]

    def encode(self) -> bytes:
        """The wire bytes of this message."""
        raise NotImplementedError

    @classmethod
    def decode(cls, data: Any) -> Self:
        """Decode and validate; raise :class:`MessageError` ``"<field>: reason"``."""
        raise NotImplementedError


class JsonMessage(Message):
    """A message encoded as one JSON object with a ``msg`` type name and ``v`` version."""

    ENCODING = JSON_ENCODING

    def encode(self) -> bytes:
        data = dump_json({"msg": self.TYPE, "v": self.VERSION, **self.to_dict()})
        if len(data) > JSON_MAX_BYTES:  # the receiver would refuse it: fail at the sender
            raise MessageError(
                f"payload: {self.TYPE} encodes to {len(data)} bytes, over {JSON_MAX_BYTES}"
            )
        return data

    @classmethod
    def decode(cls, data: Any) -> Self:
        obj = parse_json(data)
        check_envelope(obj, cls)
        return cls.from_dict({k: v for k, v in obj.items() if k not in ("msg", "v")})


def check_envelope(obj: Mapping[str, Any], cls: type[Message]) -> None:
    """Check ``msg`` and ``v`` of a JSON object against a message class."""
    msg = obj.get("msg")
    if msg is None:
        raise MessageError("msg: missing required field (the message type)")
    if msg != cls.TYPE:
        raise MessageError(f"msg: expected {cls.TYPE!r}, got {_short(msg)}")
    _check_version(obj.get("v"), cls)


def _check_version(v: Any, cls: type[Message]) -> None:
    if v is None:
        raise MessageError("v: missing required field (the schema version)")
    if isinstance(v, bool) or not isinstance(v, int):
        raise MessageError(f"v: must be an integer, got {type(v).__name__}")
    if v != cls.VERSION:
        raise MessageError(
            f"v: {cls.TYPE} schema version {v} is not supported (this side speaks {cls.VERSION})"
        )


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class BinaryMessage(Message):
    """A message with a fixed binary header; subclasses pack/unpack their body."""

    ENCODING = BINARY_ENCODING
    TYPE_ID: ClassVar[int]

    def encode(self) -> bytes:
        return HEADER.pack(MAGIC, self.TYPE_ID, self.VERSION) + self._pack()

    def _pack(self) -> bytes:
        raise NotImplementedError

    @classmethod
    def decode(cls, data: Any) -> Self:
        raw = as_bytes(data)
        if len(raw) > BINARY_MAX_BYTES:
            raise MessageError(f"payload: larger than {BINARY_MAX_BYTES} bytes")
        check_header(raw, cls)
        return cls._unpack(memoryview(raw)[HEADER.size :])

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        raise NotImplementedError


def check_header(raw: bytes, cls: type[BinaryMessage]) -> None:
    """Check the 4-byte binary header against a message class."""
    if len(raw) < HEADER.size:
        raise MessageError(f"payload: {len(raw)} bytes, shorter than the 4-byte header")
    magic, type_id, version = HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise MessageError(
            f"payload: bad magic {magic!r} (expected {MAGIC!r}); not a petricell frame"
        )
    if type_id != cls.TYPE_ID:
        name = BINARY_TYPES.get(type_id)
        got = f"{type_id} ({name.TYPE})" if name else str(type_id)
        raise MessageError(f"payload: type id {got}, expected {cls.TYPE_ID} ({cls.TYPE})")
    if version != cls.VERSION:
        raise MessageError(
            f"v: {cls.TYPE} schema version {version} is not supported "
            f"(this side speaks {cls.VERSION})"
        )


def unpack(fmt: struct.Struct, body: memoryview, offset: int, what: str) -> tuple[Any, ...]:
    """``struct.unpack_from`` with a one-line length error naming ``what``."""
    if len(body) < offset + fmt.size:
        raise MessageError(f"payload: {what} truncated ({len(body)} body bytes)")
    return fmt.unpack_from(body, offset)


BINARY_TYPES: dict[int, type[BinaryMessage]] = {}
JSON_TYPES: dict[str, type[JsonMessage]] = {}


def register(cls: type[M]) -> type[M]:
    """Class decorator: make a message type known to :func:`decode_any`."""
    if issubclass(cls, BinaryMessage):
        if cls.TYPE_ID in BINARY_TYPES:
            raise RuntimeError(f"binary type id {cls.TYPE_ID} registered twice")
        BINARY_TYPES[cls.TYPE_ID] = cls
    elif issubclass(cls, JsonMessage):
        if cls.TYPE in JSON_TYPES:
            raise RuntimeError(f"message type {cls.TYPE} registered twice")
        JSON_TYPES[cls.TYPE] = cls
    return cls


def decode_any(data: Any, allowed: tuple[type[Message], ...] | None = None) -> Message:
    """Decode any registered message (or one of ``allowed``), dispatching on its type."""
    raw = as_bytes(data)
    if raw[:2] == MAGIC:
        if len(raw) < HEADER.size:
            raise MessageError(f"payload: {len(raw)} bytes, shorter than the 4-byte header")
        cls: type[Message] | None = BINARY_TYPES.get(raw[2])
        if cls is None:
            raise MessageError(f"payload: unknown binary type id {raw[2]}")
        if allowed is not None and cls not in allowed:
            raise MessageError(f"msg: {cls.TYPE} not accepted here (expected {_names(allowed)})")
        return cls.decode(raw)
    try:
        obj = parse_json(raw)
    except MessageError as exc:
        if "not UTF-8" in str(exc):
            raise MessageError(
                "payload: not a petricell message (no binary 'PC' magic, not UTF-8 JSON)"
            ) from None
        raise
    msg = obj.get("msg")
    if msg is None:
        raise MessageError("msg: missing required field (the message type)")
    cls = JSON_TYPES.get(msg) if isinstance(msg, str) else None
    if cls is None or (allowed is not None and cls not in allowed):
        expected = _names(allowed) if allowed is not None else "a petricell message"
        raise MessageError(f"msg: unknown message type {_short(msg)} (expected {expected})")
    check_envelope(obj, cls)
    return cls.from_dict({k: v for k, v in obj.items() if k not in ("msg", "v")})


def spoken() -> dict[str, int]:
    """Every message type this side speaks and its schema version (for ``hw.info.messages``)."""
    types = [*JSON_TYPES.values(), *BINARY_TYPES.values()]
    return {cls.TYPE: cls.VERSION for cls in sorted(types, key=lambda c: c.TYPE)}


def incompatible(messages: Mapping[str, int], needed: tuple[str, ...] | None = None) -> list[str]:
    """One line per message of ``needed`` (default: all of ``messages``) that the other side
    speaks at another schema version than this side, or not at all."""
    ours = spoken()
    problems = []
    for name in needed if needed is not None else tuple(messages):
        if name not in ours:
            problems.append(f"{name}: unknown to this side")
        elif name not in messages:
            problems.append(f"{name}: not spoken by the other side")
        elif messages[name] != ours[name]:
            problems.append(
                f"{name}: the other side speaks v{messages[name]}, this side v{ours[name]}"
            )
    return problems


def _names(classes: tuple[type[Message], ...]) -> str:
    return ", ".join(c.TYPE for c in classes)


def replace(msg: M, **changes: Any) -> M:
    """A validated copy of ``msg`` with some fields changed."""
    return dataclasses.replace(msg, **changes)
