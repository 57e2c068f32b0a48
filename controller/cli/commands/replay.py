"""``cell replay RUN_DIR [--speed X] [--publish]``: step through a recorded run.

Without ``--publish`` each step (state, marking, event) is printed as a JSON line; with it the
steps are also published on the bus under a replay cell id, as the controller published them,
so that ``cell monitor <cell>-replay`` shows the run as if live. The replay comes from the run's
``events.jsonl`` and, when the run was recorded, its ``run.mcap`` (the running skills and the F/T
streams; F/T steps are published, not printed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from controller.cli.errors import CliError
from controller.cli.secureargs import add_security_args

ORDER = 47
#: wait (s) between declaring the replay's publishers and the first step
SETTLE_S = 0.5


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``replay`` subcommand."""
    p = subparsers.add_parser(
        "replay",
        help="step through a recorded run; --publish re-publishes it on the bus for cell monitor",
        description=(
            "Replay RUN_DIR's events.jsonl at its recorded pace (--speed X: X times faster; 0: "
            "at once). Each step is printed as one JSON line; with --publish it is also published "
            "under the cell id --as (default <cell>-replay) on --connect's network."
        ),
    )
    p.add_argument("run", type=Path, metavar="RUN_DIR")
    p.add_argument("--net", type=Path, metavar="NET_OR_CELL.yaml",
                   help="the run's net (default: the run's cell.yaml nets.main, looked up under ./cells/)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="pace factor (default 1; 0: no pacing)")
    p.add_argument("--publish", action="store_true", help="publish the steps on the bus")
    p.add_argument("--as", dest="cell_id", metavar="CELL_ID", help="with --publish: the replay's cell id")
    p.add_argument("--connect", metavar="ENDPOINT", help="with --publish: a Zenoh endpoint (default: tcp/127.0.0.1:7447)")
    p.add_argument("--linger", type=float, default=2.0, metavar="S",
                   help="with --publish: keep the final state up S seconds after the last step (default 2)")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="with --publish: listen on ENDPOINT instead of connecting (no cell running: "
                        "monitors then --connect to it)")
    p.add_argument("--no-streams", action="store_true",
                   help="leave out the recording (run.mcap): no skills, no F/T streams")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    # a secure cell's replay publishes the controller's keys as the controller identity; its
    # F/T streams are left out, since only the driver identity may publish hw/* (the ACL)
    add_security_args(p, "controller")
    p.set_defaults(func=handler)


def _run_net(args: argparse.Namespace) -> tuple[object, str]:
    import yaml

    from controller.cellfile import CellError
    from controller.observe.netpicture import load_net_or_cell
    from petri.errors import NetError

    cell_id = ""
    try:
        data = yaml.safe_load((args.run / "cell.yaml").read_text(encoding="utf-8"))
        cell_id = str(data.get("cell", "")) if isinstance(data, dict) else ""
        main = data["nets"]["main"] if isinstance(data, dict) else None
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        main = None
    candidates = [args.net] if args.net is not None else (
        [args.run / main, Path("cells") / main] if isinstance(main, str) else [])
    for path in candidates:
        if path is not None and path.is_file():
            try:
                net, _ = load_net_or_cell(path)
            except (NetError, CellError) as exc:
                raise CliError(str(exc).splitlines()[0]) from None
            return net, cell_id
    where = f"{args.net}: no such file" if args.net is not None else f"{args.run}: cannot find the run's net; pass --net"
    raise CliError(where)


def handler(args: argparse.Namespace) -> int:
    """Replay the run."""
    import time

    from bus.errors import BusError
    from controller.observe.monitor.replay import (
        Publisher,
        merge,
        pace,
        recording_steps,
        replay_steps,
    )
    from controller.observe.recording.reader import RecordingError
    from controller.observe.recording.recorder import FILENAME
    from controller.runlog import read_events

    if not (args.run / "events.jsonl").is_file():
        raise CliError(f"{args.run}: not a run directory (no events.jsonl)")
    if args.linger < 0:
        raise CliError(f"replay: --linger must not be negative, got {args.linger:g}")
    if args.speed < 0:
        raise CliError(f"replay: --speed must not be negative, got {args.speed:g}")
    net, cell_id = _run_net(args)
    try:
        events = list(read_events(args.run))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    steps = list(replay_steps(net, events))
    recording = args.run / FILENAME
    if recording.is_file() and not args.no_streams:
        try:
            # a batch's step is made when its last sample is read, so two sensors' steps can
            # come a batch apart: sorted (stably, each sensor's order kept) before the merge
            steps = list(merge(steps, sorted(recording_steps(recording, events), key=lambda st: st.wall)))
        except RecordingError as exc:
            raise CliError(f"replay: {exc}") from None
    if args.publish and args.keys:  # only the driver identity may publish hw/* (docs/security.md §3)
        steps = [s for s in steps if s.kind != "ft"]
    sensors = sorted({s.payload["sensor"] for s in steps if s.kind == "ft"})

    def show(step: object) -> None:
        if not args.quiet and step.kind != "ft":
            print(json.dumps({"cycle": step.cycle, "t": step.t, "kind": step.kind, **step.payload}), flush=True)

    if not args.publish:
        pace(steps, args.speed, show)
        return 0
    from controller.observe.monitor.connect import DEFAULT_ENDPOINT, open_tool_session

    replay_id = args.cell_id or f"{cell_id or 'run'}-replay"[:64]
    from bus.session import open_session

    if args.listen and args.connect:
        raise CliError("replay: --listen and --connect exclude each other")
    from controller.cli.secureargs import identity_of

    identity = identity_of(args)
    try:
        if args.listen:
            sec = {"security": {"keys": args.keys}} if args.keys else {}
            session = open_session({"listen": [args.listen], "connect": [], **sec}, identity=identity)
        else:
            session = open_tool_session(args.connect or DEFAULT_ENDPOINT, args.keys, identity, args.mode)
    except BusError as exc:
        raise CliError(f"replay: {exc}") from None
    try:
        try:
            pub = Publisher(session, replay_id, sensors)
        except BusError as exc:
            raise CliError(f"replay: {exc}") from None
        try:
            def sink(step: object) -> None:
                pub.put(step)
                show(step)
            time.sleep(SETTLE_S)  # let the network learn the new publishers (and monitors them)
            pace(steps, args.speed, sink)
            time.sleep(args.linger)
        except KeyboardInterrupt:
            return 130
        finally:
            pub.close()
    finally:
        session.close()
    return 0
