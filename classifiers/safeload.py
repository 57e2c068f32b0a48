"""Reading model directories and datasets as untrusted files: bounded, without pickle.

A model directory or a dataset may come from anyone (a download, a colleague, an attacker who
can write to the models folder). What is read from them goes through here:

- JSON (``model.json``, ``manifest.json``) within :mod:`petri.limits`' ``JSON_BYTES`` and
  ``JSON_DEPTH``, with a located ``FILE:LINE:COL`` error for syntax and depth;
- ``.npz`` archives within a byte limit (the file, and each array once decompressed): every
  member's ``.npy`` header is read and checked (a plain numeric or string dtype, a size
  within the limit and agreeing with the member's stored size) *before* its array is
  allocated, so a header that claims 10^12 floats is refused, not a ``MemoryError``;
  ``allow_pickle=False`` throughout;
- :func:`check_finite`: no NaN or infinity in any float array.

Only regular files are read (a ``model.json`` that is a FIFO or ``/dev/zero`` is refused);
every problem is the caller's error type (:class:`~classifiers.errors.ModelFormatError`,
:class:`~classifiers.errors.DatasetError`) with the file in its message.
"""

from __future__ import annotations

import io
import math
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from classifiers.errors import ClassifierError
from petri import limits

#: dtype kinds an array may have: bool, signed, unsigned, float, unicode (no objects, no void)
ARRAY_KINDS = "biufU"


def read_json(path: Path, error: type[ClassifierError], what: str) -> Any:
    """The parsed JSON file ``path``; ``error`` for a missing, oversized, non-regular, too
    deep or malformed file (``FileNotFoundError`` passes through, for the caller to word)."""
    try:
        return limits.load_json(path, what)
    except FileNotFoundError:
        raise
    except limits.LimitError as exc:
        raise error(str(exc)) from None
    except OSError as exc:
        raise error(f"{path}: unreadable: {exc.strerror or type(exc).__name__}") from None


def read_model_json(directory: Path, error: type[ClassifierError], name: str = "model.json") -> Any:
    """The parsed ``model.json`` of a model directory, read as :func:`read_json` does; ``error``
    also when the directory or the file is missing."""
    path = Path(directory) / name
    if not Path(directory).is_dir():
        raise error(f"{directory}: not a model directory (no such directory)")
    try:
        return read_json(path, error, name)
    except FileNotFoundError:
        raise error(f"{path}: missing (not a model directory)") from None


