"""Commands over Zenoh queries: a validating server and a client with ack/error replies.

Server side (a driver, the sim, the controller)::

    server = CommandServer(session, keys.arm_cmd("left"), ARM_COMMANDS, handle)

``handle(cmd)`` runs only for commands that decoded and validated; it returns ``None``
(reply: :class:`Ack`), a ``dict`` (reply: :class:`Ack` with that ``detail``) or, for commands
whose class names a ``REPLY`` type, an instance of it; it raises
:class:`~bus.errors.CommandRejected` to refuse. A malformed query gets an error reply
(``malformed``) naming the field, and the handler is not called.

Client side (skills, the controller, a monitor)::

    client = CommandClient(session, keys.arm_cmd("left"))
    ack = client.call(Stop(id=0))            # raises CommandError / BusTimeout
    client.send(Stop(id=0), on_reply=print)  # non-blocking, for the hot path

Lock-step (docs/protocol.md 10, item 5): a controller passes ``t_ack=`` its acknowledged driver time
when it sends an arm command; it travels as the query's attachment (:func:`t_ack_attachment`)
and a server built with ``info=True`` hands it to its handler (:class:`CommandInfo`). Zenoh
orders neither a query against a publication nor the reverse, so a heartbeat sent before a
command may reach the driver after it: the driver times the command by what the controller
knew when it sent it, not by what the driver had heard when the command arrived.
"""

from __future__ import annotations

import itertools
import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from bus import qos
from bus.codec import JsonMessage, Message, as_bytes, decode_any, parse_json, replace
from bus.errors import BusError, BusTimeout, CommandError, CommandRejected, MessageError
from bus.guarded import Guarded
from bus.messages.common import ERROR_CODES, Ack, ErrorReply
from bus.messages.hw import Command

log = logging.getLogger(__name__)

Handler = Callable[[Any], "Message | dict[str, Any] | None"]
Reply = Message | CommandError | BusTimeout

DEFAULT_TIMEOUT_S = 1.0

_T_ACK_TAG = b"petricell.t_ack:"
_T_ACK = struct.Struct("<d")


def t_ack_attachment(t_ack: float) -> bytes:
    """The attachment that carries a controller's acknowledged driver time with a command."""
    return _T_ACK_TAG + _T_ACK.pack(float(t_ack))


@dataclass(frozen=True)
class CommandInfo:
    """What came with a command besides its payload: ``t_ack``, the sender's acknowledged
    driver time (None if it sent none)."""

    t_ack: float | None = None

    @classmethod
    def of(cls, attachment: bytes | None) -> CommandInfo:
        """From a query's attachment; :class:`MessageError` if it is there but not ours."""
        if not attachment:
            return cls()
        if len(attachment) != len(_T_ACK_TAG) + _T_ACK.size or not attachment.startswith(_T_ACK_TAG):
            raise MessageError("attachment: not a petricell t_ack attachment")
        (t,) = _T_ACK.unpack_from(attachment, len(_T_ACK_TAG))
        if not math.isfinite(t) or t < 0.0:
            raise MessageError(f"attachment: t_ack must be finite and >= 0, got {t!r}")
        return cls(t_ack=t)


def _peek_id(payload: bytes) -> int | None:
    """The ``id`` of an undecodable command if it can be read, so the error can carry it."""
    try:
        cid = parse_json(payload).get("id")
    except MessageError:
        return None
    return cid if isinstance(cid, int) and not isinstance(cid, bool) and 0 <= cid < 2**32 else None


