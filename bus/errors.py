"""The errors of the bus: every one of them is a single readable line."""

from __future__ import annotations


class BusError(Exception):
    """Base class of every error raised by :mod:`bus`."""


class MessageError(BusError, ValueError):
    """A payload or message field failed validation: ``"<key or field>: reason"``."""

    def prefixed(self, where: str) -> MessageError:
        """The same error with ``where`` (a key expression or an outer field) in front."""
        return MessageError(f"{where}: {self}")


class BusKeyError(BusError, ValueError):
    """A cell id, a name or a key expression is not valid."""


class BusConfigError(BusError, ValueError):
    """The ``bus:`` configuration block is invalid or the session cannot be opened."""


class BusTimeout(BusError, TimeoutError):
    """No reply arrived in time (nobody serves the key, or the server is stuck)."""


class CommandError(BusError):
    """A command was refused: the server replied with an error.

    ``code`` is one of :data:`bus.messages.ERROR_CODES`; ``reason`` the server's one line.
    """

    def __init__(self, key: str, code: str, reason: str, cmd_id: int | None = None) -> None:
        super().__init__(f"{key}: {code}: {reason}")
        self.key = key
        self.code = code
        self.reason = reason
        self.cmd_id = cmd_id


class CommandRejected(BusError):
    """Raised by a command handler to refuse a well-formed command; changes nothing.

    The :class:`bus.rpc.CommandServer` turns it into an error reply with this code and reason.
    """

    def __init__(self, reason: str, code: str = "rejected") -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason
