"""The one error type the ``cell`` command reports without a traceback."""


class CliError(Exception):
    """A user-facing failure: printed as ``cell: error: <message>``, exit status 2."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code