class CommandServer:
    """A queryable that decodes, validates and dispatches commands, replying ack or error.

    ``accepts``: the :class:`Command` classes this key serves. ``clock``: the server's clock
    for :attr:`Ack.t` (the sim passes its sim clock). The handler runs on a Zenoh callback
    thread, one query at a time per server; it may block briefly (e.g. until the sim loop
    applied a reset) but a blocking handler delays the next command.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        accepts: tuple[type[Command], ...],
        handler: Handler,
        *,
        clock: Callable[[], float] = time.monotonic,
        info: bool = False,
    ) -> None:
        self.key = key
        self.accepts = accepts
        self._handler = handler
        self._clock = clock
        self._info = info  # handler(cmd, CommandInfo) instead of handler(cmd)
        self._lock = threading.Lock()
        self.served = 0
        self.refused = 0
        self._queryable = session.declare_queryable(key, self._on_query, complete=True)

    def _reply_err(self, query: zenoh.Query, code: str, reason: str, cid: int | None) -> None:
        with self._lock:
            self.refused += 1
        if code not in ERROR_CODES:
            reason, code = f"(bad error code {code!r}) {reason}", "internal"
        err = ErrorReply(code=code, reason=reason[:1000], id=cid)
        query.reply_err(err.encode(), encoding=err.ENCODING)

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            self._serve(query)
        except Exception:  # a reply failing (e.g. the client went away) must not kill the thread
            log.exception("%s: failed to reply", self.key)

    def _serve(self, query: zenoh.Query) -> None:
        payload = query.payload
        if payload is None:
            self._reply_err(query, "malformed", "payload: missing (empty query)", None)
            return
        raw = as_bytes(payload)
        try:
            cmd = decode_any(raw, self.accepts)
        except MessageError as exc:
            self._reply_err(query, "malformed", str(exc), _peek_id(raw))
            return
        cid = getattr(cmd, "id", None)
        info: CommandInfo | None = None
        if self._info:
            attachment = query.attachment
            try:
                info = CommandInfo.of(as_bytes(attachment) if attachment is not None else None)
            except MessageError as exc:
                self._reply_err(query, "malformed", str(exc), cid)
                return
        try:
            result = self._handler(cmd) if info is None else self._handler(cmd, info)
        except CommandRejected as exc:
            self._reply_err(query, exc.code, exc.reason, cid)
            return
        except MessageError as exc:
            self._reply_err(query, "rejected", str(exc), cid)
            return
        except Exception as exc:
            log.exception("%s: handler failed on %s", self.key, cmd.TYPE)
            self._reply_err(query, "internal", f"{type(exc).__name__}: {exc}", cid)
            return
        try:
            reply = self._reply_for(cmd, result)
        except MessageError as exc:
            self._reply_err(query, "internal", f"bad reply: {exc}", cid)
            return
        with self._lock:
            self.served += 1
        query.reply(self.key, reply.encode(), encoding=reply.ENCODING)

    def _reply_for(self, cmd: Command, result: Any) -> Message:
        want = type(cmd).REPLY
        if want is not None:
            if not isinstance(result, want):
                raise MessageError(
                    f"handler for {cmd.TYPE} must return {want.TYPE}, got {type(result).__name__}"
                )
            return result
        if result is None:
            return Ack(id=cmd.id, t=self._clock())
        if isinstance(result, Ack):
            return result
        if isinstance(result, dict):
            return Ack(id=cmd.id, t=self._clock(), detail=result)
        raise MessageError(f"handler for {cmd.TYPE} returned {type(result).__name__}")

    def close(self) -> None:
        """Undeclare the queryable."""
        self._queryable.undeclare()

    def __enter__(self) -> CommandServer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _decode_reply(key: str, reply: zenoh.Reply, want: type[Message]) -> Reply:
    if reply.ok is not None:
        try:
            return want.decode(reply.ok.payload)
        except MessageError as exc:
            return CommandError(key, "malformed", f"reply: {exc}")
    err = reply.err
    raw = as_bytes(err.payload) if err is not None else b""
    try:
        e = ErrorReply.decode(raw)
    except MessageError:
        # Zenoh itself reports some failures (e.g. a timeout) as a plain-text error reply.
        text = raw.decode("utf-8", "replace").strip() or "error reply"
        if "timeout" in text.lower():
            return BusTimeout(f"{key}: no reply ({text})")
        return CommandError(key, "internal", text[:300])
    return CommandError(key, e.code, e.reason, e.id)


class CommandClient:
    """Sends commands to one key and returns the typed reply or raises the error.

    Every command gets a fresh ``id`` (from 1) unless it was built with a non-zero one.
    Queries use the command QoS (reliable, ``BLOCK``, ``REAL_TIME``, express).
    """

    _ids = itertools.count(1)  # process-wide, so two clients never reuse an id

    def __init__(
        self, session: zenoh.Session, key: str, *, timeout: float = DEFAULT_TIMEOUT_S
    ) -> None:
        self.key = key
        self.timeout = timeout
        self._session = session
        self._querier = Guarded(session.declare_querier(
            key, target=zenoh.QueryTarget.BEST_MATCHING, timeout=timeout, **qos.COMMAND
        ))

    def _get(self, **kwargs: Any) -> Any:
        # under the lock close() takes: undeclaring mid-get fails in zenoh-python (bus.guarded)
        with self._querier.lock:
            if self._querier.closed:
                raise BusError(f"{self.key}: the command client was closed")
            return self._querier.entity.get(**kwargs)

    def _prepare(self, cmd: JsonMessage) -> tuple[JsonMessage, int | None]:
        cid = getattr(cmd, "id", None)
        if cid == 0:
            cid = next(self._ids) % 2**32 or next(self._ids)
            cmd = replace(cmd, id=cid)
        return cmd, cid

    def with_id(self, cmd: JsonMessage) -> JsonMessage:
        """``cmd`` with a fresh id if it has ``id=0`` (as :meth:`send` would give it), so the
        same command can also travel another way (a halt publication) under the same id."""
        return self._prepare(cmd)[0]

    @staticmethod
    def _reply_type(cmd: JsonMessage) -> type[Message]:
        return getattr(type(cmd), "REPLY", None) or Ack

    def call(self, cmd: JsonMessage, *, timeout: float | None = None, t_ack: float | None = None) -> Any:
        """Send ``cmd`` and wait for its reply (an :class:`Ack` or the command's ``REPLY``);
        ``t_ack``: the sender's acknowledged driver time, in lock-step (see the module doc).

        Raises :class:`CommandError` (the server refused: ``.code``, ``.reason``) or
        :class:`BusTimeout` (no server, or no reply within ``timeout`` s).
        """
        cmd, _ = self._prepare(cmd)
        payload = cmd.encode()
        attachment = t_ack_attachment(t_ack) if t_ack is not None else None
        if timeout is None or timeout == self.timeout:
            replies = self._get(payload=payload, encoding=cmd.ENCODING, attachment=attachment)
        else:
            replies = self._session.get(
                self.key, payload=payload, encoding=cmd.ENCODING, timeout=timeout, attachment=attachment,
                **qos.COMMAND
            )
        want = self._reply_type(cmd)
        for reply in replies:
            result = _decode_reply(self.key, reply, want)
            if isinstance(result, Exception):
                raise result
            return result
        raise BusTimeout(
            f"{self.key}: no reply within {timeout or self.timeout} s (is anything serving it?)"
        )

    def send(self, cmd: JsonMessage, on_reply: Callable[[Reply], None] | None = None, *,
             t_ack: float | None = None) -> int:
        """Send ``cmd`` without waiting; return its id.

        ``on_reply`` (optional) is called once, on a Zenoh thread, with the decoded reply, a
        :class:`CommandError`, or a :class:`BusTimeout` if no reply came. ``t_ack``: as
        :meth:`call`'s.
        """
        cmd, cid = self._prepare(cmd)
        want = self._reply_type(cmd)
        state = {"done": False}
        lock = threading.Lock()

        def deliver(result: Reply) -> None:
            with lock:
                if state["done"]:
                    return
                state["done"] = True
            if on_reply is not None:
                try:
                    on_reply(result)
                except Exception:
                    log.exception("%s: on_reply callback failed", self.key)

        def on_one(reply: zenoh.Reply) -> None:
            deliver(_decode_reply(self.key, reply, want))

        def on_end() -> None:
            deliver(BusTimeout(f"{self.key}: no reply within {self.timeout} s"))

        self._get(
            handler=zenoh.handlers.Callback(on_one, on_end), payload=cmd.encode(), encoding=cmd.ENCODING,
            attachment=t_ack_attachment(t_ack) if t_ack is not None else None,
        )
        return int(cid) if cid is not None else 0

    def close(self) -> None:
        """Undeclare the querier (after a query being sent; idempotent): later calls raise
        :class:`BusError`."""
        self._querier.close()

    def __enter__(self) -> CommandClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
