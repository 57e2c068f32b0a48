"""``cell run CELL.yaml``: run assembly cycles, against the simulator or real hardware."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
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
            "to stderr; the JSON summary to stdout; every event to runs/<run-id>/events.jsonl, and "
            "the sensor streams and controller state to runs/<run-id>/run.mcap (Foxglove)."
        ),
    )
    p.add_argument("cell", type=Path, metavar="CELL.yaml")
    p.add_argument("--cycles", type=positive_int, help="number of cycles (default: run.cycles)")
    p.add_argument("--seed", type=non_negative_int, help="seed of the injected errors (default: run.seed)")
    p.add_argument("--endpoint", help="the cell's Zenoh endpoint, e.g. tcp/127.0.0.1:7447 (default: bus.endpoint)")
    p.add_argument("--runs", type=Path, help="directory for run logs (default: run.runs_dir)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-record", action="store_true",
                   help="no MCAP recording (runs/<run-id>/run.mcap) of the run's streams")
    p.set_defaults(func=handler)


def _one_line(problems: list[str]) -> str:
    more = f" (and {len(problems) - 1} more problems: see cell validate)" if len(problems) > 1 else ""
    return problems[0] + more


def summarise(results: list[CycleResult], wall_s: float, run_dir: Path) -> dict[str, Any]:
    """The run's JSON summary."""
    n = len(results)
    failures: Counter[str] = Counter()
    for r in results:
        if not r.success:
            failures[_error_label(r)] += 1
    return {
        "cycles": n,
        "success_ratio": round(sum(r.success for r in results) / n, 4) if n else 0.0,
        "mean_steps": round(sum(r.steps for r in results) / n, 3) if n else 0.0,
        "mean_cycle_s": round(sum(r.sim_s for r in results) / n, 3) if n else 0.0,
        "wall_s": round(wall_s, 2),
        "failures": dict(sorted(failures.items())),
        "outcomes": dict(Counter(r.outcome for r in results)),
        "run_dir": str(run_dir),
    }


def _error_label(r: CycleResult) -> str:
    inj = r.injection
    if "error_class" in inj:
        return f"class {inj['error_class']}"
    off = inj.get("hole_offset_m")
    if off:
        return "offset " + ",".join(f"{1000 * v:+.1f}" for v in off) + " mm"
    return r.outcome


def handler(args: argparse.Namespace) -> int:
    """Run the cycles and print the summary; exit 0 even when cycles fail (the summary says)."""
    from controller.cellfile import CellError, load_cell
    from controller.cli.driving import bus_session, driver, recorder
    from controller.controller import Controller
    from controller.validate import check_loaded

    try:
        cell = load_cell(args.cell)
    except CellError as exc:
        raise CliError(_one_line(exc.problems)) from None
    models, problems = check_loaded(cell)
    if problems:
        raise CliError(_one_line(problems))
    spec = cell.spec
    runs_root = args.runs or Path(spec.run.runs_dir)
    t0 = time.monotonic()
    progress = _Progress(args.cycles or spec.run.cycles, enabled=not args.no_progress)
    with bus_session(cell, args.endpoint) as (session, bus), \
            Controller(cell, session, models, runs_root=runs_root, progress=progress.update) as ctl, \
            driver(ctl, bus), recorder(ctl, bus, enabled=not args.no_record), progress:
        results = ctl.run(args.cycles, args.seed)
        summary = summarise(results, time.monotonic() - t0, ctl.log.run_dir)
        ctl.log.keep_json("summary.json", summary)
    json.dump(summary, sys.stdout, indent=2)
    print()
    return 0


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
