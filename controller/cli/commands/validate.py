"""``cell validate FILE...``: check net and cell files, printing every problem as FILE:LINE:COL."""

from __future__ import annotations

import argparse
from pathlib import Path

ORDER = 20


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    parser = subparsers.add_parser(
        "validate",
        help="check cell files and net files (YAML or PNML) against the schema and the semantics",
        description=(
            "Check net files: format (unknown or duplicate keys, types), references (places in "
            "arcs, subnets, cycles), expressions, event types and host names. A cell file (with "
            "a top-level 'cell:' key) is checked whole: every block's keys, types and ranges (the "
            "bus: block's mode and endpoints, and Zenoh's acceptance of its settings; the "
            "hardware: block and its sim: physics), skills and their parameters, arms and "
            "sensors, classifiers and the labels guards compare them with, and its nets against "
            "the controller's environment. Prints every problem as FILE:LINE:COL: message; "
            "exits 2 if any is found, 0 otherwise."
        ),
    )
    parser.add_argument("files", nargs="+", metavar="FILE", help="cell files, or .yaml/.yml, .pnml, .pnml.gz net files")
    parser.add_argument("-q", "--quiet", action="store_true", help="print problems only, not 'ok' lines")
    parser.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Validate each file; 2 if any problem was found."""
    import petri
    from controller.validate import check_cell

    found = 0
    for path in args.files:
        problems = check_cell(path) if _is_cell(path) else petri.validate(path, explicit=True)
        for problem in problems:
            print(problem)
        found += len(problems)
        if not problems and not args.quiet:
            print(f"{path}: ok")
    return 2 if found else 0


def _is_cell(path: str) -> bool:
    """Whether ``path`` is a cell file: a top-level ``cell:`` key as written, so that a cell
    file with a YAML error (duplicate key, ``!!python`` tag, bad merge) is reported as the
    cell file it is. Anything unreadable as YAML is left to :func:`petri.validate`, which
    reports it as ``FILE: message`` (PNML, gzip, bad UTF-8, above the size limit)."""
    from controller.cellfile import is_cell_file

    if not path.lower().endswith((".yaml", ".yml")) or not Path(path).is_file():
        return False  # a FIFO or a device can be read only once: as a net file, bounded
    return is_cell_file(path)
