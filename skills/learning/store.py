"""The database of exception strategies (seed 001, Fig. 2): what was demonstrated, where, and how
well it worked.

A strategy is one demonstrated (or generalised) exception strategy of one cell's task: the
context vector and classifier label path of the failure it answers, the DMP parameters that
replay it (opaque to the store: float arrays plus a small JSON ``meta``), the sampled
demonstration it was learnt from, and how often it succeeded and failed since.

:class:`StrategyStore` is the interface the rest of petricell uses; :class:`SqliteStore` is the
embedded implementation (one SQLite file in WAL mode, shared by the processes of one machine).
A server database shared by several cells implements the same interface over the same schema
(UUID keys, no SQLite-only types: see docs/strategies.md).

    store = SqliteStore("cell/strategies.sqlite")
    sid = store.add(Strategy.new(cell="pih_single_arm", task="insert", context=c,
                                 labels=["x", "-", "6"], dmp={"w": W}, demo=demo))
    for n in store.near("pih_single_arm", "insert", c_now, k=5): ...
    store.record_outcome(sid, success=True)

Everything is validated on the way in (:class:`StrategyError`) and on the way out: a row that
was tampered with or damaged is one :class:`StoreError` naming the database and the strategy,
never a traceback. Arrays are stored as raw little-endian float64 bytes with their shape; no
pickle anywhere.
"""

from __future__ import annotations

import abc
import contextlib
import hashlib
import json
import math
import re
import sqlite3
import threading
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "Demonstration",
    "DuplicateStrategyError",
    "Neighbour",
    "SqliteStore",
    "StoreError",
    "Strategy",
    "StrategyError",
    "StrategyInfo",
    "StrategyStore",
    "UnknownStrategyError",
]

#: the version of the tables below; a store written by a newer petricell is refused
SCHEMA_VERSION = 1

# Limits of one strategy. A DMP is a few hundred floats and a demonstration a few thousand
# samples; the bounds only keep a hostile or broken input from filling memory or the disk.
MAX_ARRAYS = 64  #: DMP arrays per strategy
MAX_NDIM = 4
MAX_STRATEGY_BYTES = 64 << 20  #: all arrays of one strategy together, as float64
MAX_CONTEXT = 4096  #: entries of a context vector
MAX_LABELS = 32  #: depth of a label path
MAX_META_BYTES = 64 << 10  #: the JSON of ``meta``
MAX_META_DEPTH = 16
#: a demonstrated orientation is a unit quaternion within this (skills.learning.dmp's
#: UNIT_TOLERANCE: whatever CartesianDemo accepts, the store keeps, unchanged)
QUATERNION_TOLERANCE = 1e-3
#: how long a writer waits for another process's transaction before giving up (milliseconds)
BUSY_TIMEOUT_MS = 10_000

# a cell id or task name is one bus key chunk (bus/keys.py): it can name a file or a key safely
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}")
# a DMP array name is an identifier, so it is also a safe .npz member name
_ARRAY_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
_UUID_LIKE = re.compile(r"[0-9a-f-]{36}")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_TIMESTAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z")
_DEMO_ARRAYS = ("times", "positions", "quaternions")


class StoreError(Exception):
    """A store that cannot be opened, read or written, or a row that does not read back whole."""


class StrategyError(StoreError, ValueError):
    """A strategy (or a query) that is not valid: the message names the field."""


class UnknownStrategyError(StoreError, KeyError):
    """No strategy has this id."""

    def __str__(self) -> str:  # KeyError quotes its message; ours is a sentence
        return str(self.args[0]) if self.args else ""


class DuplicateStrategyError(StoreError):
    """A strategy with this id is already in the store."""


# -- values ------------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    a.setflags(write=False)
    return a


def _float_array(value: Any, what: str) -> np.ndarray:
    """``value`` as a finite float64 array; :class:`StrategyError` naming ``what`` otherwise."""
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise StrategyError(f"{what}: not an array of numbers ({exc})") from None
    if a.dtype.kind not in "fiu" or a.dtype == np.bool_:
        raise StrategyError(f"{what}: must hold real numbers, not dtype {a.dtype}")
    if a.ndim > MAX_NDIM:
        raise StrategyError(f"{what}: has {a.ndim} dimensions, at most {MAX_NDIM}")
    a = a.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        raise StrategyError(f"{what}: has {int(np.count_nonzero(~np.isfinite(a)))} NaN or infinite value(s)")
    return _frozen(a)


def _plain_name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise StrategyError(f"{what}: {value!r} is not a plain name (1-64 of A-Z a-z 0-9 _ - ., "
                            "not starting with - or .)")
    return value


def _json_depth(value: Any, depth: int = 0) -> int:
    if depth > MAX_META_DEPTH:
        return depth
    if isinstance(value, dict):
        return max((_json_depth(v, depth + 1) for v in value.values()), default=depth + 1)
    if isinstance(value, list):
        return max((_json_depth(v, depth + 1) for v in value), default=depth + 1)
    return depth


def _check_json(value: Any, what: str) -> None:
    if value is None or isinstance(value, (bool, int, str)):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise StrategyError(f"{what}: {value} is not a finite number")
        return
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_json(v, f"{what}[{i}]")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise StrategyError(f"{what}: key {k!r} is not a string")
            _check_json(v, f"{what}.{k}")
        return
    raise StrategyError(f"{what}: {type(value).__name__} is not a JSON value")


