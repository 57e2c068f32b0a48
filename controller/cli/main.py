"""Entry point of the ``cell`` command."""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

from controller import __version__
from controller.cli import commands
from controller.cli.errors import CliError

LOG_LEVELS = ("debug", "info", "warning", "error", "critical")


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line, as every ``cell`` error is."""

    def error(self, message: str) -> None:  # type: ignore[override]
        # "cell net analyze" -> "net analyze: <message>", so the user sees which subcommand.
        where = self.prog.partition(" ")[2]
        raise CliError(f"{where}: {message}" if where else message)


def build_parser() -> argparse.ArgumentParser:
    """Build the full ``cell`` parser with every registered subcommand."""
    parser = _Parser(
        prog="cell",
        description="petricell: run, verify and monitor robotic assembly cells written as Petri nets.",
    )
    parser.add_argument("--version", action="version", version=f"cell (petricell) {__version__}")
    parser.add_argument(
        "--log-level", choices=LOG_LEVELS, default="warning", help="logging threshold (default: warning)"
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module in command_modules():
        module.register(sub)
    return parser


def command_modules() -> list[ModuleType]:
    """The subcommand modules of :mod:`controller.cli.commands`, in ``--help`` order."""
    found = [
        importlib.import_module(f"{commands.__name__}.{info.name}")
        for info in pkgutil.iter_modules(commands.__path__)
        if not info.name.startswith("_")
    ]
    return sorted(found, key=lambda m: (getattr(m, "ORDER", 100), m.__name__))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``cell`` with ``argv`` (default ``sys.argv[1:]``) and return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        logging.basicConfig(
            level=getattr(logging, args.log_level.upper()),
            format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        )
        if args.command is None:
            parser.print_help()
            return 0
        return int(args.func(args) or 0)
    except CliError as exc:
        if debug:
            raise
        print(f"cell: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("cell: error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the user gets one line; --debug shows the rest
        if debug:
            raise
        print(f"cell: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
