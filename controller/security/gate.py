"""The controller's command gate: who sent a command, may they, and not too often.

The bus ACL (:mod:`bus.acl`) lets only identity NAME query ``ctl/cmd/<role>/<NAME>``, so the
key a command arrived on *is* its authenticated sender. The gate checks again what the ACL
already enforces (the role may send this command), limits each identity's command rate, and
writes every command that reaches the controller, accepted or refused, as an audit event with
the identity, role and reason. No Zenoh here: :class:`AuditedCommandServer` is the glue.

Rate limit: a token bucket per identity, :data:`DEFAULT_RATE` commands/s with bursts of
:data:`DEFAULT_BURST`. Beyond it commands are refused (``busy``) and counted; the log gets at
most one ``rate_limited`` event per identity and second with the count (``refused_count``),
never one line per refused command. Malformed commands (that never decode) count against the
same bucket: logged one by one within the rate, counted beyond it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from bus.acl import ROLE_COMMANDS, parse_command_key
from bus.errors import CommandRejected
from bus.keys import CellKeys
from bus.rpc import CommandServer

#: documented default: commands per second and identity (docs/security.md §3)
DEFAULT_RATE = 20.0
DEFAULT_BURST = 20

#: the sender of a command on the plain ``ctl/cmd`` key (no security: nobody is authenticated)
ANONYMOUS = ("anonymous", None)


@dataclass
class _Bucket:
    tokens: float
    stamp: float
    limited: int = 0  # refused and not yet written to the log
    logged: float = float("-inf")  # when a refusal was last written to the log


@dataclass
class CommandGate:
    """Wraps the runtime's ``on_command``: role check, per-identity rate limit, audit events.

    ``emit(kind, name, data)``: the runtime's event writer (called under ``lock``).
    ``on_command(cmd, sender=, role=)``: the runtime's handler. ``refused``: commands refused
    by the rate limit, per identity.
    """

    on_command: Callable[..., Any]
    emit: Callable[[str, str, dict[str, Any]], None]
    lock: Any
    rate: float = DEFAULT_RATE
    burst: int = DEFAULT_BURST
    clock: Callable[[], float] = time.monotonic
    #: at most one log line per identity and this many seconds for its refused commands
    log_every_s: float = 1.0
    refused: dict[str, int] = field(default_factory=dict)
    _buckets: dict[str, _Bucket] = field(default_factory=dict)
    _mutex: threading.Lock = field(default_factory=threading.Lock)

    def _admit(self, who: str) -> tuple[bool, int]:
        """Whether ``who`` may send one more command now, and how many refused commands are
        due in the log now (0: none, or not yet: they are counted)."""
        now = self.clock()
        with self._mutex:
            b = self._buckets.setdefault(who, _Bucket(float(self.burst), now))
            b.tokens = min(float(self.burst), b.tokens + (now - b.stamp) * self.rate)
            b.stamp = now
            ok = b.tokens >= 1.0
            if ok:
                b.tokens -= 1.0
            else:
                b.limited += 1
                self.refused[who] = self.refused.get(who, 0) + 1
            due = 0
            if b.limited and now - b.logged >= self.log_every_s:
                due, b.limited, b.logged = b.limited, 0, now
            return ok, due

    def _audit(self, kind: str, name: str, data: dict[str, Any]) -> None:
        with self.lock:
            self.emit(kind, name, data)

    def _log_limited(self, who: str, role: str | None, due: int) -> None:
        if due:
            self._audit("command", "rate_limited", {
                "sender": who, "role": role, "refused_count": due,
                "refused": f"rate limited: {who} sent more than {self.rate:g} commands/s"})

    def handle(self, cmd: Any, sender: tuple[str, str | None]) -> Any:
        """Check and pass on one decoded command from ``sender`` = ``(identity, role)``."""
        who, role = sender
        ok, due = self._admit(who)
        self._log_limited(who, role, due)
        if not ok:
            raise CommandRejected(f"rate limited: {who} sent more than {self.rate:g} commands/s",
                                  "busy")
        if role is not None and cmd.command not in ROLE_COMMANDS.get(role, ()):
            reason = f"{who} (role {role}) may not send {cmd.command}"
            self._audit("command", cmd.command, {"id": cmd.id, "sender": who, "role": role,
                                                 "refused": reason})
            raise CommandRejected(reason)
        return self.on_command(cmd, sender=who, role=role)

    def malformed(self, sender: tuple[str, str | None], reason: str) -> None:
        """Audit a command that did not decode (the server has already refused it)."""
        who, role = sender
        ok, due = self._admit(who)
        self._log_limited(who, role, due)
        if ok:
            self._audit("command", "malformed", {"sender": who, "role": role,
                                                 "refused": reason[:300]})


class AuditedCommandServer(CommandServer):
    """The controller's ``ctl/cmd`` queryable through a :class:`CommandGate`.

    ``secure``: serve ``ctl/cmd/<role>/<name>`` (the sender is the key's identity, which the
    ACL authenticates) instead of the plain ``ctl/cmd`` key (an anonymous sender).
    """

    def __init__(self, session: Any, keys: CellKeys, accepts: tuple[type, ...], gate: CommandGate,
                 *, secure: bool, clock: Callable[[], float] = time.monotonic) -> None:
        self._keys = keys
        self._gate = gate
        self._secure = secure
        self._local = threading.local()
        key = f"{keys.ctl_cmd}/**" if secure else keys.ctl_cmd
        super().__init__(session, key, accepts, self._dispatch, clock=clock)

    def _sender(self, key: str) -> tuple[str, str | None] | None:
        if key == self._keys.ctl_cmd:
            # secure: nobody may use the plain key (the ACL already drops it)
            return None if self._secure else ANONYMOUS
        return parse_command_key(self._keys, key) if self._secure else None

    def _on_query(self, query: Any) -> None:
        self._local.sender = self._sender(str(query.key_expr))
        self._local.decoded = False
        try:
            if self._local.sender is None:
                self._reply_err(query, "rejected", f"{query.key_expr}: not a command key", None)
                return
            super()._on_query(query)
        finally:
            self._local.sender = None

    def _reply_err(self, query: Any, code: str, reason: str, cid: int | None) -> None:
        sender = getattr(self._local, "sender", None)
        if code == "malformed" and sender is not None and not self._local.decoded:
            self._gate.malformed(sender, reason)
        super()._reply_err(query, code, reason, cid)

    def _dispatch(self, cmd: Any) -> Any:
        self._local.decoded = True
        return self._gate.handle(cmd, self._local.sender)
