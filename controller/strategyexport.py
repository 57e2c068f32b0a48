"""The export directory of a strategy store: plain JSON and one ``.npz`` of float arrays per
strategy, never pickle. ``cell strategies export`` writes it, ``cell strategies import`` reads it.

    DIR/strategies.json    format, version, and per strategy: id, cell, task, created_at,
                           labels, context, meta, successes, failures, file, sha256
    DIR/<id>.npz           dmp.<name> (each DMP array), demo.times, demo.positions,
                           demo.quaternions; float64

Every file is written durably (temporary name, fsync, rename: :mod:`petri.durable`), the
arrays first and ``strategies.json`` last, so a directory with a ``strategies.json`` is
complete. Reading checks everything before anything is returned: the JSON within the loading
limits, each ``.npz`` a regular file within the strategy size limit whose sha256 matches,
read with its ``.npy`` headers checked before allocation and ``allow_pickle=False``
(:func:`classifiers.safeload.read_npz`), and each strategy validated as the store validates
it. Problems are one :class:`ExportError` naming the file and the entry.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from classifiers.errors import ClassifierError, DatasetError
from classifiers.safeload import read_npz
from petri import limits
from petri.durable import atomic_write_bytes, atomic_write_json
from skills.learning.store import MAX_STRATEGY_BYTES, Demonstration, StoreError, Strategy, now_utc

FORMAT = "petricell-strategies"
VERSION = 1
INDEX = "strategies.json"
#: an ``.npz`` holds a strategy's arrays plus zip and ``.npy`` headers
MAX_NPZ_BYTES = MAX_STRATEGY_BYTES + (1 << 20)
_ENTRY_KEYS = frozenset({"id", "cell", "task", "created_at", "labels", "context", "meta", "successes",
                         "failures", "file", "sha256"})
_DEMO = ("times", "positions", "quaternions")


class ExportError(StoreError):
    """An export directory that cannot be written or read back."""


def write_export(strategies: Sequence[Strategy], directory: str | Path) -> Path:
    """Write ``strategies`` to ``directory`` (created; refused if it exists and is not empty);
    returns the path of its ``strategies.json``."""
    root = Path(directory)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ExportError(f"{root}: exists and is not an empty directory; export into a new one")
    try:
        root.mkdir(parents=True, exist_ok=True)
        entries = []
        for s in strategies:
            buffer = io.BytesIO()
            np.savez(buffer, **{f"dmp.{name}": a for name, a in s.dmp.items()},
                     **{f"demo.{name}": a for name, a in s.demo.arrays().items()})
            blob = buffer.getvalue()
            atomic_write_bytes(root / f"{s.id}.npz", blob)
            entries.append({"id": s.id, "cell": s.cell, "task": s.task, "created_at": s.created_at,
                            "labels": list(s.labels), "context": s.context.tolist(), "meta": s.meta,
                            "successes": s.successes, "failures": s.failures, "file": f"{s.id}.npz",
                            "sha256": hashlib.sha256(blob).hexdigest()})
        return atomic_write_json(root / INDEX, {"format": FORMAT, "version": VERSION, "exported_at": now_utc(),
                                                "strategies": entries})
    except OSError as exc:
        raise ExportError(f"{exc.filename or root}: cannot write: {exc.strerror or exc}") from None


def read_export(directory: str | Path) -> list[Strategy]:
    """Every strategy of the export ``directory``, all validated (nothing partial is returned)."""
    root = Path(directory)
    if not root.is_dir():
        raise ExportError(f"{root}: not a directory (an export of a strategy store is a directory "
                          f"holding {INDEX})")
    index = root / INDEX
    try:
        doc = limits.load_json(index, "strategy index")
    except FileNotFoundError:
        raise ExportError(f"{index}: missing; {root} is not an export of a strategy store") from None
    except limits.LimitError as exc:
        raise ExportError(str(exc)) from None
    except OSError as exc:
        raise ExportError(f"{index}: unreadable: {exc.strerror or exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ExportError(f"{index}: not a strategy export (key 'format' must be {FORMAT!r})")
    if doc.get("version") != VERSION:
        raise ExportError(f"{index}: key 'version': {doc.get('version')!r}, this petricell reads version {VERSION}")
    entries = doc.get("strategies")
    if not isinstance(entries, list):
        raise ExportError(f"{index}: key 'strategies' must be a list")
    out, seen = [], set()
    for i, entry in enumerate(entries):
        where = f"{index}: strategies[{i}]"
        s = _entry(root, entry, where)
        if s.id in seen:
            raise ExportError(f"{where}: strategy {s.id} appears twice")
        seen.add(s.id)
        out.append(s)
    return out


def _entry(root: Path, entry: Any, where: str) -> Strategy:
    if not isinstance(entry, dict):
        raise ExportError(f"{where}: must be an object")
    keys = set(entry)
    if keys != _ENTRY_KEYS:
        missing, extra = sorted(_ENTRY_KEYS - keys), sorted(keys - _ENTRY_KEYS)
        raise ExportError(f"{where}: " + "; ".join(
            ([f"missing key(s) {', '.join(missing)}"] if missing else [])
            + ([f"unknown key(s) {', '.join(extra)}"] if extra else [])))
    sid = entry["id"]
    where = f"{where} ({sid})" if isinstance(sid, str) and len(sid) <= 64 else where
    # the file is named by the id, never a path the index chooses
    if not isinstance(sid, str) or entry["file"] != f"{sid}.npz" or "/" in sid or "\\" in sid or sid.startswith("."):
        raise ExportError(f"{where}: key 'file' must be '<id>.npz', not {entry['file']!r}")
    path = root / entry["file"]
    try:
        blob = limits.read_bounded(path, MAX_NPZ_BYTES, "strategy arrays")
    except FileNotFoundError:
        raise ExportError(f"{where}: {path} is missing") from None
    except limits.LimitError as exc:
        raise ExportError(f"{where}: {exc}") from None
    except OSError as exc:
        raise ExportError(f"{where}: {path}: unreadable: {exc.strerror or exc}") from None
    if not isinstance(entry["sha256"], str) or hashlib.sha256(blob).hexdigest() != entry["sha256"].lower():
        raise ExportError(f"{where}: {path} does not match its sha256 in the index (changed or truncated)")
    try:
        arrays = read_npz(blob, path, MAX_NPZ_BYTES, DatasetError)
    except ClassifierError as exc:
        raise ExportError(f"{where}: {exc}") from None
    demo = {name: arrays.pop(f"demo.{name}", None) for name in _DEMO}
    missing = [f"demo.{n}" for n, a in demo.items() if a is None]
    if missing:
        raise ExportError(f"{where}: {path} lacks array(s) {', '.join(missing)}")
    stray = sorted(k for k in arrays if not k.startswith("dmp."))
    if stray:
        raise ExportError(f"{where}: {path} holds unknown array(s) {', '.join(stray)}")
    try:
        return Strategy(id=sid, cell=entry["cell"], task=entry["task"], context=_numbers(entry["context"]),
                        labels=entry["labels"], dmp={k[4:]: a for k, a in arrays.items()},
                        demo=Demonstration(**demo), meta=entry["meta"], created_at=entry["created_at"],
                        successes=entry["successes"], failures=entry["failures"])
    except StoreError as exc:
        raise ExportError(f"{where}: {exc}") from None


def _numbers(value: Any) -> Any:
    # JSON lists of numbers only: np.asarray would also accept strings of digits
    if not isinstance(value, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise ExportError("context: must be a list of numbers")
    return value
