"""``cell router CELL.yaml``: a Zenoh router for a cell spread over several hosts.

A Python session in ``router`` mode, opened from the cell's ``bus:`` block (its ``zenoh:``
settings and ``security`` included; ``--keys`` as on ``cell run``) as the ``router`` identity:
with keys, every link is mutual TLS and the router applies the cell's ACL to each (the
processes behind it then trust what it forwards). ``--listen``/``--connect`` replace the
block's endpoints. It prints ``router: listening on ...`` once up and runs until SIGINT or
SIGTERM. No ``zenohd`` plugins: a deployment that needs them runs zenohd with the same
configuration (docs/security.md §3).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.cli.errors import CliError

ORDER = 47


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``router`` subcommand."""
    p = subparsers.add_parser(
        "router", help="run a Zenoh router for a cell across hosts (a Python session in router mode)",
        description="Route a cell's Zenoh traffic between hosts, from the cell's bus: block.")
    p.add_argument("cell", type=Path, metavar="CELL.yaml")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="listen here (repeatable; default: bus.listen, else bus.endpoint)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="also connect to this endpoint, e.g. a driver's (repeatable)")
    p.add_argument("--keys", metavar="KEYDIR", help="the cell's key directory (default: bus.security)")
    p.add_argument("--allow-insecure-listen", action="store_true",
                   help="listen beyond loopback without keys")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Open the router session and hold it until a signal."""
    from bus.errors import BusError
    from bus.session import open_session
    from controller.cellfile import CellError, load_cell
    from controller.cli.driving import stop_on_signals
    from controller.security.policy import insecure_listen

    try:
        cell = load_cell(args.cell)
    except CellError as exc:
        raise CliError(exc.problems[0]) from None
    except OSError as exc:
        raise CliError(f"{args.cell}: {exc.strerror}") from None
    if args.keys:
        from controller.security.keys import KeyDirError, secured

        try:
            cell = secured(cell, args.keys)
        except KeyDirError as exc:
            raise CliError(f"router: --keys: {exc}") from None
    bus = dict(cell.spec.bus.settings())
    bus["mode"] = "router"
    listen = args.listen or ([bus["listen"]] if isinstance(bus.get("listen"), str) else bus.get("listen")) \
        or [bus.get("endpoint", "tcp/127.0.0.1:7447")]
    bus["listen"], bus["connect"] = list(listen), list(args.connect)
    why = insecure_listen(bus)
    if why and not args.allow_insecure_listen:
        raise CliError(f"router: {cell.where('bus')}: {why}")
    try:
        session = open_session(bus, identity="router")
    except BusError as exc:
        raise CliError(f"router: {exc}") from None
    stop = stop_on_signals()
    try:
        print(f"router: listening on {', '.join(bus['listen'])}", flush=True)
        stop.wait()
    finally:
        session.close()
    return 0
