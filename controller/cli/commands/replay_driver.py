"""``cell replay-driver RUN``: serve a recorded run as the live driver of its cell.

Plays ``RUN/run.mcap`` (F/T batches, arm states, ground truth) back on the cell's keys and
answers every command the way the protocol says (:mod:`controller.observe.replay_driver`), so
a controller, a new net or ``python -m bus.probe`` can be exercised against a real recording
without a simulator: ``cell run CELL.yaml --driver external`` runs its cycles against it, each
``sim.reset`` starting the next recorded cycle. Runs until Ctrl-C (or SIGTERM).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.cli.errors import CliError

ORDER = 47


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``replay-driver`` subcommand."""
    p = subparsers.add_parser(
        "replay-driver",
        help="serve a recorded run (runs/<run-id>) as the live driver of its cell",
        description=(
            "Play RUN's recording back as the cell's driver: its liveliness token, hw.info, the "
            "F/T and arm state streams as recorded, every arm command answered per the protocol, "
            "and for a simulated cell sim.reset/sim.inject, each reset starting the next recorded "
            "cycle (lock-stepped with the controller, so `cell run --driver external` goes through "
            "the recorded markings). Ctrl-C stops."
        ),
    )
    p.add_argument("run", type=Path, metavar="RUN", help="a run directory (runs/<run-id>) or its run.mcap")
    p.add_argument("--endpoint", help="listen here (default: the run's cell file's bus.endpoint)")
    p.add_argument("--cell-id", help="serve under this cell id (default: the recorded cell's)")
    p.add_argument("--gate-timeout", type=float, default=None, metavar="S",
                   help="wall seconds to wait for a command the recording says comes next before "
                        "playing on without it (default 10)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Serve until a signal; exit 0."""
    import signal
    import sys

    from bus.errors import BusError
    from bus.keys import validate_name
    from bus.session import DEFAULT_ENDPOINT, open_session
    from controller.observe.replay_driver import GATE_TIMEOUT_S, ReplayDriver, ReplayError, load_run

    if args.gate_timeout is not None and not args.gate_timeout > 0:
        raise CliError(f"replay-driver: --gate-timeout must be positive, got {args.gate_timeout:g}")
    try:
        rec = load_run(args.run)
    except ReplayError as exc:
        raise CliError(str(exc)) from None
    cell_id = args.cell_id or rec.cell_id
    try:
        validate_name(cell_id, "cell id")
    except BusError as exc:
        raise CliError(f"replay-driver: {exc}") from None
    endpoint = args.endpoint or _recorded_endpoint(rec.run_dir) or DEFAULT_ENDPOINT
    try:
        session = open_session({"endpoint": endpoint}, listen_by_default=True)
    except BusError as exc:
        raise CliError(f"replay-driver: --endpoint {endpoint}: {exc}") from None
    node = None
    try:
        node = ReplayDriver(rec, session, cell_id=cell_id,
                            gate_timeout_s=args.gate_timeout or GATE_TIMEOUT_S,
                            cycle_started=lambda i: print(f"replay-driver: cycle {i}", file=sys.stderr, flush=True))

        def stop(*_: object) -> None:
            node.request_stop()

        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)
        print(f"replay-driver: {rec.run_dir} ({len(rec.cycles)} cycles, {len(rec.epochs)} clock epochs) "
              f"as driver {rec.driver!r} of cell {cell_id} on {endpoint} (Ctrl-C stops)", file=sys.stderr, flush=True)
        node.run()
        for line in node.diverged:
            print(f"replay-driver: diverged: {line}", file=sys.stderr)
    finally:
        if node is not None:
            node.close()
        session.close()
    return 0


def _recorded_endpoint(run_dir: Path) -> str | None:
    """``bus.endpoint`` of the run's copy of its cell file, if it has one."""
    import yaml

    try:
        data = yaml.safe_load((run_dir / "cell.yaml").read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return None
    bus = data.get("bus") if isinstance(data, dict) else None
    ep = bus.get("endpoint") if isinstance(bus, dict) else None
    return ep if isinstance(ep, str) else None
