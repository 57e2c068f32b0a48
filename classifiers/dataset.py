"""The dataset format: labelled feature vectors in a directory, appended to atomically.

A dataset is a directory::

    DATASET/
      manifest.json           what the data are (see below), and which .npz holds them
      samples-000003.npz      the arrays (the manifest names the current file)
      .lock                   taken while appending

``samples-*.npz`` (loaded with ``allow_pickle=False``) holds, for ``n`` samples:

- ``X``: float64 (n, n_features), finite; columns in the order of ``features``;
- ``y``: labels (n,), int64 or unicode strings;
- ``sample_id``: int64 (n,), unique: the writer's key against duplicates (a campaign uses a
  deterministic id per episode, so a resumed run skips what is already there);
- optional extra per-sample columns (n,), numeric or strings, e.g. ``seed``.

``manifest.json`` has ``format`` ("petricell.dataset"), ``format_version`` (1), ``name``,
``task``, ``protocol`` (free-form object), ``seeds`` (list of int), ``sim_version`` (string
or null), ``features`` (objects ``{name, sensor, channel, unit}``, name = ``sensor.channel``,
e.g. ``wrist.fx`` .. ``fixture.mz``), ``labels`` (the declared label set), ``counts`` (samples
per label, keys as strings), ``n_samples``, ``revision`` (appends so far), ``metadata``
(free-form object) and ``data`` (``file``, ``sha256``, ``arrays``: shape and dtype of each).

Appending writes a new ``samples-<revision>.npz`` (temp file, fsync, rename), then the new
manifest the same way, then removes the old arrays. A writer killed at any point leaves the
previous or the new dataset, never a mix; stray files are ignored by the loader and removed by
the next append.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import json
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from classifiers import safeload
from classifiers.errors import DatasetError
from classifiers.spec import feature_unit, split_feature
from petri import limits
from petri.durable import atomic_write_bytes, fsync_dir

DATASET_FORMAT = "petricell.dataset"
FORMAT_VERSION = 1
MANIFEST_FILE = "manifest.json"
LOCK_FILE = ".lock"
REQUIRED_ARRAYS = ("X", "y", "sample_id")
_DATA_FILE = re.compile(r"samples-\d{6,}\.npz")
# how often a load reads the manifest again when an append replaced it meanwhile
_READ_ATTEMPTS = 20


@dataclass(frozen=True)
class Dataset:
    """A loaded, validated dataset."""

    path: Path
    manifest: dict[str, Any]
    X: np.ndarray
    y: np.ndarray
    sample_id: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def features(self) -> tuple[str, ...]:
        """Feature names ``sensor.channel`` in column order."""
        return tuple(f["name"] for f in self.manifest["features"])

    @property
    def labels(self) -> list[Any]:
        """The declared label set."""
        return list(self.manifest["labels"])

    def __len__(self) -> int:
        return int(self.X.shape[0])


def feature_entries(names: Sequence[str]) -> list[dict[str, Any]]:
    """Manifest ``features`` entries for names ``sensor.channel``."""
    out = []
    for name in names:
        sensor, channel = split_feature(name)
        out.append({"name": name, "sensor": sensor, "channel": channel, "unit": feature_unit(name)})
    return out


#: what a dataset name may be: it names files (``eval-<name>``), so never a path
NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")


def valid_name(name: str) -> bool:
    """Whether ``name`` is a plain dataset name: letters, digits, ``_ - .``, not starting with
    a dot, at most 128 characters (no ``/``, no ``..``, nothing a path could be made of)."""
    return bool(NAME.fullmatch(name))


# -- loading -------------------------------------------------------------------------------


def _manifest_path(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    p = Path(path)
    if p.name == MANIFEST_FILE and p.is_file():
        return p.parent, p
    if not p.exists():
        raise DatasetError(f"{p}: no such dataset")
    if not p.is_dir():
        raise DatasetError(f"{p}: not a dataset directory (expected a directory with {MANIFEST_FILE})")
    return p, p / MANIFEST_FILE


def read_manifest(path: str | os.PathLike[str]) -> tuple[Path, dict[str, Any]]:
    """Parse and check the manifest of the dataset at ``path``; returns (directory, manifest)."""
    root, mpath = _manifest_path(path)
    try:
        # bounded, regular files only, located depth and syntax errors (classifiers.safeload)
        m = safeload.read_json(mpath, DatasetError, MANIFEST_FILE)
    except FileNotFoundError:
        raise DatasetError(f"{mpath}: missing (not a dataset directory)") from None
    _check_manifest(m, mpath)
    return root, m


def _check_manifest(m: Any, mpath: Path) -> None:
    def fail(key: str, msg: str) -> DatasetError:
        return DatasetError(f"{mpath}: key '{key}' {msg}")

    if not isinstance(m, dict):
        raise DatasetError(f"{mpath}: top level must be an object")

    def need(key: str, kind: type | tuple[type, ...], where: Mapping[str, Any] = m, prefix: str = "") -> Any:
        if key not in where:
            raise DatasetError(f"{mpath}: missing key '{prefix}{key}'")
        v = where[key]
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise fail(prefix + key, f"has the wrong type ({type(v).__name__})")
        return v

    if need("format", str) != DATASET_FORMAT:
        raise fail("format", f"is {m['format']!r}, expected {DATASET_FORMAT!r}")
    if need("format_version", int) != FORMAT_VERSION:
        raise fail("format_version", f"is {m['format_version']}, this petricell reads {FORMAT_VERSION}")
    if not valid_name(need("name", str)):
        raise fail("name", "must be a plain name (letters, digits, '_', '-', '.'; not a path): it names "
                   "files such as the eval-<name> folder")
    need("task", str)
    need("protocol", dict)
    seeds = need("seeds", list)
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise fail("seeds", "must list integers")
    if m.get("sim_version") is not None and not isinstance(m["sim_version"], str):
        raise fail("sim_version", "must be a string or null")
    need("metadata", dict)
    features = need("features", list)
    if not features:
        raise fail("features", "must list at least one feature")
    names = []
    for i, f in enumerate(features):
        key = f"features[{i}]"
        if not isinstance(f, dict) or not isinstance(f.get("name"), str):
            raise fail(key, "must be an object with a string 'name'")
        try:
            sensor, channel = split_feature(f["name"])
        except ValueError as exc:
            raise fail(key, str(exc)) from None
        if f.get("sensor") != sensor or f.get("channel") != channel:
            raise fail(key, f"sensor/channel {f.get('sensor')!r}/{f.get('channel')!r} disagree with name {f['name']!r}")
        names.append(f["name"])
    if len(set(names)) != len(names):
        raise fail("features", "has duplicate names")
    labels = need("labels", list)
    if not labels or len(set(map(json.dumps, labels))) != len(labels):
        raise fail("labels", "must list distinct labels")
    if not (all(isinstance(v, str) for v in labels) or all(isinstance(v, int) and not isinstance(v, bool) for v in labels)):
        raise fail("labels", "must be all strings or all integers")
    counts = need("counts", dict)
    if set(counts) != {str(v) for v in labels} or not all(
        isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts.values()
    ):
        raise fail("counts", "must give a non-negative count for every label")
    n = need("n_samples", int)
    if n < 0 or sum(counts.values()) != n:
        raise fail("counts", f"add up to {sum(counts.values())}, but 'n_samples' is {n}")
    need("revision", int)
    data = need("data", dict)
    file = need("file", str, data, "data.")
    if not _DATA_FILE.fullmatch(file):
        raise fail("data.file", f"must be a file name samples-NNNNNN.npz, got {file!r}")
    sha = need("sha256", str, data, "data.")
    if not re.fullmatch(r"[0-9a-f]{64}", sha):
        raise fail("data.sha256", "is not a sha256 hex digest")
    arrays = need("arrays", dict, data, "data.")
    for name in REQUIRED_ARRAYS:
        if name not in arrays:
            raise DatasetError(f"{mpath}: missing key 'data.arrays.{name}'")


def load_dataset(path: str | os.PathLike[str]) -> Dataset:
    """Load and validate the dataset at ``path`` (its directory or its ``manifest.json``).

    Raises :class:`DatasetError` naming the file and key on the first problem found. Reading
    takes no lock (a shipped dataset may be read-only): an append that lands between reading the
    manifest and its arrays removes the arrays it named, so the load reads the new manifest again.
    """
    max_bytes = limits.limit("DATASET_BYTES")
    for _ in range(_READ_ATTEMPTS):
        root, m = read_manifest(path)
        mpath = root / MANIFEST_FILE
        dpath = root / m["data"]["file"]
        try:
            blob = safeload.read_blob(dpath, max_bytes, DatasetError, "the samples file")
            break
        except FileNotFoundError:
            if read_manifest(path)[1]["data"]["file"] == m["data"]["file"]:
                raise DatasetError(f"{dpath}: missing (named by {mpath} key 'data.file')") from None
    else:
        raise DatasetError(f"{mpath}: replaced {_READ_ATTEMPTS} times while being read (appends too fast to load)")
    digest = hashlib.sha256(blob).hexdigest()
    if digest != m["data"]["sha256"]:
        raise DatasetError(f"{dpath}: sha256 does not match {mpath} key 'data.sha256' (corrupted or replaced)")
    # every array's header checked before it is allocated, no pickle
    arrays = safeload.read_npz(blob, dpath, max_bytes, DatasetError)
    _check_arrays(arrays, m, dpath, mpath)
    extra = {k: v for k, v in arrays.items() if k not in REQUIRED_ARRAYS}
    return Dataset(root, m, arrays["X"], arrays["y"], arrays["sample_id"], extra)


def _check_arrays(arrays: Mapping[str, np.ndarray], m: Mapping[str, Any], dpath: Path, mpath: Path) -> None:
    for name in REQUIRED_ARRAYS:
        if name not in arrays:
            raise DatasetError(f"{dpath}: missing array {name!r}")
    declared = m["data"]["arrays"]
    if set(declared) != set(arrays):
        raise DatasetError(f"{dpath}: holds arrays {sorted(arrays)}, {mpath} key 'data.arrays' lists {sorted(declared)}")
    X, y, ids = arrays["X"], arrays["y"], arrays["sample_id"]
    n_features = len(m["features"])
    if X.ndim != 2 or X.shape[1] != n_features:
        raise DatasetError(f"{dpath}: array 'X' has shape {X.shape}, expected (n, {n_features}) for the manifest's features")
    if X.dtype != np.float64:
        raise DatasetError(f"{dpath}: array 'X' has dtype {X.dtype}, expected float64")
    n = X.shape[0]
    for name, a in arrays.items():
        if name != "X" and (a.ndim != 1 or a.shape[0] != n):
            raise DatasetError(f"{dpath}: array {name!r} has shape {a.shape}, expected ({n},) like the rows of 'X'")
        if a.dtype.kind not in "biufU":
            raise DatasetError(f"{dpath}: array {name!r} has unsupported dtype {a.dtype}")
        d = declared[name]
        if not isinstance(d, dict) or d.get("shape") != list(a.shape) or d.get("dtype") != a.dtype.str:
            raise DatasetError(f"{mpath}: key 'data.arrays.{name}' says {d}, the file has {a.dtype.str}{list(a.shape)}")
    bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
    if bad.size:
        raise DatasetError(f"{dpath}: array 'X' has NaN or infinity in row {int(bad[0])} ({bad.size} rows)")
    if ids.dtype != np.int64:
        raise DatasetError(f"{dpath}: array 'sample_id' has dtype {ids.dtype}, expected int64")
    if np.unique(ids).size != n:
        raise DatasetError(f"{dpath}: array 'sample_id' has duplicates")
    if m["n_samples"] != n:
        raise DatasetError(f"{mpath}: key 'n_samples' is {m['n_samples']}, the arrays hold {n} samples")
    labels = m["labels"]
    string_labels = isinstance(labels[0], str)
    if not (y.dtype.kind == "U" if string_labels else y.dtype == np.int64):
        raise DatasetError(
            f"{dpath}: array 'y' has dtype {y.dtype}, but {mpath} key 'labels' are {'strings' if string_labels else 'integers'}"
        )
    values, counts = np.unique(y, return_counts=True)
    unknown = [v.item() for v in values if v.item() not in labels]
    if unknown:
        raise DatasetError(f"{dpath}: array 'y' has labels {unknown} not in {mpath} key 'labels'")
    actual = {str(v.item()): int(c) for v, c in zip(values, counts, strict=True)}
    for label in labels:
        if m["counts"][str(label)] != actual.get(str(label), 0):
            raise DatasetError(
                f"{mpath}: key 'counts.{label}' is {m['counts'][str(label)]}, the arrays hold {actual.get(str(label), 0)}"
            )


# -- writing -------------------------------------------------------------------------------


def create_dataset(
    path: str | os.PathLike[str],
    *,
    features: Sequence[str],
    labels: Sequence[str] | Sequence[int],
    name: str | None = None,
    task: str = "classification",
    protocol: Mapping[str, Any] | None = None,
    seeds: Sequence[int] = (),
    sim_version: str | None = None,
    metadata: Mapping[str, Any] | None = None,
    extra_columns: Mapping[str, str] | None = None,
) -> DatasetWriter:
    """Create an empty dataset at ``path`` (must not exist or be an empty directory).

    ``extra_columns`` maps optional per-sample column names to numpy dtype strings
    (e.g. ``{"seed": "int64"}``); every append must then give them.
    """
    root = Path(path)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise DatasetError(f"{root}: already exists; open it with DatasetWriter.open to append")
    if name is not None and not valid_name(name):
        raise DatasetError(f"{root}: dataset name {name!r} is not a plain name (letters, digits, '_', '-', '.')")
    if name is None and not valid_name(root.name):
        raise DatasetError(f"{root}: the directory's name is not a plain name; give name=")
    labels = list(labels)
    if not labels or not (all(isinstance(v, str) for v in labels) or all(isinstance(v, int) and not isinstance(v, bool) for v in labels)):
        raise DatasetError(f"{root}: labels must be a non-empty list of all strings or all integers")
    if len(set(labels)) != len(labels):
        raise DatasetError(f"{root}: labels must be distinct")
    try:
        entries = feature_entries(list(features))
    except ValueError as exc:
        raise DatasetError(f"{root}: {exc}") from None
    if not entries or len({e["name"] for e in entries}) != len(entries):
        raise DatasetError(f"{root}: features must be distinct names, at least one")
    y_dtype = np.dtype("<U1") if isinstance(labels[0], str) else np.dtype(np.int64)
    arrays: dict[str, np.ndarray] = {
        "X": np.zeros((0, len(entries)), dtype=np.float64),
        "y": np.zeros(0, dtype=y_dtype),
        "sample_id": np.zeros(0, dtype=np.int64),
    }
    for col, dtype in (extra_columns or {}).items():
        if col in REQUIRED_ARRAYS or not col.isidentifier():
            raise DatasetError(f"{root}: invalid extra column name {col!r}")
        try:
            dt = np.dtype(dtype)
        except TypeError as exc:
            raise DatasetError(f"{root}: extra column {col!r}: {exc}") from None
        if dt.kind not in "biufU":
            raise DatasetError(f"{root}: extra column {col!r} has unsupported dtype {dt}")
        arrays[col] = np.zeros(0, dtype=dt)
    manifest: dict[str, Any] = {
        "format": DATASET_FORMAT,
        "format_version": FORMAT_VERSION,
        "name": name if name is not None else root.name,
        "task": task,
        "protocol": dict(protocol or {}),
        "seeds": [int(s) for s in seeds],
        "sim_version": sim_version,
        "metadata": dict(metadata or {}),
        "features": entries,
        "labels": labels,
        "counts": {str(v): 0 for v in labels},
        "n_samples": 0,
        "revision": 0,
    }
    root.mkdir(parents=True, exist_ok=True)
    writer = DatasetWriter(root)
    with writer._locked():
        writer._commit(manifest, arrays)
    return writer


class DatasetWriter:
    """Appends samples to a dataset directory, each append atomic and duplicate-free."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> DatasetWriter:
        """A writer for an existing dataset (validated first)."""
        load_dataset(path)
        root, _ = _manifest_path(path)
        return cls(root)

    def load(self) -> Dataset:
        """The dataset as it is now."""
        return load_dataset(self.path)

    def sample_ids(self) -> set[int]:
        """Ids of the samples already stored (a resumed campaign skips these)."""
        return {int(i) for i in self.load().sample_id}

    def append(
        self,
        X: Any,
        y: Any,
        sample_id: Any = None,
        *,
        seeds: Sequence[int] = (),
        **columns: Any,
    ) -> Dataset:
        """Append rows ``X`` with labels ``y`` (and the dataset's extra columns); returns the dataset.

        ``sample_id`` defaults to consecutive ids after the largest stored one; an id already
        stored, or repeated, raises :class:`DatasetError` and nothing is written. ``seeds`` are
        added to the manifest's ``seeds`` (those not there yet).
        """
        with self._locked():
            current = load_dataset(self.path)
            m = dict(current.manifest)
            Xn = np.asarray(X, dtype=np.float64)
            if Xn.ndim == 1:
                Xn = Xn[None, :]
            width = len(m["features"])
            if Xn.ndim != 2 or Xn.shape[1] != width:
                raise DatasetError(f"{self.path}: append: X has shape {Xn.shape}, expected (n, {width})")
            n = Xn.shape[0]
            bad = np.flatnonzero(~np.isfinite(Xn).all(axis=1))
            if bad.size:
                raise DatasetError(f"{self.path}: append: X has NaN or infinity in row {int(bad[0])}")
            yn = np.atleast_1d(np.asarray(y))
            if yn.shape != (n,):
                raise DatasetError(f"{self.path}: append: y has shape {yn.shape}, expected ({n},)")
            labels = m["labels"]
            ylist = [v.item() if isinstance(v, np.generic) else v for v in yn]
            unknown = sorted({str(v) for v in ylist if v not in labels or type(v) is not type(labels[0])})
            if unknown:
                raise DatasetError(f"{self.path}: append: labels {unknown} not in the dataset's labels {labels}")
            y_new = np.asarray(ylist, dtype=str) if isinstance(labels[0], str) else np.asarray(ylist, dtype=np.int64)
            if sample_id is None:
                start = int(current.sample_id.max()) + 1 if len(current) else 0
                ids = np.arange(start, start + n, dtype=np.int64)
            else:
                ids = np.atleast_1d(np.asarray(sample_id))
                if ids.shape != (n,) or ids.dtype.kind not in "iu":
                    raise DatasetError(f"{self.path}: append: sample_id must be {n} integers")
                ids = ids.astype(np.int64)
            if np.unique(ids).size != n:
                raise DatasetError(f"{self.path}: append: sample_id repeats ids within the batch")
            dup = np.intersect1d(ids, current.sample_id)
            if dup.size:
                raise DatasetError(f"{self.path}: append: sample_id {int(dup[0])} is already stored ({dup.size} duplicates)")
            expected = set(current.extra)
            if set(columns) != expected:
                raise DatasetError(
                    f"{self.path}: append: extra columns {sorted(columns)} given, the dataset has {sorted(expected)}"
                )
            arrays: dict[str, np.ndarray] = {
                "X": np.concatenate([current.X, Xn]),
                "y": np.concatenate([current.y, y_new]),
                "sample_id": np.concatenate([current.sample_id, ids]),
            }
            for col, old in current.extra.items():
                new = np.atleast_1d(np.asarray(columns[col]))
                if new.shape != (n,):
                    raise DatasetError(f"{self.path}: append: column {col!r} has shape {new.shape}, expected ({n},)")
                try:
                    new = new.astype(str) if old.dtype.kind == "U" else new.astype(old.dtype, casting="same_kind")
                except (TypeError, ValueError) as exc:
                    raise DatasetError(f"{self.path}: append: column {col!r}: {exc}") from None
                arrays[col] = np.concatenate([old, new])
            counts = dict(m["counts"])
            for v in ylist:
                counts[str(v)] += 1
            m["counts"] = counts
            m["n_samples"] = int(arrays["X"].shape[0])
            m["seeds"] = list(m["seeds"]) + [int(s) for s in seeds if int(s) not in m["seeds"]]
            self._commit(m, arrays)
        return load_dataset(self.path)

    @contextmanager
    def _locked(self) -> Iterator[None]:
        fd = os.open(self.path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def _commit(self, manifest: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> None:
        """Write arrays then manifest atomically (caller holds the lock)."""
        old_file = manifest.get("data", {}).get("file")
        revision = int(manifest.get("revision", 0)) + (1 if old_file else 0)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        blob = buffer.getvalue()
        file = f"samples-{revision:06d}.npz"
        manifest = dict(manifest)
        manifest["revision"] = revision
        manifest["data"] = {
            "file": file,
            "sha256": hashlib.sha256(blob).hexdigest(),
            "arrays": {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()},
        }
        _atomic_write(self.path / file, blob)
        _atomic_write(self.path / MANIFEST_FILE, (json.dumps(manifest, indent=2) + "\n").encode())
        for stray in self.path.iterdir():
            if stray.name != file and (_DATA_FILE.fullmatch(stray.name) or stray.name.startswith(".tmp-")):
                stray.unlink(missing_ok=True)
        _fsync_dir(self.path)


def _atomic_write(path: Path, data: bytes) -> None:
    # petri.durable: a unique ".tmp-" name (the stray sweep in _commit removes leftovers),
    # fsync, rename, directory fsync
    atomic_write_bytes(path, data)


def _fsync_dir(path: Path) -> None:
    fsync_dir(path)
