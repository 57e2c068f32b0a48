"""``cell ctl CELL_ID COMMAND [ARGS]``: send an operator command to a running controller.

The command goes to the controller's ``ctl/cmd`` queryable (docs/protocol.md §9); the reply's
detail is printed as JSON. A refusal or no reply is a one-line error and exit status 2.

With ``--keys KEYDIR [--role IDENTITY]`` (a secure cell) the session is on mutual TLS as that
identity and the command goes to ``ctl/cmd/<role>/<identity>``, the one key the cell's ACL
lets that identity query; a command the role may not send is refused here already.
"""

from __future__ import annotations

import argparse
import json

from controller.cli.errors import CliError
from controller.cli.secureargs import add_security_args

ORDER = 45
COMMANDS = ("pause", "resume", "abort", "step", "swap", "estop")
DEFAULT_TIMEOUT_S = 3.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``ctl`` subcommand."""
    p = subparsers.add_parser(
        "ctl",
        help="send pause/resume/abort/step/swap/estop to a running cell's controller",
        description=(
            "Send one operator command to the controller of CELL_ID and print its reply as JSON. "
            "swap takes TRANSITION CLASSIFIER; the other commands take no argument. "
            "Exit status 2 if the controller refuses or does not answer."
        ),
    )
    p.add_argument("cell", metavar="CELL_ID", help="the cell id (the cell file's cell:)")
    p.add_argument("command", metavar="COMMAND", choices=COMMANDS, help=" | ".join(COMMANDS))
    p.add_argument("args", nargs="*", metavar="ARGS", help="swap: TRANSITION CLASSIFIER")
    p.add_argument("--connect", metavar="ENDPOINT", help="a Zenoh endpoint of the cell (default: tcp/127.0.0.1:7447)")
    p.add_argument("--reason", help="why (written to the run log)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"seconds to wait for the controller (default: {DEFAULT_TIMEOUT_S:g})")
    add_security_args(p, "operator")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Send the command; print the reply detail as JSON."""
    from bus.errors import BusError, BusTimeout, CommandError
    from bus.keys import CellKeys
    from bus.messages import ControllerCommand
    from bus.rpc import CommandClient
    from controller.cli.secureargs import identity_of
    from controller.observe.monitor.connect import (
        DEFAULT_ENDPOINT,
        open_tool_session,
        wait_for_queryable,
    )

    where = f"ctl {args.command}"
    if args.command == "swap":
        if len(args.args) != 2:
            raise CliError(f"{where}: needs TRANSITION CLASSIFIER, got {len(args.args)} argument(s)")
        transition, classifier = args.args
    else:
        if args.args:
            raise CliError(f"{where}: takes no argument, got {' '.join(args.args)!r}")
        transition = classifier = None
    if not args.timeout > 0:
        raise CliError(f"{where}: --timeout must be positive, got {args.timeout:g}")
    try:
        keys = CellKeys(args.cell)
        cmd = ControllerCommand(id=0, command=args.command, transition=transition,
                                classifier=classifier, reason=args.reason)
    except BusError as exc:
        raise CliError(f"{where}: {exc}") from None
    identity = identity_of(args)
    key = keys.ctl_cmd if identity is None else _command_key(where, keys, args.keys, identity, args.command)
    try:
        session = open_tool_session(args.connect or DEFAULT_ENDPOINT, args.keys, identity, args.mode)
    except BusError as exc:
        raise CliError(f"{where}: {exc}") from None
    try:
        if not wait_for_queryable(session, key, args.timeout):
            hint = "" if identity is None else f" to {identity} over mutual TLS"
            raise CliError(f"{where}: no controller of cell {args.cell!r} answers{hint} on "
                           f"{args.connect or DEFAULT_ENDPOINT} (waited {args.timeout:g} s)")
        client = CommandClient(session, key, timeout=args.timeout)
        try:
            ack = client.call(cmd)
        except CommandError as exc:
            raise CliError(f"{where}: {exc.code}: {exc.reason}") from None
        except BusTimeout:
            raise CliError(f"{where}: no reply from cell {args.cell!r} within {args.timeout:g} s") from None
        finally:
            client.close()
    finally:
        session.close()
    print(json.dumps(ack.detail, sort_keys=True))
    return 0


def _command_key(where: str, keys: object, keydir: str, identity: str, command: str) -> str:
    """The command key of ``identity`` in ``keydir``; a command its role may not send is a
    one-line refusal before anything is sent (the ACL and the controller refuse it too)."""
    from bus.acl import OPERATOR_ROLES, ROLE_COMMANDS, command_key
    from controller.security.keys import KeyDir, KeyDirError

    try:
        role = KeyDir(keydir).role(identity)
    except KeyDirError as exc:
        raise CliError(f"{where}: --keys: {exc}") from None
    if command not in ROLE_COMMANDS.get(role, ()):
        may = ", ".join(ROLE_COMMANDS.get(role, ())) or "no command"
        raise CliError(f"{where}: refused: {identity} (role {role}) may not send {command} "
                       f"(it may send: {may})")
    assert role in OPERATOR_ROLES
    return command_key(keys, role, identity)  # type: ignore[arg-type]