def _meta(value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise StrategyError(f"meta: must be a JSON object, not {type(value).__name__}")
    meta = dict(value)
    if _json_depth(meta) > MAX_META_DEPTH:
        raise StrategyError(f"meta: nested deeper than {MAX_META_DEPTH} levels")
    _check_json(meta, "meta")
    text = _canonical(meta)
    if len(text) > MAX_META_BYTES:
        raise StrategyError(f"meta: {len(text):,} bytes of JSON, above the limit of {MAX_META_BYTES:,}")
    return json.loads(text)  # a private copy the caller cannot change under us


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def _labels(value: Any) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise StrategyError(f"labels: must be a list of strings, not {type(value).__name__}")
    if len(value) > MAX_LABELS:
        raise StrategyError(f"labels: {len(value)} labels, at most {MAX_LABELS}")
    for i, label in enumerate(value):
        # labels are a classifier's class names ("x", "-", "6"): any short printable text
        if not isinstance(label, str) or not 1 <= len(label) <= 64 or not label.isprintable() \
                or label != label.strip():
            raise StrategyError(f"labels[{i}]: {label!r} is not a label (1-64 printable characters, "
                                "no surrounding spaces)")
    return tuple(value)


def _timestamp(value: Any) -> str:
    if not isinstance(value, str) or not _TIMESTAMP.fullmatch(value):
        raise StrategyError(f"created_at: {value!r} is not a UTC time like 2026-01-31T12:00:00.000000Z")
    try:
        datetime.strptime(value, "%Y-%m-%dT%H:%M:%S.%fZ")
    except ValueError:
        raise StrategyError(f"created_at: {value!r} is not a valid date and time") from None
    return value


def _count(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**62:
        raise StrategyError(f"{what}: must be a whole number >= 0, not {value!r}")
    return value


def _uuid(value: Any, what: str = "id") -> str:
    try:
        canonical = str(uuid.UUID(value)) if isinstance(value, str) else None
    except ValueError:
        canonical = None
    if canonical is None or canonical != value:
        raise StrategyError(f"{what}: {value!r} is not a UUID in canonical form "
                            "(like 1b4e28ba-2fa1-11d2-883f-0016d3cca427)")
    return value


def now_utc() -> str:
    """The current UTC time in the store's format (``2026-01-31T12:00:00.000000Z``)."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _array_hash(a: np.ndarray) -> str:
    return hashlib.sha256(a.astype("<f8", copy=False).tobytes()).hexdigest()


def _order(part: str, name: str) -> tuple[int, str]:
    rank = {"context": 0, "dmp": 1, "demo": 2}.get(part, 3)
    return (rank, f"{_DEMO_ARRAYS.index(name):02d}" if part == "demo" and name in _DEMO_ARRAYS else name)


def _digest(header: Mapping[str, Any], arrays: Sequence[tuple[str, str, list[int], str]]) -> str:
    """sha256 of a strategy's ``header`` and its arrays' (part, name, shape, sha256)."""
    return hashlib.sha256(_canonical({**header, "arrays": [list(a) for a in arrays]}).encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A sampled Cartesian demonstration: ``times`` (T,) strictly increasing seconds,
    ``positions`` (T, 3) metres, ``quaternions`` (T, 4) unit quaternions (w, x, y, z), T >= 2."""

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray

    def __post_init__(self) -> None:
        t = _float_array(self.times, "demo.times")
        p = _float_array(self.positions, "demo.positions")
        q = _float_array(self.quaternions, "demo.quaternions")
        if t.ndim != 1 or t.shape[0] < 2:
            raise StrategyError(f"demo.times: must have shape (T,) with T >= 2, not {list(t.shape)}")
        if p.shape != (t.shape[0], 3):
            raise StrategyError(f"demo.positions: must have shape ({t.shape[0]}, 3), not {list(p.shape)}")
        if q.shape != (t.shape[0], 4):
            raise StrategyError(f"demo.quaternions: must have shape ({t.shape[0]}, 4), not {list(q.shape)}")
        if not (np.diff(t) > 0).all():
            raise StrategyError("demo.times: must be strictly increasing")
        off = np.abs(np.linalg.norm(q, axis=1) - 1.0)
        if (off > QUATERNION_TOLERANCE).any():
            raise StrategyError(f"demo.quaternions: row {int(np.argmax(off))} is not a unit quaternion "
                                f"(norm off by {float(off.max()):.3g}, tolerance {QUATERNION_TOLERANCE:g})")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)

    @property
    def samples(self) -> int:
        """T, the number of samples."""
        return int(self.times.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """The three arrays by name."""
        return {"times": self.times, "positions": self.positions, "quaternions": self.quaternions}


@dataclass(frozen=True, eq=False)
class StrategyInfo:
    """What :meth:`StrategyStore.list` shows of a strategy: everything but its arrays."""

    id: str
    cell: str
    task: str
    created_at: str
    labels: tuple[str, ...]
    context: np.ndarray
    meta: dict[str, Any]
    successes: int
    failures: int

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (context as a list of floats)."""
        return {"id": self.id, "cell": self.cell, "task": self.task, "created_at": self.created_at,
                "labels": list(self.labels), "context": self.context.tolist(), "meta": self.meta,
                "successes": self.successes, "failures": self.failures}


@dataclass(frozen=True, eq=False)
class Strategy:
    """One exception strategy, validated when constructed (:class:`StrategyError` naming the
    field). Arrays are stored as float64 and held read-only. Use :meth:`new` for a fresh one.

    ``demo`` is None only in a strategy read with ``demos=False`` (what LWR needs is the
    context and the DMP; the demonstration is most of the bytes); such a strategy cannot be
    stored again."""

    id: str
    cell: str
    task: str
    context: np.ndarray
    labels: tuple[str, ...]
    dmp: Mapping[str, np.ndarray]
    demo: Demonstration | None
    meta: dict[str, Any] = field(default_factory=dict)
    created_at: str = field(default_factory=now_utc)
    successes: int = 0
    failures: int = 0

    def __post_init__(self) -> None:
        _uuid(self.id)
        _plain_name(self.cell, "cell")
        _plain_name(self.task, "task")
        context = _float_array(self.context, "context")
        if context.ndim != 1 or not 1 <= context.shape[0] <= MAX_CONTEXT:
            raise StrategyError(f"context: must be a vector of 1-{MAX_CONTEXT} numbers, not shape "
                                f"{list(context.shape)}")
        if not isinstance(self.dmp, Mapping):
            raise StrategyError(f"dmp: must map names to arrays, not {type(self.dmp).__name__}")
        if not 1 <= len(self.dmp) <= MAX_ARRAYS:
            raise StrategyError(f"dmp: must hold 1-{MAX_ARRAYS} arrays, not {len(self.dmp)}")
        dmp = {}
        for name in sorted(self.dmp, key=str):
            if not isinstance(name, str) or not _ARRAY_NAME.fullmatch(name):
                raise StrategyError(f"dmp: array name {name!r} is not an identifier (A-Z a-z 0-9 _, 1-64)")
            dmp[name] = _float_array(self.dmp[name], f"dmp.{name}")
        if self.demo is not None and not isinstance(self.demo, Demonstration):
            raise StrategyError(f"demo: must be a Demonstration, not {type(self.demo).__name__}")
        nbytes = context.nbytes + sum(a.nbytes for a in dmp.values()) \
            + sum(a.nbytes for a in (self.demo.arrays().values() if self.demo is not None else ()))
        if nbytes > MAX_STRATEGY_BYTES:
            raise StrategyError(f"arrays: {nbytes:,} bytes together, above the limit of {MAX_STRATEGY_BYTES:,}")
        object.__setattr__(self, "context", context)
        object.__setattr__(self, "labels", _labels(self.labels))
        object.__setattr__(self, "dmp", dmp)
        object.__setattr__(self, "meta", _meta(self.meta))
        _timestamp(self.created_at)
        _count(self.successes, "successes")
        _count(self.failures, "failures")

    @classmethod
    def new(cls, *, cell: str, task: str, context: Any, labels: Sequence[str], dmp: Mapping[str, Any],
            demo: Demonstration, meta: Mapping[str, Any] | None = None) -> Strategy:
        """A new strategy with a fresh UUID, created now, no outcomes yet."""
        return cls(id=str(uuid.uuid4()), cell=cell, task=task, context=context, labels=labels,  # type: ignore[arg-type]
                   dmp=dmp, demo=demo, meta=meta if meta is not None else {})  # type: ignore[arg-type]

    @property
    def info(self) -> StrategyInfo:
        """The strategy without its arrays."""
        return StrategyInfo(self.id, self.cell, self.task, self.created_at, self.labels, self.context,
                            self.meta, self.successes, self.failures)

    def digest(self) -> str:
        """sha256 of everything a strategy is but its outcome counts (which change as it is used):
        stored with it, so a row changed behind the store's back is noticed when read. Over the
        scalar fields and each array's own sha256, so a read that leaves the demonstration out
        still checks the rest."""
        if self.demo is None:
            raise StrategyError(f"strategy {self.id}: read without its demonstration, it has no digest of its own")
        return _digest(self._header(), [(part, name, list(a.shape), _array_hash(a))
                                        for part, name, a in self._arrays()])

    def _header(self) -> dict[str, Any]:
        return _info_header(self.info)

    def _arrays(self) -> Iterator[tuple[str, str, np.ndarray]]:
        # the canonical order (_order): context, DMP arrays by name, the demonstration's three
        yield "context", "context", self.context
        for name, a in self.dmp.items():
            yield "dmp", name, a
        if self.demo is not None:
            for name, a in self.demo.arrays().items():
                yield "demo", name, a

    def same_as(self, other: Strategy) -> bool:
        """Whether ``other`` is this strategy with the same outcome counts (arrays bit for bit)."""
        return (self.digest() == other.digest() and self.successes == other.successes
                and self.failures == other.failures)


@dataclass(frozen=True)
class Neighbour:
    """A strategy found by :meth:`StrategyStore.near` and its Euclidean context distance."""

    strategy: Strategy
    distance: float


# -- the interface -----------------------------------------------------------------------------


class StrategyStore(abc.ABC):
    """The database of exception strategies. Every method is one transaction: it happens whole
    or not at all, and what it returned is durable. Implementations may be shared by several
    processes (and, for a server database, several cells); strategy ids are UUIDs so they never
    collide. Errors are :class:`StoreError` (its subclasses for the cases a caller handles)."""

    @abc.abstractmethod
    def add(self, strategy: Strategy) -> str:
        """Store ``strategy`` and return its id. :class:`DuplicateStrategyError` if the id is
        taken; :class:`StrategyError` if its context length differs from the other strategies
        of its cell and task (LWR needs one context space per task)."""

    @abc.abstractmethod
    def get(self, strategy_id: str) -> Strategy:
        """The strategy with this id; :class:`UnknownStrategyError` if there is none."""

    @abc.abstractmethod
    def delete(self, strategy_id: str) -> None:
        """Remove the strategy; :class:`UnknownStrategyError` if there is none."""

    @abc.abstractmethod
    def record_outcome(self, strategy_id: str, success: bool) -> None:
        """Count one more success (or failure) of the strategy, atomically (several cells
        may count at once)."""

    @abc.abstractmethod
    def list(self, cell: str | None = None, task: str | None = None) -> list[StrategyInfo]:
        """Every strategy (of ``cell``, of ``task``) without its arrays, oldest first."""

    def revision(self) -> Any:
        """Something that changes whenever the store's content may have (any write, by anyone),
        or None when the store cannot tell: a caller that keeps what it read compares it before
        reading again. (Outcome counts are writes too.)"""
        return None

    def ids(self, cell: str, task: str) -> list[tuple[str, tuple[str, ...]]]:
        """``(id, label path)`` of every strategy of ``cell``'s ``task``, oldest first: what a
        caller that keeps strategies checks for changes (nothing else is read). A store may
        override it with a narrower query."""
        return [(i.id, i.labels) for i in self.list(cell, task)]

    @abc.abstractmethod
    def find(self, cell: str, task: str, labels: Sequence[str] | None = None, demos: bool = True) -> list[Strategy]:
        """Every strategy of ``cell``'s ``task``, oldest first: what LWR generalises over.
        ``labels``: only those whose label path starts with it; ``demos=False``: without their
        demonstrations (``demo`` None; the rest is read and checked whole)."""

    @abc.abstractmethod
    def export(self, cell: str | None = None, task: str | None = None) -> list[Strategy]:
        """Every strategy (of ``cell``, of ``task``) whole, from one consistent snapshot."""

    @abc.abstractmethod
    def import_strategies(self, strategies: Iterable[Strategy], replace: bool = False) -> int:
        """Store all of ``strategies`` in one transaction, or none: :class:`DuplicateStrategyError`
        naming the ids already present unless ``replace`` (then those are overwritten,
        outcome counts included). Returns how many were stored."""

    def near(self, cell: str, task: str, context: Any, k: int | None = None,
             labels: Sequence[str] | None = None, demos: bool = True) -> list[Neighbour]:
        """The strategies of ``cell``'s ``task`` (label path starting with ``labels``) by
        Euclidean distance of their context to ``context``, nearest first; the ``k`` nearest
        if given; ``demos`` as for :meth:`find`. A server database may override this with an
        indexed query."""
        query = _float_array(context, "context")
        if query.ndim != 1:
            raise StrategyError(f"context: must be a vector, not shape {list(query.shape)}")
        if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 1):
            raise StrategyError(f"k: must be a whole number >= 1, not {k!r}")
        found = self.find(cell, task, labels, demos)
        if found and found[0].context.shape != query.shape:
            raise StrategyError(f"context: has {query.shape[0]} entries, the strategies of {cell}/{task} "
                                f"have {found[0].context.shape[0]}")
        if not found:
            return []
        distances = np.linalg.norm(np.stack([s.context for s in found]) - query, axis=1)
        order = np.argsort(distances, kind="stable")[: k or len(found)]
        return [Neighbour(found[i], float(distances[i])) for i in order]

    @abc.abstractmethod
    def close(self) -> None:
        """Release the store's resources (connections); the data stays."""

    def __enter__(self) -> StrategyStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- SQLite ------------------------------------------------------------------------------------

# Portable SQL: TEXT, INTEGER and BLOB (bytea on a server), UUID text keys, ISO-8601 UTC times;
# the array rows carry their shape, so nothing depends on SQLite's dynamic typing.
_SCHEMA = (
    "CREATE TABLE schema_version (version INTEGER NOT NULL)",
    """CREATE TABLE strategies (
        id TEXT PRIMARY KEY,
        cell TEXT NOT NULL,
        task TEXT NOT NULL,
        created_at TEXT NOT NULL,
        labels TEXT NOT NULL,
        context_dim INTEGER NOT NULL,
        meta TEXT NOT NULL,
        successes INTEGER NOT NULL DEFAULT 0 CHECK (successes >= 0),
        failures INTEGER NOT NULL DEFAULT 0 CHECK (failures >= 0),
        digest TEXT NOT NULL
    )""",
    "CREATE INDEX strategies_by_task ON strategies (cell, task, created_at)",
    """CREATE TABLE arrays (
        strategy_id TEXT NOT NULL REFERENCES strategies (id) ON DELETE CASCADE,
        part TEXT NOT NULL CHECK (part IN ('context', 'dmp', 'demo')),
        name TEXT NOT NULL,
        shape TEXT NOT NULL,
        sha256 TEXT NOT NULL,
        data BLOB NOT NULL,
        PRIMARY KEY (strategy_id, part, name)
    )""",
)


class _Undecodable(bytes):
    """A TEXT value that is not UTF-8: held as bytes, so validation refuses it with its row."""


def _text(raw: bytes) -> str | _Undecodable:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return _Undecodable(raw)


@dataclass(frozen=True)
class _Stored:
    """One array row as read: its shape, its sha256, its values (None when not fetched)."""

    shape: list[int]
    sha256: str
    array: np.ndarray | None


def _info_header(info: StrategyInfo) -> dict[str, Any]:
    """The scalar fields a strategy's digest covers (as :meth:`Strategy._header`)."""
    return {"v": SCHEMA_VERSION, "id": info.id, "cell": info.cell, "task": info.task,
            "created_at": info.created_at, "labels": list(info.labels), "meta": info.meta}


_INFO_COLUMNS = "id, cell, task, created_at, labels, context_dim, meta, successes, failures, digest"
# what reads select: the rowid names a row whose id itself is unreadable
_READ_COLUMNS = f"rowid, {_INFO_COLUMNS}"


def _whole_for_writing(s: Strategy) -> None:
    if s.demo is None:
        raise StrategyError(f"strategy {s.id}: has no demonstration (read with demos=False); a stored "
                            "strategy keeps the demonstration it was learnt from")


class SqliteStore(StrategyStore):
    """A :class:`StrategyStore` in one SQLite file.

    WAL journal: readers never wait for the writer and see each commit as soon as it is made
    (another process's :meth:`near` finds a strategy the moment :meth:`add` returned);
    ``synchronous=FULL``: each commit is fsynced before it returns, so a demonstration an
    operator just taught survives a power cut, not only a killed process (WAL with NORMAL
    keeps the file intact but may lose the last commits); ``busy_timeout``: a writer waits
    up to :data:`BUSY_TIMEOUT_MS` for another process's transaction instead of failing.
    Every write is one ``BEGIN IMMEDIATE`` transaction.

    ``create=False`` refuses a missing file instead of making a new store. The file must be on a
    local file system (WAL needs shared memory between the processes).
    """

    def __init__(self, path: str | Path, *, create: bool = True, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._commits = 0
        if not create and not self.path.exists():
            raise StoreError(f"{self.path}: no such strategy store")
        if self.path.is_dir():
            raise StoreError(f"{self.path}: is a directory, not a strategy store")
        if self.path.exists() and not self.path.is_file():
            # SQLite would open a FIFO or a device and block or read garbage
            raise StoreError(f"{self.path}: not a regular file, not a strategy store")
        uri = self.path.resolve().as_uri() + ("?mode=rwc" if create else "?mode=rw")
        try:
            self._db = sqlite3.connect(uri, uri=True, timeout=busy_timeout_ms / 1000, isolation_level=None,
                                       check_same_thread=False)
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: cannot open: {exc}") from None
        # a tampered TEXT column that is not UTF-8 would fail the whole fetch, row unknown
        self._db.text_factory = _text
        try:
            self._setup(busy_timeout_ms, create)
        except BaseException:
            self._db.close()
            raise

    def __repr__(self) -> str:
        return f"SqliteStore({str(self.path)!r})"

    # -- connection and schema

    def _setup(self, busy_timeout_ms: int, create: bool) -> None:
        with self._errors("open"):
            self._db.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")
            # any read of a file that is not SQLite fails here ("file is not a database")
            tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not tables and not create:
                raise StoreError(f"{self.path}: an empty SQLite database, not a strategy store")
            if tables and "schema_version" not in tables:
                raise StoreError(f"{self.path}: an SQLite database but not a strategy store "
                                 f"(tables {', '.join(sorted(tables))}; no schema_version)")
            mode = self._db.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError(f"{self.path}: cannot use a write-ahead log (journal mode {mode})")
            self._db.execute("PRAGMA synchronous = FULL")
            self._db.execute("PRAGMA foreign_keys = ON")
            if not tables:
                with self._write():
                    # another process may have created it meanwhile: look again under the lock
                    if not self._db.execute("SELECT 1 FROM sqlite_master WHERE name = 'schema_version'").fetchone():
                        for statement in _SCHEMA:
                            self._db.execute(statement)
                        self._db.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
            rows = self._db.execute("SELECT version FROM schema_version").fetchall()
        if len(rows) != 1 or isinstance(rows[0][0], bool) or not isinstance(rows[0][0], int):
            raise StoreError(f"{self.path}: damaged strategy store: schema_version must hold one number")
        version = rows[0][0]
        if version > SCHEMA_VERSION:
            raise StoreError(f"{self.path}: strategy store schema version {version} is newer than this "
                             f"petricell's ({SCHEMA_VERSION}); upgrade petricell")
        if version < 1:
            raise StoreError(f"{self.path}: damaged strategy store: schema version {version}")

    @contextlib.contextmanager
    def _errors(self, doing: str) -> Iterator[None]:
        try:
            yield
        except sqlite3.DatabaseError as exc:
            text = str(exc)
            if "not a database" in text:
                raise StoreError(f"{self.path}: not an SQLite database") from None
            if "locked" in text or "busy" in text:
                raise StoreError(f"{self.path}: {doing}: the store stayed locked by another process "
                                 f"for longer than the busy timeout") from None
            raise StoreError(f"{self.path}: {doing}: {text}") from None
        except MemoryError:
            raise StoreError(f"{self.path}: {doing}: out of memory") from None

    @contextlib.contextmanager
    def _write(self) -> Iterator[None]:
        # IMMEDIATE takes the write lock up front, so two writers queue on busy_timeout
        # instead of one failing half-way when it upgrades a read lock
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            if self._db.in_transaction:  # SQLite may have rolled back already (disk full, I/O error)
                self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")
        self._commits += 1

    def revision(self) -> tuple[int, int]:
        """SQLite's ``data_version`` (it changes when another connection commits) and this
        store's own commits."""
        with self._lock, self._errors("read"):
            return int(self._db.execute("PRAGMA data_version").fetchone()[0]), self._commits

    @contextlib.contextmanager
    def _read(self) -> Iterator[None]:
        # one snapshot for a whole read: a strategy is never seen half-deleted
        self._db.execute("BEGIN")
        try:
            yield
        finally:
            self._db.execute("COMMIT")

    def close(self) -> None:
        """Close the connection (the store stays valid on disk)."""
        with self._lock:
            self._db.close()

    # -- writes

    def _insert(self, s: Strategy) -> None:
        self._db.execute(
            f"INSERT INTO strategies ({_INFO_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (s.id, s.cell, s.task, s.created_at, _canonical(list(s.labels)), int(s.context.shape[0]),
             _canonical(s.meta), s.successes, s.failures, s.digest()))
        self._db.executemany(
            "INSERT INTO arrays (strategy_id, part, name, shape, sha256, data) VALUES (?, ?, ?, ?, ?, ?)",
            [(s.id, part, name, _canonical(list(a.shape)), _array_hash(a), a.astype("<f8", copy=False).tobytes())
             for part, name, a in s._arrays()])

    def _check_dim(self, s: Strategy, pending: dict[tuple[str, str], int]) -> None:
        key = (s.cell, s.task)
        if key not in pending:
            row = self._db.execute("SELECT context_dim FROM strategies WHERE cell = ? AND task = ? LIMIT 1",
                                   key).fetchone()
            pending[key] = row[0] if row else s.context.shape[0]
        if pending[key] != s.context.shape[0]:
            raise StrategyError(f"strategy {s.id}: context has {s.context.shape[0]} entries, the strategies of "
                                f"{s.cell}/{s.task} have {pending[key]}")

    def add(self, strategy: Strategy) -> str:
        if not isinstance(strategy, Strategy):
            raise StrategyError(f"add: expected a Strategy, not {type(strategy).__name__}")
        _whole_for_writing(strategy)
        with self._lock, self._errors("add"), self._write():
            if self._db.execute("SELECT 1 FROM strategies WHERE id = ?", (strategy.id,)).fetchone():
                raise DuplicateStrategyError(f"{self.path}: strategy {strategy.id} is already in the store")
            self._check_dim(strategy, {})
            self._insert(strategy)
        return strategy.id

    def delete(self, strategy_id: str) -> None:
        _uuid(strategy_id)
        with self._lock, self._errors("delete"), self._write():
            self._db.execute("DELETE FROM arrays WHERE strategy_id = ?", (strategy_id,))
            if self._db.execute("DELETE FROM strategies WHERE id = ?", (strategy_id,)).rowcount == 0:
                raise UnknownStrategyError(f"{self.path}: no strategy {strategy_id}")

    def record_outcome(self, strategy_id: str, success: bool) -> None:
        _uuid(strategy_id)
        if not isinstance(success, (bool, np.bool_)):
            raise StrategyError(f"success: must be True or False, not {success!r}")
        column = "successes" if success else "failures"
        with self._lock, self._errors("record outcome"), self._write():
            # the increment happens in the database, so concurrent counters never lose one
            cursor = self._db.execute(f"UPDATE strategies SET {column} = {column} + 1 WHERE id = ?", (strategy_id,))
            if cursor.rowcount == 0:
                raise UnknownStrategyError(f"{self.path}: no strategy {strategy_id}")

    def import_strategies(self, strategies: Iterable[Strategy], replace: bool = False) -> int:
        batch = list(strategies)
        seen: set[str] = set()
        for s in batch:
            if not isinstance(s, Strategy):
                raise StrategyError(f"import: expected Strategy objects, not {type(s).__name__}")
            _whole_for_writing(s)
            if s.id in seen:
                raise DuplicateStrategyError(f"import: strategy {s.id} is given twice")
            seen.add(s.id)
        with self._lock, self._errors("import"), self._write():
            present = [s.id for s in batch
                       if self._db.execute("SELECT 1 FROM strategies WHERE id = ?", (s.id,)).fetchone()]
            if present and not replace:
                more = f" and {len(present) - 3} more" if len(present) > 3 else ""
                raise DuplicateStrategyError(f"{self.path}: {len(present)} strategies are already in the store "
                                             f"({', '.join(present[:3])}{more}); import with replace (--replace) to "
                                             "overwrite them")
            for sid in present:
                self._db.execute("DELETE FROM arrays WHERE strategy_id = ?", (sid,))
                self._db.execute("DELETE FROM strategies WHERE id = ?", (sid,))
            dims: dict[tuple[str, str], int] = {}
            for s in batch:
                self._check_dim(s, dims)
                self._insert(s)
        return len(batch)

    # -- reads

    def _bad(self, sid: object, message: str) -> StoreError:
        return StoreError(f"{self.path}: strategy {sid}: damaged or tampered row: {message}")

    def _info(self, row: tuple[Any, ...]) -> tuple[StrategyInfo, int, str]:
        rowid, sid, cell, task, created_at, labels, dim, meta, successes, failures, digest = row
        shown = sid if isinstance(sid, str) and _UUID_LIKE.fullmatch(sid) else f"with an unreadable id (row {rowid})"
        try:
            _uuid(sid)
            for what, value in (("labels", labels), ("meta", meta), ("digest", digest)):
                if not isinstance(value, str):
                    raise StrategyError(f"{what}: stored as {type(value).__name__}, not text")
            try:
                labels_v, meta_v = json.loads(labels), json.loads(meta)
            except (ValueError, RecursionError):
                raise StrategyError("labels or meta: not JSON") from None
            if not isinstance(labels_v, list):
                raise StrategyError("labels: not a list")
            if isinstance(dim, bool) or not isinstance(dim, int) or not 1 <= dim <= MAX_CONTEXT:
                raise StrategyError(f"context_dim: {dim!r}")
            info = StrategyInfo(sid, _plain_name(cell, "cell"), _plain_name(task, "task"), _timestamp(created_at),
                                _labels(labels_v), np.zeros(0), _meta(meta_v), _count(successes, "successes"),
                                _count(failures, "failures"))
        except StrategyError as exc:
            raise self._bad(shown, str(exc)) from None
        return info, dim, digest

    def _arrays_of(self, ids: Sequence[str], demos: bool) -> dict[str, dict[tuple[str, str], _Stored]]:
        out: dict[str, dict[tuple[str, str], _Stored]] = {sid: {} for sid in ids}
        for chunk in range(0, len(ids), 500):  # SQLite's bound-parameter limit
            part_ids = ids[chunk: chunk + 500]
            marks = ",".join("?" * len(part_ids))
            rows = self._db.execute(
                # an oversized blob is not fetched at all (its length is enough to refuse it), nor
                # a demonstration not asked for (its sha256 still enters the strategy's digest)
                f"SELECT strategy_id, part, name, shape, sha256, typeof(data), length(data), "
                f"CASE WHEN length(data) <= ? AND (part != 'demo' OR ?) THEN data END "
                f"FROM arrays WHERE strategy_id IN ({marks})",
                (MAX_STRATEGY_BYTES, int(demos), *part_ids))
            for sid, part, name, shape, sha, kind, length, data in rows:
                try:
                    out[sid][(str(part), str(name))] = self._array(part, name, shape, sha, kind, length, data,
                                                                   demos or part != "demo")
                except StrategyError as exc:
                    raise self._bad(sid, str(exc)) from None
        return out

    @staticmethod
    def _array(part: Any, name: Any, shape: Any, sha: Any, kind: Any, length: Any, data: Any,
               wanted: bool) -> _Stored:
        where = f"array {part}.{name}"
        if kind != "blob" or (wanted and not isinstance(data, bytes)):
            raise StrategyError(f"{where}: data is {kind}, not a blob within {MAX_STRATEGY_BYTES:,} bytes")
        try:
            dims = json.loads(shape) if isinstance(shape, str) else None
        except ValueError:
            dims = None
        if not isinstance(dims, list) or len(dims) > MAX_NDIM or not all(
                isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= MAX_STRATEGY_BYTES for d in dims):
            raise StrategyError(f"{where}: shape {shape!r} is not a list of sizes")
        if math.prod(dims) * 8 != length:
            raise StrategyError(f"{where}: {length:,} bytes for shape {dims}")
        if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
            raise StrategyError(f"{where}: sha256 {sha!r} is not a sha256")
        if not wanted:
            return _Stored(dims, sha, None)
        a = np.frombuffer(data, dtype="<f8").reshape(dims)
        if _array_hash(a) != sha:
            raise StrategyError(f"{where}: data does not match its sha256")
        return _Stored(dims, sha, a)

    def _whole(self, rows: Sequence[tuple[Any, ...]], demos: bool = True) -> list[Strategy]:
        infos = [self._info(row) for row in rows]
        arrays = self._arrays_of([info.id for info, _dim, _digest in infos], demos)
        out = []
        for info, dim, digest in infos:
            mine = arrays[info.id]
            try:
                unknown = sorted(f"{p}.{n}" for p, n in mine if p not in ("context", "dmp", "demo")
                                 or (p == "demo" and n not in _DEMO_ARRAYS) or (p == "context" and n != "context"))
                if unknown:
                    raise StrategyError(f"unexpected array(s) {', '.join(unknown)}")
                context = mine.get(("context", "context"))
                if context is None:
                    raise StrategyError("its context array is missing")
                if context.array is None or context.array.shape != (dim,):
                    raise StrategyError(f"context has shape {context.shape}, context_dim says {dim}")
                missing = [n for n in _DEMO_ARRAYS if ("demo", n) not in mine]
                if missing:
                    raise StrategyError(f"demonstration array(s) {', '.join(missing)} missing")
                listed = sorted(mine.items(), key=lambda item: _order(*item[0]))
                if _digest(_info_header(info), [(p, n, a.shape, a.sha256) for (p, n), a in listed]) != digest:
                    raise StrategyError("its content does not match the digest stored with it")
                demo = Demonstration(**{n: mine["demo", n].array for n in _DEMO_ARRAYS}) if demos else None
                s = Strategy(id=info.id, cell=info.cell, task=info.task, context=context.array, labels=info.labels,
                             dmp={n: a.array for (p, n), a in mine.items() if p == "dmp"}, demo=demo,
                             meta=info.meta, created_at=info.created_at, successes=info.successes,
                             failures=info.failures)
            except StrategyError as exc:
                raise self._bad(info.id, str(exc)) from None
            out.append(s)
        return out

    @staticmethod
    def _where(cell: str | None, task: str | None) -> tuple[str, tuple[str, ...]]:
        clauses, params = [], []
        if cell is not None:
            clauses.append("cell = ?")
            params.append(_plain_name(cell, "cell"))
        if task is not None:
            clauses.append("task = ?")
            params.append(_plain_name(task, "task"))
        return (" WHERE " + " AND ".join(clauses)) if clauses else "", tuple(params)

    def get(self, strategy_id: str) -> Strategy:
        _uuid(strategy_id)
        with self._lock, self._errors("read"), self._read():
            rows = self._db.execute(f"SELECT {_READ_COLUMNS} FROM strategies WHERE id = ?", (strategy_id,)).fetchall()
            if not rows:
                raise UnknownStrategyError(f"{self.path}: no strategy {strategy_id}")
            return self._whole(rows)[0]

    def list(self, cell: str | None = None, task: str | None = None) -> list[StrategyInfo]:
        where, params = self._where(cell, task)
        with self._lock, self._errors("list"), self._read():
            rows = self._db.execute(f"SELECT {_READ_COLUMNS} FROM strategies{where} ORDER BY created_at, id",
                                    params).fetchall()
            infos = [self._info(row) for row in rows]
            contexts = self._arrays_of_context([info.id for info, _, _ in infos])
        out = []
        for info, dim, _digest in infos:
            context = contexts.get(info.id)
            if context is None or context.shape != (dim,) or not np.isfinite(context).all():
                raise self._bad(info.id, "its context array is missing, of the wrong length or not finite")
            out.append(StrategyInfo(info.id, info.cell, info.task, info.created_at, info.labels, _frozen(context),
                                    info.meta, info.successes, info.failures))
        return out

    def ids(self, cell: str, task: str) -> list[tuple[str, tuple[str, ...]]]:
        where, params = self._where(cell, task)
        with self._lock, self._errors("list"), self._read():
            rows = self._db.execute(f"SELECT id, labels FROM strategies{where} ORDER BY created_at, id",
                                    params).fetchall()
        out = []
        for sid, labels in rows:
            try:
                _uuid(sid)
                value = json.loads(labels) if isinstance(labels, str) else None
                out.append((sid, _labels(value)))
            except (StrategyError, ValueError, RecursionError):
                raise self._bad(sid if isinstance(sid, str) else "?", "its id or labels are unreadable") from None
        return out

    def _arrays_of_context(self, ids: Sequence[str]) -> dict[str, np.ndarray]:
        out = {}
        for chunk in range(0, len(ids), 500):
            part_ids = ids[chunk: chunk + 500]
            marks = ",".join("?" * len(part_ids))
            for sid, data in self._db.execute(
                    f"SELECT strategy_id, CASE WHEN typeof(data) = 'blob' AND length(data) <= ? THEN data END "
                    f"FROM arrays WHERE part = 'context' AND strategy_id IN ({marks})",
                    (MAX_CONTEXT * 8, *part_ids)):
                if isinstance(data, bytes) and len(data) % 8 == 0:
                    out[sid] = np.frombuffer(data, dtype="<f8")
        return out

    def find(self, cell: str, task: str, labels: Sequence[str] | None = None, demos: bool = True) -> list[Strategy]:
        prefix = _labels(labels) if labels is not None else ()
        where, params = self._where(cell, task)
        with self._lock, self._errors("find"), self._read():
            rows = self._db.execute(f"SELECT {_READ_COLUMNS} FROM strategies{where} ORDER BY created_at, id",
                                    params).fetchall()
            found = self._whole(rows, demos)
        return [s for s in found if s.labels[: len(prefix)] == prefix]

    def export(self, cell: str | None = None, task: str | None = None) -> list[Strategy]:
        where, params = self._where(cell, task)
        with self._lock, self._errors("export"), self._read():
            rows = self._db.execute(f"SELECT {_READ_COLUMNS} FROM strategies{where} ORDER BY created_at, id",
                                    params).fetchall()
            return self._whole(rows)

    def integrity(self) -> list[str]:
        """SQLite's ``PRAGMA integrity_check`` of the file: ``["ok"]`` when it is sound."""
        with self._lock, self._errors("check"):
            return [str(r[0]) for r in self._db.execute("PRAGMA integrity_check")]
