"""One module per ``cell`` subcommand (or group of them).

Every module here is found at start-up; each defines ``register(subparsers)``, which adds its
parser(s) and sets ``func=handler`` on each. ``ORDER`` (optional int, default 100) sorts them
in ``cell --help``.
"""
