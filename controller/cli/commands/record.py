"""``cell record CELL_ID -o FILE.mcap``: record a running cell's streams from the bus.

What ``cell run`` does for its own runs (``runs/<run-id>/run.mcap``), for any cell on the Zenoh
network, from any machine: F/T samples, arm states, the sim's ground truth and the controller's
state, marking, skills, events and decisions, on the topics of :mod:`controller.observe.recording.topics`.
Stops on Ctrl-C (or after ``--duration``) and closes the file so Foxglove can open it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.cli.errors import CliError
from controller.cli.secureargs import add_security_args

ORDER = 46


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``record`` subcommand."""
    p = subparsers.add_parser(
        "record",
        help="record a running cell's bus streams into an MCAP file (Foxglove)",
        description=(
            "Record CELL_ID's F/T streams, arm states, ground truth and controller state, "
            "marking, skills and events into FILE.mcap until Ctrl-C or --duration. Read-only: "
            "it sends nothing to the cell."
        ),
    )
    p.add_argument("cell", metavar="CELL_ID")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="FILE.mcap", help="the recording (must not exist)")
    p.add_argument("--connect", metavar="ENDPOINT", help="a Zenoh endpoint of the cell (default: tcp/127.0.0.1:7447)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    add_security_args(p, "recorder")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Record until stopped; print what was recorded."""
    import sys
    import threading

    from bus.errors import BusError
    from bus.keys import validate_name
    from controller.cli.driving import stop_on_signals, tool_session
    from controller.cli.secureargs import identity_of
    from controller.observe.recording.recorder import record

    try:
        validate_name(args.cell, "cell id")
    except BusError as exc:
        raise CliError(f"record: {exc}") from None
    if args.duration is not None and not args.duration > 0:
        raise CliError(f"record: --duration must be positive, got {args.duration:g}")
    if args.out.suffix != ".mcap":
        raise CliError(f"record: {args.out}: the recording's name must end in .mcap")
    if args.out.exists():
        raise CliError(f"record: {args.out}: exists; a recording never overwrites one")
    if not args.out.parent.is_dir():
        raise CliError(f"record: {args.out.parent}: no such directory")
    session, endpoint = tool_session("record", args.connect, args.keys, identity_of(args), args.mode)
    stop = stop_on_signals()
    if args.duration is not None:
        timer = threading.Timer(args.duration, stop.set)
        timer.daemon = True  # Ctrl-C before the duration ends must not wait for it
        timer.start()

    def ready() -> None:
        print(f"recording cell {args.cell} from {endpoint} into {args.out} (Ctrl-C stops)", file=sys.stderr, flush=True)

    try:
        stats = record(session, args.cell, args.out, stop, ready=ready)
    except OSError as exc:
        raise CliError(f"record: {args.out}: {exc.strerror or exc}") from None
    finally:
        session.close()
    print(f"{stats.messages} messages on {len(stats.counts)} topics into {stats.path}"
          + (f"; {stats.rejected} malformed samples dropped" if stats.rejected else ""), file=sys.stderr)
    return 0
