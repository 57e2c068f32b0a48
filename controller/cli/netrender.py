"""``cell net render NET_OR_CELL.yaml [--run RUN_DIR [--cycle N] [--at S]] -o FILE.svg|.png``.

Registered in the ``cell net`` group (:data:`controller.cli.commands.net.SUBCOMMANDS`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.cli.errors import CliError


def register_render(sub: argparse._SubParsersAction) -> None:
    """Add ``cell net render``."""
    p = sub.add_parser(
        "render",
        help="draw a net with its marking (initial, or of a recorded run at a time) as SVG/PNG",
        description=(
            "Draw the net of a net file or of a cell file (its nets.main) with a marking: the "
            "initial one, or with --run the marking of a recorded run replayed from its "
            "events.jsonl firings, at --at seconds after the start of cycle --cycle (default: "
            "the cycle's end). Places holding tokens are highlighted; transitions show their "
            "trigger and guard."
        ),
    )
    p.add_argument("file", type=Path, metavar="NET_OR_CELL.yaml")
    p.add_argument("--run", type=Path, metavar="RUN_DIR", help="a run directory (runs/<run-id>)")
    p.add_argument("--cycle", type=int, default=0, metavar="N", help="with --run: the cycle (default 0)")
    p.add_argument("--at", type=float, metavar="SECONDS", help="with --run: seconds after the cycle's start (default: its end)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.svg|.png")
    p.set_defaults(func=render)


def render(args: argparse.Namespace) -> int:
    """Write the picture."""
    from controller.cellfile import CellError
    from controller.observe.netpicture import (
        ReplayError,
        load_net_or_cell,
        marking_at,
        write_picture,
    )
    from controller.runlog import read_events
    from petri.errors import NetError

    out: Path = args.output
    if out.suffix.lower() not in (".svg", ".png"):
        raise CliError(f"net render: {out}: the output must end in .svg or .png")
    if (args.at is not None or args.cycle != 0) and args.run is None:
        raise CliError("net render: --at and --cycle need --run")
    if args.at is not None and args.at < 0:
        raise CliError(f"net render: --at must not be negative, got {args.at:g}")
    if not args.file.exists():
        raise CliError(f"{args.file}: no such file")
    try:
        net, origin = load_net_or_cell(args.file)
    except (NetError, CellError) as exc:
        raise CliError(str(exc).splitlines()[0]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CliError(f"{args.file}: cannot read: {exc}") from None
    marking = None
    title = f"{net.id} ({origin}): initial marking"
    if args.run is not None:
        log = args.run / "events.jsonl"
        if not log.is_file():
            raise CliError(f"{args.run}: not a run directory (no events.jsonl)")
        try:
            marking, fired = marking_at(net, read_events(args.run), args.cycle, args.at)
        except ReplayError as exc:
            raise CliError(f"{log}: {exc}") from None
        except ValueError as exc:
            raise CliError(f"{log}: {exc}") from None
        when = "end" if args.at is None else f"t+{args.at:g} s"
        title = f"{net.id}: run {args.run.name}, cycle {args.cycle} at {when} ({fired} firings)"
    try:
        write_picture(net, marking, out, title)
    except OSError as exc:
        raise CliError(f"{out}: cannot write: {exc.strerror or exc}") from None
    print(out)
    return 0
