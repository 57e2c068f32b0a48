"""``cell validate FILE...``: check net files, printing every problem as FILE:LINE:COL."""

from __future__ import annotations

import argparse

import petri

ORDER = 20


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    parser = subparsers.add_parser(
        "validate",
        help="check net files (YAML or PNML) against the schema and the semantics",
        description=(
            "Check net files: format (unknown or duplicate keys, types), references (places in "
            "arcs, subnets, cycles), expressions, event types and host names. Prints every "
            "problem as FILE:LINE:COL: message; exits 2 if any is found, 0 otherwise."
        ),
    )
    parser.add_argument("files", nargs="+", metavar="FILE", help=".yaml/.yml, .pnml or .pnml.gz net files")
    parser.add_argument("-q", "--quiet", action="store_true", help="print problems only, not 'ok' lines")
    parser.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Validate each file; 2 if any problem was found."""
    found = 0
    for path in args.files:
        problems = petri.validate(path)
        for problem in problems:
            print(problem)
        found += len(problems)
        if not problems and not args.quiet:
            print(f"{path}: ok")
    return 2 if found else 0
