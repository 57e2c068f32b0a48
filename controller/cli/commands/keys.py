"""``cell keys``: issue a cell's identities (CA, certificates, passwords, ACL).

``cell keys init KEYDIR [--cell ID]`` creates the directory; ``cell keys add-operator NAME
--role ROLE --keys KEYDIR`` issues a person's certificate; ``cell keys revoke NAME --keys
KEYDIR`` withdraws it. See docs/security.md §3.
"""

from __future__ import annotations

import argparse

from controller.cli.errors import CliError

ORDER = 80


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``keys`` subcommand and its actions."""
    p = subparsers.add_parser(
        "keys", help="issue a cell's identities: CA, certificates, passwords, Zenoh ACL",
        description="Issue and manage the keys that put a cell's processes on mutual TLS with "
                    "a per-role Zenoh ACL (docs/security.md).")
    sub = p.add_subparsers(dest="keys_action", metavar="ACTION", required=True,
                           parser_class=type(p))
    init = sub.add_parser("init", help="create KEYDIR: a CA and the cell's identities")
    init.add_argument("keydir", metavar="KEYDIR")
    init.add_argument("--cell", metavar="ID", help="the only cell these keys serve (default: any)")
    init.add_argument("--host", action="append", default=[], metavar="HOST",
                      help="a host name or address to put in every certificate (repeatable)")
    init.set_defaults(func=_init)
    add = sub.add_parser("add-operator", help="issue a person's certificate with a role")
    add.add_argument("name", metavar="NAME")
    add.add_argument("--role", required=True, choices=("viewer", "operator", "engineer"))
    add.add_argument("--keys", required=True, metavar="KEYDIR")
    add.set_defaults(func=_add)
    rev = sub.add_parser("revoke", help="withdraw a person's identity from the ACL")
    rev.add_argument("name", metavar="NAME")
    rev.add_argument("--keys", required=True, metavar="KEYDIR")
    rev.set_defaults(func=_revoke)


def _run(where: str, fn) -> None:  # type: ignore[no-untyped-def]
    from controller.security.keys import KeyDirError

    try:
        fn()
    except KeyDirError as exc:
        raise CliError(f"keys {where}: {exc}") from None
    except OSError as exc:
        raise CliError(f"keys {where}: {exc.filename or ''}: {exc.strerror}") from None


def _init(args: argparse.Namespace) -> int:
    from controller.security.keys import KeyDir

    kd = KeyDir(args.keydir)
    _run("init", lambda: kd.init(args.cell, hosts=args.host))
    print(f"{args.keydir}: CA and identities {', '.join(sorted(kd.identities))} for "
          f"{'cell ' + args.cell if args.cell else 'any cell'}; keep ca.key offline")
    return 0


def _add(args: argparse.Namespace) -> int:
    from controller.security.keys import KeyDir

    _run("add-operator", lambda: KeyDir(args.keys).add_operator(args.name, args.role))
    print(f"{args.keys}: issued {args.name} ({args.role}); restart the cell's processes to "
          "apply the new ACL (Zenoh cannot change it at run time)")
    return 0


def _revoke(args: argparse.Namespace) -> int:
    from controller.security.keys import KeyDir

    _run("revoke", lambda: KeyDir(args.keys).revoke(args.name))
    print(f"{args.keys}: revoked {args.name}; restart the cell's processes to apply the new ACL")
    return 0
