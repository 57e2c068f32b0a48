"""The one error type of :mod:`petri`: a problem with a net, located in its source.

Loaders (YAML, PNML) raise it for input they cannot read, the engine for nets it cannot
run, and validation returns a list of them (one per problem) instead of raising.
"""

from __future__ import annotations

from petri.model import SourcePos


class NetError(Exception):
    """A problem with a net; ``str()`` is ``FILE:LINE:COL: message``.

    ``pos`` locates it when known; otherwise ``file`` (if given) prefixes the message, so
    every error names at least the file it is about.
    """

    def __init__(self, message: str, pos: SourcePos | None = None, file: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.pos = pos
        self.file = pos.file if pos is not None else file
        #: every problem found, when one error stands for several (loading collects them all)
        self.problems: list[NetError] = [self]

    @classmethod
    def collect(cls, problems: list[NetError]) -> NetError:
        """One error standing for ``problems`` (non-empty): it reads as the first, sorted."""
        ordered = sorted(problems, key=NetError.sort_key)
        first = ordered[0]
        error = cls(first.message, first.pos, first.file)
        if len(ordered) > 1:
            error.message = f"{first.message} (and {len(ordered) - 1} more problems)"
            error.args = (error.message,)
        error.problems = ordered
        return error

    def __str__(self) -> str:
        if self.pos is not None:
            return f"{self.pos}: {self.message}"
        if self.file:
            return f"{self.file}: {self.message}"
        return self.message

    def __repr__(self) -> str:
        return f"NetError({self.message!r}, pos={self.pos!r}, file={self.file!r})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NetError):
            return NotImplemented
        return (self.message, self.pos, self.file) == (other.message, other.pos, other.file)

    def __hash__(self) -> int:
        return hash((self.message, self.pos, self.file))

    def sort_key(self) -> tuple[str, int, int, str]:
        """Order problems by file, line, column, then message."""
        if self.pos is not None:
            return (self.pos.file, self.pos.line, self.pos.col, self.message)
        return (self.file or "", 0, 0, self.message)
