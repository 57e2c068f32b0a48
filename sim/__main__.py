"""``python -m sim --config FILE.json [--gui] [--realtime]``: run a simulated cell on the Zenoh bus.

The sim reads no cell file: the controller validates the cell and hands its ``hardware:``
block, cell id and ``bus:`` settings over as JSON (``--config -``: on standard input); see
:mod:`sim.config`. Users run ``cell sim CELL.yaml``, which does that. Bad arguments or a bad
config end with one line ``sim: error: ...`` and exit status 2.
SIGTERM and SIGINT end the run cleanly (exit 0); so does the death of the parent process.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import faulthandler
import logging
import os
import signal
import sys
from pathlib import Path

from bus.lookahead import parse_lookahead


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        if "--config" in message or "unrecognized arguments" in message:
            message += " (the sim reads no cell file: run 'cell sim CELL.yaml')"
        print(f"sim: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m sim``."""
    p = _Parser(prog="python -m sim", description="Run the pybullet assembly cell as a bus driver.")
    p.add_argument("--config", type=Path, required=True, metavar="FILE.json",
                   help="the validated cell configuration the controller wrote ('-': standard input)")
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    p.add_argument("--realtime", action="store_true", help="pace to wall time (no lock-step)")
    p.add_argument("--listen", metavar="ENDPOINT", help="Zenoh endpoint to listen on (replaces bus.listen only)")
    p.add_argument("--cell-id", help="cell id of the keys (default: the config's cell_id)")
    p.add_argument("--lookahead", type=parse_lookahead, default=None, metavar="S", help="lock-step lookahead in s (default 0.02)")
    p.add_argument("--log-level", default="warning", choices=("debug", "info", "warning", "error"))
    return p


def _die_with_parent() -> None:
    """Ask Linux to send SIGTERM when the parent dies (the loop also polls the parent pid)."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _import_pybullet_quietly() -> None:
    """pybullet prints its build banner at import; our errors must stay one line."""
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _parent_pid() -> int:
    """The process this sim must die with: the one that says so (``PETRICELL_PARENT_PID``,
    set by the controller before it starts the sim), else the current parent."""
    text = os.environ.get("PETRICELL_PARENT_PID", "")
    return int(text) if text.isdigit() else os.getppid()


def main(argv: list[str] | None = None) -> int:
    """Run the sim; returns the exit status."""
    # First of all: a parent killed while this process starts (reads its config, imports
    # pybullet) must not leave it running, reparented, forever.
    parent = _parent_pid()

    def _exit_while_starting(signum: int, _frame: object) -> None:
        # a SIGTERM (the parent died: PR_SET_PDEATHSIG) before the node's own handler: exit
        # through the finally below, so the world's temporary models are removed too
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _exit_while_starting)
    _die_with_parent()
    if os.getppid() != parent:  # it died before the request was made: no SIGTERM will come
        return 1
    # `kill -USR1 <pid>` writes every thread's stack to the sim's log (a sim that hangs)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    args = build_parser().parse_args(argv)
    if args.gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # pybullet's GUI would print a page of X11 messages and exit(1) from C
        print("sim: error: --gui needs a display (DISPLAY is not set)", file=sys.stderr)
        return 2
    logging.basicConfig(level=getattr(logging, args.log_level.upper()), format="sim: %(levelname)s %(name)s: %(message)s")
    from sim.config import SimConfigError, from_dict, read_config

    src = "<stdin>" if str(args.config) == "-" else str(args.config)
    try:
        config = read_config(args.config)
        cell = from_dict(config, src)
        cell_id = args.cell_id or config.get("cell_id") or cell.name
        bus = config.get("bus") or {}
        if not isinstance(bus, dict):
            raise SimConfigError(f"{src}: bus: must be a mapping, got {type(bus).__name__}")
    except SimConfigError as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    if args.listen:
        # only where to listen changes: mode, connect and the zenoh: settings stay
        bus = {**bus, "listen": [args.listen]}
    _import_pybullet_quietly()
    # heavy imports after argument parsing, so `--help` and usage errors stay instant
    from bus.errors import BusError
    from bus.keys import validate_name
    from bus.session import open_session
    from sim.node import SimNode
    from sim.world import CellWorld

    world = None
    session = None
    node = None
    try:
        validate_name(cell_id, "cell_id")
        world = CellWorld(cell, gui=args.gui)
        session = open_session(bus, listen_by_default=True, identity="driver")  # with bus.security only
        node = SimNode(world, session, cell_id, realtime=args.realtime,
                       **({} if args.lookahead is None else {"lookahead_s": args.lookahead}))

        def stop(_sig: int, _frame: object) -> None:
            node.request_stop()  # no Event.set here: it can deadlock (bus.stopflag)

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        log = logging.getLogger("sim")
        log.info("cell %s serving on petricell/v1/%s", cell.name, cell_id)
        node.run(parent_pid=parent)
        return 0
    except (SimConfigError, BusError, ValueError) as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # e.g. no display for --gui: still one line (--log-level debug: traceback)
        logging.getLogger("sim").debug("failed", exc_info=True)
        print(f"sim: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
        if session is not None:
            with contextlib.suppress(Exception):
                session.close()
        if world is not None:
            world.close()


if __name__ == "__main__":
    sys.exit(main())
