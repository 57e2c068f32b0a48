"""``cell run CELL.yaml``: run assembly cycles, against the simulator or real hardware."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.cli.argtypes import non_negative_int, positive_int
from controller.cli.errors import CliError

if TYPE_CHECKING:  # the heavy imports wait for the handler: `cell --help` stays instant
    from controller.controller import CycleResult

ORDER = 10


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    p = subparsers.add_parser(
        "run",
        help="run assembly cycles of a cell (starts the simulator when the cell is simulated)",
        description=(
            "Run N assembly cycles. A cell with a hardware.sim block gets its simulator started "
            "as a process, reset with a fresh injected error before each cycle. Progress goes "
            "to stderr; the JSON summary to stdout (also runs/<run-id>/summary.json); every event to "
            "runs/<run-id>/events.jsonl, and the sensor streams and controller state to "
            "runs/<run-id>/run.mcap (Foxglove). Whatever ends the run, the summary's \"ended\" says "
            "what did: completed, estop, aborted, driver_lost, interrupted (SIGINT/SIGTERM) or error, "
            "with a one-line \"reason\"."
        ),
        epilog=(
            "exit status: 0 completed (every cycle ran, whatever its outcome); 1 ended early "
            "(estop, aborted, driver_lost, interrupted); 2 bad input (cell file, model, argument: "
            "one line, no run); 3 error (the run could not go on or not be recorded, e.g. a full disk)"
        ),
    )
    p.add_argument("cell", type=Path, metavar="CELL.yaml")
    p.add_argument("--cycles", type=positive_int, help="number of cycles (default: run.cycles)")
    p.add_argument("--seed", type=non_negative_int, help="seed of the injected errors (default: run.seed)")
    p.add_argument("--endpoint", help="the cell's Zenoh endpoint, e.g. tcp/127.0.0.1:7447 (default: bus.endpoint)")
    p.add_argument("--runs", type=Path, help="directory for run logs (default: run.runs_dir)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--profile", help="the simulator's randomisation profile (hardware.sim.profiles; default nominal)")
    p.add_argument("--no-record", action="store_true",
                   help="no MCAP recording (runs/<run-id>/run.mcap) of the run's streams")
    p.add_argument("--learning", action="store_true",
                   help="run the cell's nets.learning net: failures go to seed 001's exception-learning "
                        "loop, which reuses the strategies in learning.store or asks for a demonstration")
    p.add_argument("--demonstrator", choices=("sim", "operator", "none"),
                   help="who answers the learning loop's requests for a demonstration (default: "
                        "learning.demonstrator): the simulated operator, a person with cell teach, nobody")
    p.add_argument("--driver", choices=("auto", "external"), default="auto",
                   help="auto: start the simulator for a simulated cell; external: use the driver "
                        "already on the bus (e.g. cell replay-driver RUN), also for a simulated cell")
    p.add_argument("--keys", metavar="KEYDIR",
                   help="the cell's key directory (cell keys init): every process on mutual TLS with "
                        "the cell's ACL (default: bus.security)")
    p.add_argument("--allow-insecure-listen", action="store_true",
                   help="listen beyond loopback without bus.security (anyone reaching it may command the cell)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run the cycles and print the summary; the exit status says how the run ended
    (:data:`controller.runner.ENDINGS`: 0 only when it completed, even if cycles failed)."""
    from controller.runner import (
        CellRun,
        RunError,
        RunInterrupted,
        stop_on_signals,
        summarise,
        write_summary,
    )

    with stop_on_signals() as signals:
        try:
            run = CellRun(_cell_to_run(args), endpoint=args.endpoint, runs_root=args.runs, record=not args.no_record,
                          external_driver=args.driver == "external", keys=args.keys)
            _check_listen(run, args)
        except RunError as exc:
            raise CliError(str(exc)) from None  # bad input: nothing ran
        except RunInterrupted as exc:
            raise CliError(f"{args.cell}: interrupted before the run began ({exc})", exit_code=1) from None
        progress = _Progress(args.cycles or run.cell.spec.run.cycles, enabled=not args.no_progress)
        run.progress = progress.update
        try:
            with run, progress:
                summary = run.run(args.cycles, args.seed)
                signals.defer()  # the run is over: stopping the sim and the recorder is not cut short
        except (RunError, RunInterrupted) as exc:  # the start failed (no driver, the sim died, ...)
            if run.created_dir is None:
                raise CliError(str(exc), exit_code=1 if isinstance(exc, RunInterrupted) else 2) from None
            ended = "interrupted" if isinstance(exc, RunInterrupted) else "error"
            summary = write_summary(run.created_dir, summarise([], 0.0, run.created_dir, ended=ended,
                                                               reason=f"before the first cycle: {exc}"))
    json.dump(summary.to_dict(), sys.stdout, indent=2)
    print()
    if summary.ended != "completed":
        print(f"cell: run {summary.ended}: {summary.reason}", file=sys.stderr)
    return summary.exit_status


def _cell_to_run(args: argparse.Namespace) -> Any:
    """The cell to run: its path, or the loaded cell running ``--profile``, with
    ``--demonstrator`` and, with ``--learning``, its learning net."""
    demonstrator = getattr(args, "demonstrator", None)
    if not args.profile and not getattr(args, "learning", False) and demonstrator is None:
        return args.cell
    from controller.runner import load, with_demonstrator, with_learning, with_profile

    cell = with_profile(load(args.cell), args.profile) if args.profile else load(args.cell)
    if demonstrator is not None:
        cell = with_demonstrator(cell, demonstrator)
    return with_learning(cell) if getattr(args, "learning", False) else cell


def _check_listen(run: Any, args: argparse.Namespace) -> None:
    """Refuse to listen beyond loopback without keys (docs/security.md §3), before anything runs."""
    from controller.security.policy import insecure_listen

    why = insecure_listen(run.cell.spec.bus.settings(), args.endpoint)
    if why and not args.allow_insecure_listen:
        raise CliError(f"{run.cell.where('bus')}: {why}")


class _Progress:
    """A rich progress bar on stderr with the live success ratio."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled and sys.stderr.isatty()
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> _Progress:
        if self.enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(TextColumn("cycles"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("success {task.fields[ratio]}"), TimeRemainingColumn(),
                                 transient=False)
            self._bar.start()
            self._task = self._bar.add_task("run", total=self.total, ratio="-")
        return self

    def __exit__(self, *_: object) -> None:
        if self._bar is not None:
            self._bar.stop()

    def update(self, result: CycleResult, results: list[CycleResult]) -> None:
        ratio = sum(r.success for r in results) / len(results)
        if self._bar is not None:
            self._bar.update(self._task, completed=len(results), ratio=f"{ratio:.0%}")
        else:
            print(f"cycle {result.cycle + 1}/{self.total}: {result.outcome}"
                  f"{' (inserted)' if result.success else ''}, {result.steps} steps, "
                  f"success {ratio:.0%}", file=sys.stderr, flush=True)
