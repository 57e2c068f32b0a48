"""``cell plot RUN_DIR -o FILE.png``: F/T force norms of a recorded run, firings marked."""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.cli.errors import CliError

ORDER = 48


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plot`` subcommand."""
    p = subparsers.add_parser(
        "plot",
        help="plot a recorded run: F/T force norms with every firing marked",
        description=(
            "Plot the force norm of each F/T sensor over a recorded run (runs/<run-id>), cycles "
            "end to end, with a labelled line at every firing. The run log holds the F/T "
            "readings at each contact skill's end (not the full stream)."
        ),
    )
    p.add_argument("run", type=Path, metavar="RUN_DIR")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.png")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Write the plot."""
    from controller.observe.plot import plot_run

    if args.output.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise CliError(f"plot: {args.output}: the output must end in .png, .svg or .pdf")
    if not (args.run / "events.jsonl").is_file():
        raise CliError(f"{args.run}: not a run directory (no events.jsonl)")
    try:
        series = plot_run(args.run, args.output)
    except ValueError as exc:  # a damaged log line: read_events names file and line
        raise CliError(str(exc)) from None
    except OSError as exc:
        raise CliError(f"{args.output}: cannot write: {exc.strerror or exc}") from None
    if not series.firings and not any(series.points.values()):
        raise CliError(f"{args.run}: the run log has no firings and no F/T readings to plot", exit_code=1)
    print(args.output)
    return 0
