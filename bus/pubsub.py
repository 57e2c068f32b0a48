"""Typed publishers and subscribers: streams (hot path) and latest-state keys (late joiners).

Streams (``ft``, ``arm.state``, ``sim.clock``, heartbeats) use plain Zenoh publishers with the
stream QoS. Latest-state keys (``ctl/state``, ``ctl/marking``, ``ctl/skills``, ``ctl/events``)
use a ``zenoh.ext`` advanced publisher with a cache, so an advanced subscriber that joins late
gets the current value (or recent history) at once.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import zenoh
import zenoh.ext

from bus import qos
from bus.codec import Message, decode_any
from bus.errors import MessageError
from bus.guarded import Guarded

log = logging.getLogger(__name__)

EVENTS_HISTORY = 256
"""Cache depth of `ctl/events`: a late monitor gets the last 256 events."""

M = TypeVar("M", bound=Message)
OnMessage = Callable[[str, Any], None]
OnError = Callable[[str, MessageError], None]


class Publisher(Generic[M]):
    """Publishes messages of one type on one key (stream QoS unless told otherwise)."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        msg_type: type[M],
        *,
        qos_profile: dict[str, Any] | None = None,
    ) -> None:
        self.key = key
        self.msg_type = msg_type
        self._pub = Guarded(session.declare_publisher(
            key, encoding=msg_type.ENCODING, **(qos_profile or qos.STREAM)
        ))

    def put(self, msg: M) -> None:
        """Publish ``msg`` (already validated when it was built)."""
        if not isinstance(msg, self.msg_type):
            raise TypeError(
                f"{self.key}: expected {self.msg_type.__name__}, got {type(msg).__name__}"
            )
        self.put_bytes(msg.encode())

    def put_bytes(self, data: bytes) -> None:
        """Publish pre-encoded bytes (for a driver that encodes once and publishes twice);
        after :meth:`close` (another thread's shutdown) nothing is sent."""
        self._pub.put(data)

    def close(self) -> None:
        """Undeclare the publisher (after a put in progress; idempotent)."""
        self._pub.close()

    def __enter__(self) -> Publisher[M]:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class _Dispatch:
    """Decode samples and call back; malformed samples go to ``on_error`` (never raise)."""

    def __init__(
        self,
        msg_types: tuple[type[Message], ...],
        on_msg: OnMessage,
        on_error: OnError | None,
    ) -> None:
        self.msg_types = msg_types
        self.on_msg = on_msg
        self.on_error = on_error
        self.received = 0
        self.rejected = 0
        self._lock = threading.Lock()

    def __call__(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        key = str(sample.key_expr)
        try:
            msg = decode_any(sample.payload, self.msg_types)
        except MessageError as exc:
            with self._lock:
                self.rejected += 1
                count = self.rejected
            err = exc.prefixed(key)
            if self.on_error is not None:
                self.on_error(key, err)
            elif count <= 10 or count % 1000 == 0:
                log.warning("dropped malformed sample (%d so far): %s", count, err)
            return
        with self._lock:
            self.received += 1
        try:
            self.on_msg(key, msg)
        except Exception:
            log.exception("%s: subscriber callback failed", key)


class Subscription:
    """A running subscription; ``received``/``rejected`` count samples. Close when done."""

    def __init__(self, sub: Any, dispatch: _Dispatch) -> None:
        self._sub = sub
        self._dispatch = dispatch

    @property
    def received(self) -> int:
        """Samples decoded and delivered."""
        return self._dispatch.received

    @property
    def rejected(self) -> int:
        """Samples dropped because they did not decode or validate."""
        return self._dispatch.rejected

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._sub.undeclare()

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _types(msg_types: type[Message] | tuple[type[Message], ...]) -> tuple[type[Message], ...]:
    return msg_types if isinstance(msg_types, tuple) else (msg_types,)


def subscribe(
    session: zenoh.Session,
    key_expr: str,
    msg_types: type[Message] | tuple[type[Message], ...],
    on_msg: OnMessage,
    *,
    on_error: OnError | None = None,
) -> Subscription:
    """Subscribe to ``key_expr`` (wildcards allowed); call ``on_msg(key, message)``.

    Samples that fail to decode are never delivered: ``on_error(key, MessageError)`` is called
    (default: a rate-limited warning). Callbacks run on a Zenoh thread.
    """
    dispatch = _Dispatch(_types(msg_types), on_msg, on_error)
    sub = session.declare_subscriber(key_expr, zenoh.handlers.Callback(dispatch))
    return Subscription(sub, dispatch)


class StatePublisher(Generic[M]):
    """Publishes a latest-state key; late joiners get the last ``history`` messages at once.

    Needs a session with timestamping (``bus.session.open_session`` always enables it).
    """

    def __init__(
        self, session: zenoh.Session, key: str, msg_type: type[M], *, history: int = 1
    ) -> None:
        if history < 1:
            raise ValueError("history must be >= 1")
        self.key = key
        self.msg_type = msg_type
        self.latest: M | None = None
        self._pub = Guarded(zenoh.ext.declare_advanced_publisher(
            session,
            key,
            encoding=msg_type.ENCODING,
            cache=zenoh.ext.CacheConfig(max_samples=history),
            publisher_detection=True,
            **qos.STATE,
        ))

    def put(self, msg: M) -> None:
        """Publish ``msg`` and keep it as the current state."""
        if not isinstance(msg, self.msg_type):
            raise TypeError(
                f"{self.key}: expected {self.msg_type.__name__}, got {type(msg).__name__}"
            )
        self._pub.put(msg.encode())  # nothing after another thread's close
        self.latest = msg

    def close(self) -> None:
        """Undeclare the publisher (its cache goes with it; idempotent)."""
        self._pub.close()

    def __enter__(self) -> StatePublisher[M]:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def subscribe_state(
    session: zenoh.Session,
    key_expr: str,
    msg_types: type[Message] | tuple[type[Message], ...],
    on_msg: OnMessage,
    *,
    history: int = 1,
    on_error: OnError | None = None,
) -> Subscription:
    """Subscribe to a latest-state key: the cached state (up to ``history`` messages per
    publisher) arrives first, then every update; publishers that appear later are queried too.
    """
    dispatch = _Dispatch(_types(msg_types), on_msg, on_error)
    sub = zenoh.ext.declare_advanced_subscriber(
        session,
        key_expr,
        zenoh.handlers.Callback(dispatch),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=history),
    )
    return Subscription(sub, dispatch)


