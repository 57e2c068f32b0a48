"""``--keys KEYDIR [--role IDENTITY]``: how a ``cell`` tool joins a secure cell (light: imported
when the parser is built)."""

from __future__ import annotations

from typing import Any

__all__ = ["add_security_args", "identity_of"]


def add_security_args(parser: Any, default_role: str) -> None:
    """``--keys KEYDIR [--role ROLE]``: join a secure cell as one identity of its keys."""
    parser.add_argument("--keys", metavar="KEYDIR",
                        help="the cell's key directory (cell keys init): mutual TLS + the cell's ACL")
    parser.add_argument("--role", metavar="IDENTITY", default=None,
                        help=f"with --keys: the identity to act as (default: {default_role}); "
                             "a person added with cell keys add-operator uses their name")
    parser.add_argument("--mode", choices=("peer", "client"), default="peer",
                        help="join as a Zenoh peer (default) or as a client: behind a router (a cell "
                             "across hosts, cell router), tools join as clients")
    parser.set_defaults(default_role=default_role)


def identity_of(args: Any) -> str | None:
    """The identity a tool acts as (``--role``, else its default), or ``None`` without keys."""
    if getattr(args, "keys", None) is None:
        return None
    return getattr(args, "role", None) or getattr(args, "default_role", None)
