"""The limits of petricell's loading layer, and a bounded file reader every loader uses.

Every file a tool reads (cell, net, PNML, ``model.json`` and weights, dataset manifest and
arrays, recordings) is read with :func:`read_bounded`: its size is checked before reading
(and again while reading, for a file whose size the system does not know), and only regular
files are read unless the caller says the path was given explicitly by the user on the command
line (``explicit=True``: then a FIFO or ``/dev/stdin`` is read, still size-bounded). A FIFO or
``/dev/zero`` named *inside* a file is refused before it is opened.

The defaults are in :data:`DEFAULTS`; each can be changed with an environment variable
``PETRICELL_LIMIT_<NAME>`` (e.g. ``PETRICELL_LIMIT_YAML_BYTES=8388608``), see
``docs/security.md`` section 1. Problems are :class:`LimitError` (a ``ValueError`` whose
``str()`` is ``FILE: message``); each loader turns it into its own located error type.

This module imports nothing of petricell, so that any package may use it.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

MiB = 1 << 20

#: name -> default; override with the environment variable ``PETRICELL_LIMIT_<NAME>``
DEFAULTS: dict[str, int] = {
    "YAML_BYTES": 4 * MiB,  # a cell file or a net file (each subnet file too)
    "PNML_BYTES": 64 * MiB,  # a PNML file, and a .pnml.gz once decompressed
    "PNML_DEPTH": 200,  # nesting of PNML elements (pages in pages)
    "JSON_BYTES": 4 * MiB,  # model.json, a dataset's manifest.json
    "JSON_DEPTH": 64,  # nesting of JSON objects and arrays
    "WEIGHTS_BYTES": 512 * MiB,  # a model's weights.npz (and each array in it, decompressed)
    "DATASET_BYTES": 2048 * MiB,  # a dataset's samples-*.npz (and each array in it, decompressed)
    "RECORDING_BYTES": 16384 * MiB,  # a run.mcap recording (read as a stream)
    "YAML_DEPTH": 100,  # nesting of YAML collections
    "YAML_ALIAS_NODES": 100_000,  # nodes aliases may add once expanded ("billion laughs")
    "TOKENS": 100_000,  # initial tokens of a net (all places together)
}


class LimitError(ValueError):
    """A file refused by the loading layer: too large, not a regular file, nested too deep."""

    def __init__(self, file: str, message: str, line: int | None = None, col: int | None = None) -> None:
        self.file, self.message, self.line, self.col = file, message, line, col
        where = f"{file}:{line}:{col}" if line is not None else file
        super().__init__(f"{where}: {message}")


def limit(name: str) -> int:
    """The limit ``name`` (a key of :data:`DEFAULTS`), or its environment override."""
    raw = os.environ.get(f"PETRICELL_LIMIT_{name}")
    if raw is None:
        return DEFAULTS[name]
    try:
        value = int(raw)
    except ValueError:
        raise LimitError(f"PETRICELL_LIMIT_{name}", f"must be a whole number, not {raw!r}") from None
    if value < 1:
        raise LimitError(f"PETRICELL_LIMIT_{name}", f"must be at least 1, not {value}")
    return value


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def check_regular(path: str | os.PathLike[str], explicit: bool = False) -> os.stat_result:
    """``stat`` of ``path`` (symbolic links followed); :class:`LimitError` unless it is a
    regular file, or (``explicit``) anything but a directory. ``OSError`` if it cannot be
    examined (no such file, no permission)."""
    st = os.stat(path)
    if stat.S_ISREG(st.st_mode) or (explicit and not stat.S_ISDIR(st.st_mode)):
        return st
    raise LimitError(str(path), f"is {_kind(st.st_mode)}, not a regular file")


def read_bounded(path: str | os.PathLike[str], max_bytes: int, what: str = "file", explicit: bool = False) -> bytes:
    """The bytes of ``path``, at most ``max_bytes``; :class:`LimitError` for a larger file or
    one that is not a regular file (unless ``explicit``: a path the user gave on the command
    line), ``OSError`` if it cannot be read. Nothing is read of a regular file that is too
    large; anything else is read up to one byte past the limit."""
    st = check_regular(path, explicit)
    if stat.S_ISREG(st.st_mode) and st.st_size > max_bytes:
        raise LimitError(str(path), f"{what} is {st.st_size:,} bytes, above the limit of {max_bytes:,}")
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise LimitError(str(path), f"{what} is larger than the limit of {max_bytes:,} bytes")
    return data


def within(path: str | os.PathLike[str], roots: tuple[Path, ...] | list[Path]) -> bool:
    """Whether ``path`` (resolved, symbolic links followed) lies inside one of ``roots``."""
    resolved = Path(path).resolve()
    return any(resolved == r or resolved.is_relative_to(r) for r in (Path(r).resolve() for r in roots))


_JSON_MARKS = re.compile(r'["\\\[\]{}]|(?<=\\).')


def json_depth_at(text: str, max_depth: int) -> tuple[int, int] | None:
    """``(line, col)`` (1-based) where ``text``'s JSON nesting first goes deeper than
    ``max_depth``, or None. Strings are skipped; the text need not be valid JSON."""
    if text.count("[") + text.count("{") <= max_depth:
        return None
    depth = 0
    in_string = escaped = False
    for m in _JSON_MARKS.finditer(text):
        ch = m.group()
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
            continue
        escaped = False
        if ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > max_depth:
                start = text.rfind("\n", 0, m.start()) + 1
                return text.count("\n", 0, m.start()) + 1, m.start() - start + 1
        elif ch in "]}":
            depth -= 1
    return None


def load_json(path: str | os.PathLike[str], what: str = "JSON file", explicit: bool = False) -> object:
    """Parse the JSON file ``path`` within :data:`DEFAULTS` ``JSON_BYTES`` and ``JSON_DEPTH``;
    :class:`LimitError` (located ``FILE:LINE:COL`` for syntax and depth) for anything else
    than a JSON document within the limits, ``OSError`` if it cannot be read."""
    import json

    data = read_bounded(path, limit("JSON_BYTES"), what, explicit)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LimitError(str(path), f"{what} is not UTF-8 text (byte {exc.start})") from None
    depth = limit("JSON_DEPTH")
    at = json_depth_at(text, depth)
    if at is not None:
        raise LimitError(str(path), f"{what} is nested deeper than {depth} levels", *at)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise LimitError(str(path), f"invalid JSON: {exc.msg}", exc.lineno, exc.colno) from None
    except RecursionError:  # only when JSON_DEPTH was raised above Python's own limit
        raise LimitError(str(path), f"{what} is nested too deep for this Python") from None