class _Router:
    """One callback for many exact keys: samples are handled in arrival order on one thread."""

    def __init__(self, routes: dict[str, _Dispatch]) -> None:
        self.routes = routes

    def __call__(self, sample: zenoh.Sample) -> None:
        dispatch = self.routes.get(str(sample.key_expr))
        if dispatch is not None:
            dispatch(sample)


class RoutedSubscription(Subscription):
    """A :func:`subscribe_ordered` subscription; counts sum over its routes."""

    def __init__(self, sub: Any, router: _Router) -> None:
        self._sub = sub
        self._router = router

    @property
    def received(self) -> int:
        return sum(d.received for d in self._router.routes.values())

    @property
    def rejected(self) -> int:
        return sum(d.rejected for d in self._router.routes.values())


def subscribe_ordered(
    session: zenoh.Session,
    key_expr: str,
    routes: dict[str, tuple[type[Message] | tuple[type[Message], ...], OnMessage]],
    *,
    on_error: OnError | None = None,
    remote_only: bool = True,
) -> RoutedSubscription:
    """Subscribe to several exact keys with ONE Zenoh subscriber on ``key_expr``.

    Zenoh runs each subscriber's callback on its own thread, so two subscribers may see
    samples of different keys out of wire order. Lock-step needs the wire order (the sim
    publishes the samples of a batch before the ``sim.clock`` tick covering them): route the
    F/T, arm state and clock keys through one ordered subscription. ``routes`` maps each
    exact key to ``(message type(s), on_msg)``; samples on other keys matching ``key_expr``
    are ignored. ``remote_only`` skips this session's own publications.
    """
    for key in routes:
        if not zenoh.KeyExpr(key_expr).includes(zenoh.KeyExpr(key)):
            raise ValueError(f"route {key} is not inside {key_expr}")
    router = _Router(
        {
            key: _Dispatch(_types(types), handler, on_error)
            for key, (types, handler) in routes.items()
        }
    )
    origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
    sub = session.declare_subscriber(
        key_expr, zenoh.handlers.Callback(router), allowed_origin=origin
    )
    return RoutedSubscription(sub, router)