def key_reader(meta: Mapping[str, Any], path: Path, error: type[ClassifierError]) -> Callable[..., Any]:
    """``need(key, kind, where=meta, prefix="")``: ``where[key]`` if it is there and of ``kind``
    (a bool is no int), else ``error`` naming ``path`` and the key (``prefix`` + ``key``). The
    one way every model loader reads its ``model.json``'s keys."""

    def need(key: str, kind: type | tuple[type, ...], where: Any = None, prefix: str = "") -> Any:
        where = meta if where is None else where
        if not isinstance(where, Mapping) or key not in where:
            raise error(f"{path}: missing key '{prefix}{key}'")
        value = where[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise error(f"{path}: key '{prefix}{key}' has the wrong type ({type(value).__name__})")
        return value

    return need


def read_blob(path: Path, max_bytes: int, error: type[ClassifierError], what: str) -> bytes:
    """The bytes of ``path`` (a regular file of at most ``max_bytes``); ``FileNotFoundError``
    passes through."""
    try:
        return limits.read_bounded(path, max_bytes, what)
    except FileNotFoundError:
        raise
    except limits.LimitError as exc:
        raise error(str(exc)) from None
    except OSError as exc:
        raise error(f"{path}: unreadable: {exc.strerror or type(exc).__name__}") from None


def _member_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> tuple[tuple[int, ...], np.dtype]:
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, _fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    return shape, dtype


def read_npz(blob: bytes, path: Path, max_bytes: int, error: type[ClassifierError]) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` archive ``blob`` (read from ``path``), each checked from
    its header before it is allocated: a dtype of :data:`ARRAY_KINDS`, at most ``max_bytes``."""
    try:
        with zipfile.ZipFile(io.BytesIO(blob)) as zf:
            infos = zf.infolist()
            for info in infos:
                if not info.filename.endswith(".npy"):
                    raise error(f"{path}: member {info.filename!r} is not a .npy array")
                if info.file_size > max_bytes:
                    raise error(f"{path}: array {info.filename[:-4]!r} is {info.file_size:,} bytes once "
                                f"decompressed, above the limit of {max_bytes:,}")
                shape, dtype = _member_header(zf, info)
                name = info.filename[:-4]
                if dtype.kind not in ARRAY_KINDS or dtype.hasobject:
                    raise error(f"{path}: not a readable .npz without pickle: array {name!r} has dtype "
                                f"{dtype.str}, not plain numbers or strings")
                nbytes = math.prod(shape) * dtype.itemsize
                if nbytes > max_bytes or nbytes > info.file_size:
                    raise error(f"{path}: array {name!r} claims shape {list(shape)} ({nbytes:,} bytes), "
                                f"but holds {info.file_size:,} bytes (limit {max_bytes:,})")
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except ClassifierError:
        raise
    except (ValueError, OSError, zipfile.BadZipFile, EOFError, KeyError, SyntaxError, TypeError,
            NotImplementedError, OverflowError, MemoryError, zipfile.LargeZipFile) as exc:
        raise error(f"{path}: not a readable .npz without pickle: {type(exc).__name__}: {_short(exc)}") from None


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return text[:120]


def check_finite(
    arrays: Mapping[str, np.ndarray], path: Path, error: type[ClassifierError], infinite_ok: tuple[str, ...] = ()
) -> None:
    """``error`` naming the first float array of ``arrays`` with a NaN or an infinity (+inf
    allowed in the arrays ``infinite_ok`` names, where the format gives it a meaning)."""
    for name, a in arrays.items():
        if a.dtype.kind != "f" or not a.size:
            continue
        bad = np.isnan(a) | (np.isinf(a) if name not in infinite_ok else np.isneginf(a))
        if bad.any():
            raise error(f"{path}: array {name!r} has {int(np.count_nonzero(bad))} NaN or infinite value(s): "
                        "a model must be finite")


def finite_numbers(value: Any) -> bool:
    """Whether every number in a JSON value (nested lists and objects) is finite."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(finite_numbers(v) for v in value)
    if isinstance(value, dict):
        return all(finite_numbers(v) for v in value.values())
    return True


# -- a model's own validation rows -------------------------------------------------------------

#: the optional file of a model directory holding a few of its held-out rows (``X``, ``y``)
VALIDATION_FILE = "validation.npz"
#: rows kept per label
VALIDATION_ROWS_PER_LABEL = 16
VALIDATION_MAX_BYTES = 16 << 20


def validation_sample(X: Any, y: Any, per_label: int = VALIDATION_ROWS_PER_LABEL) -> bytes:
    """The ``validation.npz`` content for held-out rows ``X`` with labels ``y``: the first
    ``per_label`` rows of each label (deterministic, so a retrain writes the same file)."""
    Xa, ya = np.asarray(X, dtype=np.float64), np.asarray(y)
    keep = np.concatenate([np.flatnonzero(ya == label)[:per_label] for label in np.unique(ya)])
    keep.sort()
    buffer = io.BytesIO()
    labels = ya[keep]
    np.savez(buffer, X=Xa[keep], y=labels.astype(str) if labels.dtype.kind in "OU" else labels)
    return buffer.getvalue()


def check_not_constant(model: Any, directory: Path, error: type[ClassifierError]) -> None:
    """Refuse a model whose predictions on its own stored validation rows are all one label
    while those rows have several (weights that were zeroed, tampered or trained on nothing
    would make every guard answer the same). A model directory without the file (saved before
    it existed) is not checked."""
    path = directory / VALIDATION_FILE
    if not path.exists():
        return
    arrays = read_npz(read_blob(path, VALIDATION_MAX_BYTES, error, "validation rows"), path,
                      VALIDATION_MAX_BYTES, error)
    X, y = arrays.get("X"), arrays.get("y")
    if X is None or y is None or X.ndim != 2 or y.shape != (X.shape[0],) or X.dtype.kind != "f":
        raise error(f"{path}: must hold arrays 'X' (rows, features) and 'y' (rows,)")
    check_finite({"X": X}, path, error)
    if len(np.unique(y)) < 2:
        return
    try:
        predicted = model.predict(X)
    except ClassifierError as exc:
        raise error(f"{path}: the model cannot classify its own validation rows: {exc}") from None
    values = np.unique(np.asarray(predicted))
    if len(values) == 1:
        raise error(f"{directory}: the model answers {values[0].item()!r} for all {len(y)} of its own validation "
                    f"rows ({len(np.unique(y))} labels): refusing a constant classifier (zeroed or tampered weights?)")
