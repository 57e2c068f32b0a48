"""Durable file writes: a file is either its old self or its whole new self, also after a crash.

Every file the project writes for a user goes through here: the content is written to a unique
temporary name in the target's own directory (so the rename cannot cross file systems, and two
writers never share a temporary file), flushed and fsynced, renamed over the target, and the
directory is fsynced so the rename itself survives a power cut. A failure removes the
temporary file and leaves the old target as it was.

    from petri.durable import atomic_write_json
    atomic_write_json(run_dir / "summary.json", summary)

This module knows nothing of nets or robots; it imports only the standard library.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "TEMP_PREFIX",
    "atomic_open",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "fsync_dir",
]

#: the temporary files' name prefix (a crash between write and rename leaves one behind;
#: readers of a directory skip names starting with it)
TEMP_PREFIX = ".tmp-"


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Fsync directory ``path``, so the names created, renamed or removed in it are on disk.

    A file system that cannot fsync a directory (some network and FUSE mounts) is let be.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        with contextlib.suppress(OSError):  # EINVAL/ENOTSUP: nothing more can be asked of it
            os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb", *, encoding: str | None = None) -> Iterator[IO[Any]]:
    """Open a unique temporary file beside ``path`` for writing (``"wb"`` or ``"w"``); when
    the block ends without an error it is fsynced and renamed to ``path`` (then the directory
    is fsynced). An error removes the temporary file and ``path`` keeps its old content.

    For writers that want a file object (``np.savez``, ``fig.savefig``)."""
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open: mode must be 'wb' or 'w', not {mode!r}")
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name}.", dir=directory)
    try:
        with os.fdopen(fd, mode, **({"encoding": encoding or "utf-8"} if mode == "w" else {})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_dir(directory)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` durably (temp file, fsync, rename, directory fsync); the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: str | os.PathLike[str], content: Any, *, indent: int | None = 2,
                      default: Callable[[Any], Any] | None = None) -> Path:
    """:func:`atomic_write_text` of ``content`` as JSON (``indent``, ``default`` as for
    :func:`json.dumps`; NaN and infinity are refused: they are not JSON), with a final newline."""
    text = json.dumps(content, indent=indent, default=default, allow_nan=False)
    return atomic_write_text(path, text + "\n")
