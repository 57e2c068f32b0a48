"""The run's event log: ``runs/<run-id>/events.jsonl``.

Every event, firing, classifier decision and command is one JSON line, flushed to the OS as it
is written (killing the controller loses at most the line being written) and fsynced at least
every :data:`SYNC_S` (a power cut loses at most the last 100 ms of events), on every lifecycle
change and at close. The run's cell file and the hashes of the classifier models it used are
kept beside the log (durably: :mod:`petri.durable`), so a run can be explained later.

A write that fails (a full disk, a broken file system) raises :class:`OSError` and is kept as
:attr:`RunLog.error`: the runner ends the run with ``ended: error`` and that reason.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TextIO

from petri.durable import atomic_write_bytes, atomic_write_json, fsync_dir

#: the longest time (s) an event written stays only in the OS's cache before it is fsynced
SYNC_S = 0.1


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
        self._lock = threading.Lock()
        self._sync_lock = threading.Lock()
        self._dirty = False  # written since the last fsync
        self.error: OSError | None = None  #: the first write or sync that failed
        fsync_dir(self.run_dir)  # the new log's name, and the run directory's in its parent
        fsync_dir(self.run_dir.parent)
        self._closed = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, name="runlog-sync", daemon=True)
        self._syncer.start()

    @classmethod
    def create(cls, runs_root: Path, cell_id: str) -> RunLog:
        """Open a log in a new directory ``runs_root/<run-id>``."""
        return cls(Path(runs_root) / new_run_id(cell_id))

    @property
    def run_id(self) -> str:
        return self.run_dir.name

    def write(self, type_: str, t: float | None = None, **data: Any) -> None:
        """Append one record and flush it to the OS; :class:`OSError` if it cannot be written."""
        with self._lock:
            if self._file is None:
                raise ValueError(f"{self.path}: the run log is closed")
            record = {"seq": self._seq, "wall": round(time.time(), 6), "t": t, "type": type_, **data}
            line = json.dumps(record, default=_jsonable, separators=(",", ":")) + "\n"
            try:
                self._file.write(line)
            except OSError as exc:
                self._failed(exc)
                raise
            self._seq += 1
            self._dirty = True

    def sync(self) -> None:
        """Force what was written to disk (lifecycle changes, the timer, close); :class:`OSError`
        if it cannot be."""
        # writers wait only for the flush, not for the disk: the fsync runs outside _lock
        # (and _sync_lock keeps close from closing the descriptor under it)
        with self._sync_lock:
            with self._lock:
                if self._file is None:
                    return
                try:
                    self._file.flush()
                except OSError as exc:
                    self._failed(exc)
                    raise
                fd = self._file.fileno()
                self._dirty = False
            try:
                os.fsync(fd)
            except OSError as exc:
                self._failed(exc)
                raise

    def _failed(self, exc: OSError) -> None:
        if self.error is None:
            self.error = exc

    def _sync_loop(self) -> None:
        # the timer half of "at least every SYNC_S": events written and then nothing more
        while not self._closed.wait(SYNC_S):
            if self._dirty:
                try:
                    self.sync()
                except (OSError, ValueError):
                    return  # kept as self.error; the writer sees it on its next write

    def close(self) -> None:
        """Sync and close; further writes raise. A failing final sync is kept as :attr:`error`
        (the file is closed all the same)."""
        self._closed.set()
        if self._syncer.is_alive() and self._syncer is not threading.current_thread():
            self._syncer.join(timeout=5.0)
        if self._file is None:
            return
        with contextlib.suppress(OSError):  # kept as self.error
            self.sync()
        with self._sync_lock, self._lock:
            file, self._file = self._file, None
            if file is None:
                return
            try:
                file.close()
            except OSError as exc:
                self._failed(exc)

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def keep_file(self, source: Path, name: str | None = None) -> Path:
        """Copy ``source`` (e.g. the cell YAML) into the run directory, durably."""
        return atomic_write_bytes(self.run_dir / (name or Path(source).name), Path(source).read_bytes())

    def keep_json(self, name: str, content: Mapping[str, Any]) -> Path:
        """Write ``content`` as ``name`` in the run directory, durably (temp file, fsync, rename)."""
        return atomic_write_json(self.run_dir / name, content, default=_jsonable)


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
