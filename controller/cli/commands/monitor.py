"""``cell monitor [CELL_ID | '*']``: watch running cells over Zenoh (read-only).

The live view refreshes about 10 times a second; ``--once`` prints one snapshot and exits
(``--json``: ``{lifecycle, marking, active_skills, last_events, ...}``). The logic lives in
:mod:`controller.observe.monitor`; this module only wires arguments to it.
"""

from __future__ import annotations

import argparse
import json

from controller.cli.errors import CliError
from controller.cli.secureargs import add_security_args

ORDER = 40
DEFAULT_TIMEOUT_S = 5.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``monitor`` subcommand."""
    p = subparsers.add_parser(
        "monitor",
        help="live view of running cells over Zenoh (joins at any time; read-only)",
        description=(
            "Show the lifecycle, marking, active skills, events, classifier decisions and F/T "
            "force norms of CELL_ID, or of every cell with '*' (the default). Joins at any "
            "time and shows the current state at once; a cell whose controller leaves is shown "
            "as gone until it comes back. Sends no command (that is cell ctl)."
        ),
    )
    p.add_argument("cell", nargs="?", default="*", metavar="CELL_ID", help="a cell id, or '*' for every cell (default)")
    p.add_argument("--connect", metavar="ENDPOINT", help="a Zenoh endpoint of the cell (default: tcp/127.0.0.1:7447)")
    p.add_argument("--once", action="store_true", help="print one snapshot and exit")
    p.add_argument("--json", action="store_true", help="with --once: the snapshot as JSON")
    p.add_argument("--events", type=int, default=20, metavar="N", help="with --once: last N events (default 20)")
    p.add_argument("--foxglove", action="store_true",
                   help="serve CELL_ID to the Foxglove app (a WebSocket server) instead of the terminal view")
    p.add_argument("--host", default="127.0.0.1", help="with --foxglove: the address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, metavar="P", help="with --foxglove: the port (default 8765)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help=f"with --once: seconds to wait for the cell (default: {DEFAULT_TIMEOUT_S:g})")
    add_security_args(p, "viewer")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run the monitor."""
    from bus.errors import BusError
    from controller.cli.driving import tool_session
    from controller.cli.secureargs import identity_of
    from controller.observe.monitor.feed import ALL, MonitorFeed

    if args.json and not args.once:
        raise CliError("monitor: --json needs --once")
    if args.foxglove:
        return _foxglove(args)
    if args.port is not None:
        raise CliError("monitor: --port needs --foxglove")
    if not args.timeout > 0:
        raise CliError(f"monitor: --timeout must be positive, got {args.timeout:g}")
    if args.events < 0:
        raise CliError(f"monitor: --events must not be negative, got {args.events}")
    session, endpoint = tool_session("monitor", args.connect, args.keys, identity_of(args), args.mode)
    try:
        try:
            feed = MonitorFeed(session, args.cell)
        except BusError as exc:
            raise CliError(f"monitor: {exc}") from None
        with feed:
            if args.once:
                return _once(feed, args, endpoint, ALL)
            return _live(feed, args.cell)
    finally:
        session.close()


def _once(feed: object, args: argparse.Namespace, endpoint: str, all_cells: str) -> int:
    from controller.observe.monitor.view import render_text

    ok = feed.wait_for_any(args.timeout) if args.cell == all_cells else feed.wait_for_controller(args.cell, args.timeout)
    if not ok:
        who = "no cell" if args.cell == all_cells else f"no controller of cell {args.cell!r}"
        raise CliError(f"monitor: {who} answered on {endpoint} within {args.timeout:g} s")
    feed.settle()
    if args.json:
        if args.cell == all_cells:
            print(json.dumps({c.cell_id: c.snapshot(args.events) for c in feed.model.cells()}))
        else:
            print(json.dumps(feed.model.cell(args.cell).snapshot(args.events)))
    else:
        print(render_text(feed.model, waiting_for=args.cell), end="")
    return 0


def _live(feed: object, cell: str) -> int:
    import signal
    import time

    from rich.live import Live

    from controller.observe.monitor.view import render

    def _stop(_sig: int, _frame: object) -> None:
        raise KeyboardInterrupt

    # SIGTERM (and SIGINT even where a shell set it to ignore) end the view cleanly: the
    # session is closed on the way out, so the process never hangs at exit
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        with Live(render(feed.model, cell), refresh_per_second=10, screen=False) as live:
            while True:
                time.sleep(0.1)
                live.update(render(feed.model, cell))
    except KeyboardInterrupt:
        return 0


def _foxglove(args: argparse.Namespace) -> int:
    import sys

    from bus.errors import BusError
    from bus.keys import validate_name
    from controller.cli.driving import stop_on_signals, tool_session
    from controller.cli.secureargs import identity_of
    from controller.observe.recording.bridge import DEFAULT_PORT, BridgeError, serve

    if args.once:
        raise CliError("monitor: --foxglove serves until stopped; it does not go with --once")
    if args.cell == "*":
        raise CliError("monitor: --foxglove needs one CELL_ID (a Foxglove connection shows one cell)")
    try:
        validate_name(args.cell, "cell id")
    except BusError as exc:
        raise CliError(f"monitor: {exc}") from None
    port = DEFAULT_PORT if args.port is None else args.port
    if not 0 <= port <= 65535:
        raise CliError(f"monitor: --port must be 0..65535, got {port}")
    session, _endpoint = tool_session("monitor", args.connect, args.keys, identity_of(args), args.mode)
    stop = stop_on_signals()

    def started(bridge: object) -> None:
        print(f"cell {args.cell}: Foxglove bridge on {bridge.url} (open it in the Foxglove app; "
              "Ctrl-C stops)", file=sys.stderr, flush=True)

    try:
        serve(session, args.cell, stop, host=args.host, port=port, started=started)
    except BridgeError as exc:
        raise CliError(f"monitor: --foxglove: {exc}") from None
    finally:
        session.close()
    return 0
