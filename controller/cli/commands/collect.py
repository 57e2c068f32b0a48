"""``cell collect CELL.yaml --campaign seed002|seed000 --out DIR``: record a labelled dataset
(seed 002's F/T samples, or seed 000's failure-context attempts with camera snapshots)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from controller.cli.argtypes import non_negative_int, positive_int
from controller.cli.errors import CliError

TASKS = ("orientation", "centering")  # experiments.campaign.TASKS, without importing it here

ORDER = 30
CAMPAIGNS = ("seed002", "seed000")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``collect`` subcommand."""
    p = subparsers.add_parser(
        "collect",
        help="run a data campaign on a simulated cell and store a labelled dataset",
        description=(
            "seed002: seed 002's acquisition protocol: approach with a known position error, stop "
            "at first contact, let the force settle, record every F/T sensor with the class. "
            "seed000: seed 000's failure-context protocol: the hole displaced along x or y by "
            "1..--max-mm mm, --attempts each, plus --successes without error, stopped at 10 N; "
            "each attempt's wrenches, camera snapshot and label path "
            "(experiments/context_campaign.py). Resumable: run the same command again after an "
            "interruption and it continues where it stopped, with no sample lost or duplicated."
        ),
    )
    p.add_argument("cell", type=Path, metavar="CELL.yaml")
    p.add_argument("--campaign", required=True, choices=CAMPAIGNS)
    p.add_argument("--task", choices=TASKS, default="orientation",
                   help="orientation: the 8 error positions (default); centering: Table 1's contact states")
    p.add_argument("--out", type=Path, required=True, help="dataset directory (created, or resumed)")
    p.add_argument("--samples", type=positive_int, default=2000, help="samples to collect (default 2000)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="campaign seed (default 0)")
    p.add_argument("--endpoint", help="the cell's Zenoh endpoint (default: bus.endpoint)")
    p.add_argument("--runs", type=Path, help="directory for run logs (default: run.runs_dir)")
    p.add_argument("--profile", help="the simulator's randomisation profile (hardware.sim.profiles; default nominal)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="simulator + controller pairs run in parallel, each in its own process on its "
                        "own port (--endpoint's port + i, else free loopback ports); default 1")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the samples on the workers of this Dask scheduler (tcp://HOST:PORT; "
                        "the distributed extra; workers need the cell's files at the same path)")
    p.add_argument("--attempts", type=positive_int, default=3, help="seed000: attempts per failure case (default 3)")
    p.add_argument("--successes", type=non_negative_int, default=60, help="seed000: attempts with no error (default 60)")
    p.add_argument("--max-mm", type=positive_int, default=10, help="seed000: the largest offset, mm (default 10)")
    p.add_argument("--bad-parts", type=non_negative_int, default=0,
                   help="seed000: attempts with the sim's bad part and no offset, labelled bad_part (default 0)")
    p.add_argument("--record", action="store_true",
                   help="also record the campaign's streams into runs/<run-id>/run.mcap (off: a "
                        "2000-sample campaign is hours of 1 kHz F/T, most of a gigabyte)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    if args.campaign == "seed000":
        return _seed000(args)
    from controller.cellfile import CellError
    from controller.episode import EpisodeError
    from controller.runner import RunError, RunInterrupted, load, stop_on_signals
    from controller.simproc import with_profile
    from experiments.campaign import Campaign, CampaignError

    try:
        cell = with_profile(load(args.cell), args.profile) if args.profile else args.cell
        campaign = Campaign.open(cell, task=args.task, samples=args.samples, seed=args.seed, out=args.out,
                                 name=args.campaign)
        # SIGTERM ends a campaign as Ctrl-C does: the sim and the recorder stopped, every sample
        # stored so far kept (a later run goes on from there)
        collect = campaign.collect if args.scheduler is None else _on_cluster(campaign, args)
        with stop_on_signals(), _Bar(campaign.todo, campaign.stored_before) as bar:
            counts = collect(endpoint=args.endpoint, runs_root=args.runs, record=args.record,
                             on_sample=bar.update, workers=args.workers)
    except (CampaignError, RunError, CellError) as exc:
        raise CliError(str(exc)) from None
    except RunInterrupted as exc:
        raise CliError(f"{args.out}: interrupted ({exc}); the samples stored so far are kept: run "
                       "the same command again to go on", exit_code=1) from None
    except EpisodeError as exc:  # the simulator went away mid-campaign
        raise CliError(f"{args.out}: {exc}; the samples stored so far are kept", exit_code=1) from None
    json.dump(counts, sys.stdout, indent=2)
    print()
    return 0


def _seed000(args: argparse.Namespace) -> int:
    """Seed 000's context campaign (:mod:`experiments.context_campaign`)."""
    from controller.episode import EpisodeError
    from controller.runner import RunInterrupted, stop_on_signals
    from experiments import context_campaign as cc

    if args.scheduler is not None or args.record:
        raise CliError("--campaign seed000 runs on this machine's simulators (no --scheduler or --record)")
    try:
        planned = cc.plan(args.seed, attempts=args.attempts, successes=args.successes, max_mm=args.max_mm,
                          bad_parts=args.bad_parts)
        todo = sum(1 for _ in cc.pending(planned, args.out)) if (args.out / cc.MANIFEST).is_file() else len(planned)
        with stop_on_signals(), _Bar(todo, len(planned) - todo) as bar:
            counts = cc.collect(args.cell, args.out, seed=args.seed, attempts=args.attempts, successes=args.successes,
                                max_mm=args.max_mm, bad_parts=args.bad_parts, endpoint=args.endpoint, profile=args.profile,
                                runs_root=args.runs, workers=args.workers, on_attempt=bar.update)
    except cc.ContextCampaignError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"{args.out}: {exc.strerror or exc}") from None
    except RunInterrupted as exc:
        raise CliError(f"{args.out}: interrupted ({exc}); the attempts stored so far are kept: run "
                       "the same command again to go on", exit_code=1) from None
    except EpisodeError as exc:
        raise CliError(f"{args.out}: {exc}; the attempts stored so far are kept", exit_code=1) from None
    json.dump(counts, sys.stdout, indent=2)
    print()
    return 0


def _on_cluster(campaign: Any, args: argparse.Namespace) -> Any:
    """``campaign.collect``'s signature, run on the Dask cluster of ``--scheduler``."""
    if args.workers > 1:
        raise CliError("--workers and --scheduler: the cluster's workers are the workers; give one")
    if args.endpoint is not None:
        raise CliError("--endpoint and --scheduler: each cluster worker picks a free loopback port")
    try:
        from experiments.cluster import check_address, collect_on
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] not in ("distributed", "dask"):
            raise
        raise CliError("--scheduler needs Dask's distributed package: pip install 'petricell[distributed]'") from None
    address = check_address(args.scheduler)

    def collect(*, endpoint: Any, runs_root: Any, record: bool, on_sample: Any, workers: int) -> dict[str, Any]:
        return collect_on(campaign, address, runs_root=runs_root, record=record, on_sample=on_sample)

    return collect


class _Bar:
    """Progress with ETA on stderr (a rich bar on a terminal, lines otherwise)."""

    def __init__(self, total: int, done_before: int) -> None:
        self.total = total
        self.done = 0
        self.before = done_before
        self.t0 = time.monotonic()
        self._rich: Any = None

    def __enter__(self) -> _Bar:
        if sys.stderr.isatty():
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self._rich = Progress(TextColumn("samples"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
            self._rich.start()
            self._task = self._rich.add_task("collect", total=self.total)
        elif self.before:
            print(f"resuming: {self.before} samples already stored", file=sys.stderr)
        return self

    def __exit__(self, *_: object) -> None:
        if self._rich is not None:
            self._rich.stop()

    def update(self, sample: Any, stored: bool) -> None:
        self.done += 1
        if self._rich is not None:
            self._rich.update(self._task, completed=self.done)
            return
        rate = self.done / max(time.monotonic() - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate else 0.0
        print(f"sample {self.done}/{self.total} (label {sample.label}): {'stored' if stored else 'missed'}, "
              f"ETA {eta:.0f} s", file=sys.stderr, flush=True)
