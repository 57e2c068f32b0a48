"""``cell sim CELL.yaml [--gui] [--realtime]``: run the simulated cell as its own process.

The cell file is validated here with the one cell schema (``FILE:LINE:COL`` errors, exit 2);
the simulator is started as ``python -m sim --config -`` and gets the validated configuration
on its standard input (:func:`controller.simproc.sim_config`; never imported: the controller
and the sim only share the bus). SIGINT and SIGTERM are passed on to it and its exit status
is returned; the sim itself exits when this process dies. ``--print-config`` prints that
configuration instead.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
from pathlib import Path
from types import FrameType

from bus.lookahead import parse_lookahead
from controller.cli.errors import CliError

ORDER = 50
FORWARDED = (signal.SIGINT, signal.SIGTERM)


def _lookahead(text: str) -> str:
    parse_lookahead(text)  # checked here; handed on to the sim process as typed
    return text


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``cell sim``."""
    p = subparsers.add_parser(
        "sim",
        help="run the pybullet cell of a cell file (a bus driver)",
        description="Run the simulated cell described by CELL.yaml's hardware: block on the Zenoh bus "
        "(see docs/sim.md). Without --realtime it runs as fast as it can, in lock-step with a "
        "connected controller.",
    )
    p.add_argument("cell", type=Path, metavar="CELL.yaml", help="the cell file")
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    p.add_argument("--realtime", action="store_true", help="pace the simulation to wall time")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (replaces bus.listen; the rest of the bus: block stays)")
    p.add_argument("--cell-id", metavar="ID", help="cell id in the bus keys (default: the file's cell:)")
    p.add_argument("--lookahead", type=_lookahead, metavar="S", help="lock-step lookahead in seconds (default 0.02)")
    p.add_argument("--print-config", action="store_true",
                   help="print the JSON configuration the simulator would get, and exit")
    p.add_argument("--keys", metavar="KEYDIR",
                   help="the cell's key directory: the sim joins as the driver identity on mutual TLS")
    p.set_defaults(func=handle)


def command_line(args: argparse.Namespace) -> list[str]:
    """The ``python -m sim`` command line for ``args`` (its configuration comes on stdin)."""
    cmd = [sys.executable, "-m", "sim", "--config", "-"]
    if args.gui:
        cmd.append("--gui")
    if args.realtime:
        cmd.append("--realtime")
    for flag, value in (("--lookahead", args.lookahead),):
        if value is not None:
            cmd += [flag, value]
    cmd += ["--log-level", getattr(args, "log_level", "warning")]
    return cmd


def handle(args: argparse.Namespace) -> int:
    """Start the sim, pass signals on, return its exit status."""
    from controller.cellfile import CellError, load_cell
    from controller.simproc import sim_config, write_config

    if not args.cell.is_file():
        raise CliError(f"{args.cell}: no such cell file")
    try:
        cell = load_cell(args.cell)
        if args.keys:
            from controller.security.keys import KeyDirError, secured

            try:
                cell = secured(cell, args.keys)
            except KeyDirError as exc:
                raise CliError(f"sim: --keys: {exc}") from None
        config = sim_config(cell, cell_id=args.cell_id, listen=args.listen)
    except CellError as exc:
        more = f" (and {len(exc.problems) - 1} more problems: see cell validate)" if len(exc.problems) > 1 else ""
        raise CliError(exc.problems[0] + more) from None
    if args.cell_id:
        from bus.keys import validate_name

        try:
            validate_name(args.cell_id, "--cell-id")
        except ValueError as exc:
            raise CliError(str(exc)) from None
    if args.print_config:
        print(json.dumps(config, indent=2))
        return 0
    try:
        proc = subprocess.Popen(command_line(args), stdin=subprocess.PIPE)
    except OSError as exc:
        raise CliError(f"cannot start the simulator: {exc.strerror or exc}") from None
    write_config(proc, config)

    def forward(sig: int, _frame: FrameType | None) -> None:
        if proc.poll() is None:
            proc.send_signal(sig)

    previous = {sig: signal.signal(sig, forward) for sig in FORWARDED}
    try:
        while True:
            try:
                code = proc.wait()
                break
            except KeyboardInterrupt:  # pragma: no cover - the handler above takes SIGINT
                forward(signal.SIGINT, None)
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return code if code >= 0 else 128 - code
