"""The run's event log: ``runs/<run-id>/events.jsonl``.

Every event, firing, classifier decision and command is one JSON line, flushed as it is
written and fsynced on lifecycle changes, so killing the controller loses at most the line
being written. The run's cell file and the hashes of the classifier models it used are copied
beside the log, so a run can be explained later.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TextIO


def _jsonable(value: Any) -> Any:
    """Make numpy scalars/arrays and other simple objects JSON-serialisable."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, set | frozenset | tuple):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    return str(value)


def new_run_id(cell_id: str) -> str:
    """A sortable, unique run id: ``<UTC time>-<cell>-<random>``."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return f"{stamp}-{cell_id}-{secrets.token_hex(3)}"


class RunLog:
    """Append-only JSON-lines log of one run.

    Each record is ``{"seq", "wall", "t", "type", ...data}``: ``seq`` counts from 0, ``wall`` is
    the wall-clock time in seconds since the epoch, ``t`` the controller clock (simulated time
    in a sim run).
    """

    FILENAME = "events.jsonl"

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=False)
        self.path = self.run_dir / self.FILENAME
        # line-buffered: every record reaches the OS as soon as it is written
        self._file: TextIO | None = open(self.path, "a", encoding="utf-8", buffering=1)  # noqa: SIM115
        self._seq = 0

    @classmethod
    def create(cls, runs_root: Path, cell_id: str) -> RunLog:
        """Open a log in a new directory ``runs_root/<run-id>``."""
        return cls(Path(runs_root) / new_run_id(cell_id))

    @property
    def run_id(self) -> str:
        return self.run_dir.name

    def write(self, type_: str, t: float | None = None, **data: Any) -> None:
        """Append one record and flush it to the OS."""
        if self._file is None:
            raise ValueError(f"{self.path}: the run log is closed")
        record = {"seq": self._seq, "wall": round(time.time(), 6), "t": t, "type": type_, **data}
        self._file.write(json.dumps(record, default=_jsonable, separators=(",", ":")) + "\n")
        self._seq += 1

    def sync(self) -> None:
        """Force what was written to disk (called on lifecycle changes)."""
        if self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Sync and close; further writes raise."""
        if self._file is not None:
            self.sync()
            self._file.close()
            self._file = None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def keep_file(self, source: Path, name: str | None = None) -> Path:
        """Copy ``source`` (e.g. the cell YAML) into the run directory."""
        dest = self.run_dir / (name or Path(source).name)
        shutil.copyfile(source, dest)
        return dest

    def keep_json(self, name: str, content: Mapping[str, Any]) -> Path:
        """Write ``content`` as ``name`` in the run directory, atomically."""
        dest = self.run_dir / name
        tmp = dest.with_suffix(dest.suffix + ".tmp")
        tmp.write_text(json.dumps(content, indent=2, default=_jsonable) + "\n", encoding="utf-8")
        os.replace(tmp, dest)
        return dest


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file, or of every file below a directory (sorted by relative path)."""
    digest = hashlib.sha256()
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode() + b"\0")
        digest.update(file.read_bytes())
    return digest.hexdigest()


def read_events(path: Path) -> Iterator[dict[str, Any]]:
    """Read a run log; a last line cut short by a kill is skipped, any other bad line raises."""
    path = Path(path)
    if path.is_dir():
        path = path / RunLog.FILENAME
    with open(path, encoding="utf-8") as fh:
        lines = fh.readlines()
    for number, line in enumerate(lines, start=1):
        try:
            yield json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines) and not line.endswith("\n"):
                return  # the record being written when the process died
            raise ValueError(f"{path}:{number}: not a JSON record ({exc.msg})") from None
