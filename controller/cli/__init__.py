"""The ``cell`` command line.

Each subcommand lives in its own module in :mod:`controller.cli.commands`, found at start-up.
A module exposes ``register(subparsers)``, which adds its parser and sets
``func=handler`` on it; a handler takes the parsed arguments and returns an exit code.
Handlers raise :class:`controller.cli.errors.CliError` (or any exception) for failures;
``main`` turns them into one line ``cell: error: ...`` and exit status 2.
"""
