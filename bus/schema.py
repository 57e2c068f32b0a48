"""Field specifications: how every message field is validated and turned into JSON.

A message is a frozen dataclass whose fields carry a :class:`Spec` in their metadata
(``fld(Float(lo=0))``). The same spec validates a value built in Python (so nothing invalid
is ever sent) and a value decoded from the wire (so nothing invalid is ever acted on).
Each failure is a :class:`~bus.errors.MessageError` naming the field path.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bus.errors import BusKeyError, MessageError
from bus.keys import validate_name

JSON_MAX_DEPTH = 8
#: arrays up to this many values are checked for NaN/inf by a float sum (see Array.check)
SMALL_ARRAY = 512


def _fail(path: str, reason: str) -> MessageError:
    return MessageError(f"{path}: {reason}")


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Spec:
    """Validates and normalises one field value; renders it as JSON."""

    def check(self, value: Any, path: str) -> Any:
        """Return the normalised value or raise :class:`MessageError` naming ``path``."""
        raise NotImplementedError

    def to_json(self, value: Any) -> Any:
        """The JSON form of an already checked value."""
        return value

    def describe(self) -> str:
        """A short human description (used in docs and error messages)."""
        return type(self).__name__.lower()


class Float(Spec):
    """A finite real number, optionally bounded: ``lo <= x <= hi``, ``x > gt``."""

    def __init__(
        self, lo: float | None = None, hi: float | None = None, gt: float | None = None
    ) -> None:
        self.lo, self.hi, self.gt = lo, hi, gt

    def check(self, value: Any, path: str) -> float:
        if type(value) is float and math.isfinite(value) and self._inside(value):
            return value  # the hot path: a plain finite float within bounds
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise _fail(path, f"must be a number, got {type(value).__name__}")
        x = float(value)
        if not math.isfinite(x):
            raise _fail(path, f"must be finite, got {x}")
        if self.lo is not None and x < self.lo:
            raise _fail(path, f"must be >= {self.lo}, got {x}")
        if self.hi is not None and x > self.hi:
            raise _fail(path, f"must be <= {self.hi}, got {x}")
        if self.gt is not None and x <= self.gt:
            raise _fail(path, f"must be > {self.gt}, got {x}")
        return x

    def all_valid(self, values: tuple[Any, ...]) -> bool:
        """Fast check of a tuple of plain floats: all finite and within bounds (C loops)."""
        if not values:
            return True
        if set(map(type, values)) != {float} or not all(map(math.isfinite, values)):
            return False
        lo, hi = min(values), max(values)
        return self._inside(lo) and self._inside(hi)

    def _inside(self, x: float) -> bool:
        return (
            (self.lo is None or x >= self.lo)
            and (self.hi is None or x <= self.hi)
            and (self.gt is None or x > self.gt)
        )


class Int(Spec):
    """An integer (not a bool), ``lo <= n <= hi``."""

    def __init__(self, lo: int | None = 0, hi: int | None = 2**32 - 1) -> None:
        self.lo, self.hi = lo, hi

    def check(self, value: Any, path: str) -> int:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise _fail(path, f"must be an integer, got {type(value).__name__}")
        n = int(value)
        if self.lo is not None and n < self.lo:
            raise _fail(path, f"must be >= {self.lo}, got {n}")
        if self.hi is not None and n > self.hi:
            raise _fail(path, f"must be <= {self.hi}, got {n}")
        return n


class Bool(Spec):
    """``true`` or ``false`` (not 0/1)."""

    def check(self, value: Any, path: str) -> bool:
        if not isinstance(value, (bool, np.bool_)):
            raise _fail(path, f"must be true or false, got {type(value).__name__}")
        return bool(value)


class Str(Spec):
    """A string of at most ``max_len`` characters; ``name=True`` requires a valid key name."""

    def __init__(self, max_len: int = 256, name: bool = False, empty: bool = False) -> None:
        self.max_len, self.name, self.empty = max_len, name, empty

    def check(self, value: Any, path: str) -> str:
        if not isinstance(value, str):
            raise _fail(path, f"must be a string, got {type(value).__name__}")
        if self.name:
            try:
                validate_name(value, path)
            except BusKeyError as exc:
                raise MessageError(str(exc)) from None
        if not value and not self.empty:
            raise _fail(path, "must not be empty")
        if len(value) > self.max_len:
            raise _fail(path, f"longer than {self.max_len} characters")
        return value


class Enum(Spec):
    """One of a fixed set of strings."""

    def __init__(self, *choices: str) -> None:
        self.choices = tuple(choices)

    def check(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or value not in self.choices:
            raise _fail(path, f"must be one of {', '.join(self.choices)}; got {_shown(value)}")
        return value

    def describe(self) -> str:
        return " | ".join(self.choices)


class Vec(Spec):
    """A fixed-length vector of finite numbers, as a tuple of floats; each in [lo, hi]."""

    def __init__(self, n: int, lo: float | None = None, hi: float | None = None) -> None:
        self.n, self.item = n, Float(lo, hi)

    def check(self, value: Any, path: str) -> tuple[float, ...]:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(
            value, (Sequence, np.ndarray)
        ):
            raise _fail(path, f"must be a list of {self.n} numbers, got {type(value).__name__}")
        if len(value) != self.n:
            raise _fail(path, f"must have {self.n} elements, got {len(value)}")
        if type(value) is tuple and self.item.all_valid(value):
            return value  # the hot path: already a tuple of valid floats
        return tuple(self.item.check(v, f"{path}[{i}]") for i, v in enumerate(value))

    def to_json(self, value: Any) -> list[float]:
        return list(value)


QUAT_TOLERANCE = 1e-3
POSITION_LIMIT_M = 100.0


class Pose(Vec):
    """``[x, y, z, qx, qy, qz, qw]``: position in m, unit quaternion (|q| within 1e-3 of 1)."""

    def __init__(self) -> None:
        super().__init__(7)

    def check(self, value: Any, path: str) -> tuple[float, ...]:
        pose = super().check(value, path)
        x, y, z, qx, qy, qz, qw = pose
        if max(abs(x), abs(y), abs(z)) > POSITION_LIMIT_M:
            raise _fail(path, f"position beyond {POSITION_LIMIT_M} m: {pose[:3]}")
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if abs(norm - 1.0) > QUAT_TOLERANCE:
            raise _fail(path, f"quaternion [qx, qy, qz, qw] must be unit, |q| = {norm:.6g}")
        return pose


class Opt(Spec):
    """``null``/None or a value of the inner spec."""

    def __init__(self, inner: Spec) -> None:
        self.inner = inner

    def check(self, value: Any, path: str) -> Any:
        return None if value is None else self.inner.check(value, path)

    def to_json(self, value: Any) -> Any:
        return None if value is None else self.inner.to_json(value)

    def describe(self) -> str:
        return f"{self.inner.describe()} | null"


class List(Spec):
    """A list (tuple in Python) of at most ``max_len`` items of one spec."""

    def __init__(self, item: Spec, max_len: int = 1024, min_len: int = 0) -> None:
        self.item, self.max_len, self.min_len = item, max_len, min_len

    def check(self, value: Any, path: str) -> tuple[Any, ...]:
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise _fail(path, f"must be a list, got {type(value).__name__}")
        if not self.min_len <= len(value) <= self.max_len:
            raise _fail(path, f"must have {self.min_len}..{self.max_len} items, got {len(value)}")
        item = self.item
        if type(value) is tuple and type(item) is Float and item.all_valid(value):
            return value  # the hot path: joint vectors straight from struct.unpack
        return tuple(item.check(v, f"{path}[{i}]") for i, v in enumerate(value))

    def to_json(self, value: Any) -> list[Any]:
        return [self.item.to_json(v) for v in value]


class Map(Spec):
    """An object whose keys follow ``key`` (default: valid names) and values one spec."""

    def __init__(self, value: Spec, max_len: int = 1024, key: Spec | None = None) -> None:
        self.value, self.max_len = value, max_len
        self.key = key if key is not None else Str(64, name=True)

    def check(self, value: Any, path: str) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise _fail(path, f"must be an object, got {type(value).__name__}")
        if len(value) > self.max_len:
            raise _fail(path, f"more than {self.max_len} entries")
        out: dict[str, Any] = {}
        for k, v in value.items():
            self.key.check(k, f"{path}.<key>")
            out[k] = self.value.check(v, f"{path}.{k}")
        return out

    def to_json(self, value: Any) -> dict[str, Any]:
        return {k: self.value.to_json(v) for k, v in value.items()}


class Json(Spec):
    """Free JSON data (token data, event details): finite numbers, string keys, depth <= 8."""

    def __init__(self, object_only: bool = False) -> None:
        self.object_only = object_only

    def check(self, value: Any, path: str) -> Any:
        if self.object_only and not isinstance(value, Mapping):
            raise _fail(path, f"must be an object, got {type(value).__name__}")
        return self._walk(value, path, 0)

    def _walk(self, value: Any, path: str, depth: int) -> Any:
        if depth > JSON_MAX_DEPTH:
            raise _fail(path, f"nested deeper than {JSON_MAX_DEPTH}")
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, (int, np.integer)):
            return int(value)
        if isinstance(value, (float, np.floating)):
            if not math.isfinite(value):
                raise _fail(path, f"must be finite, got {value}")
            return float(value)
        if isinstance(value, Mapping):
            out = {}
            for k, v in value.items():
                if not isinstance(k, str):
                    raise _fail(path, f"object keys must be strings, got {type(k).__name__}")
                out[k] = self._walk(v, f"{path}.{k}", depth + 1)
            return out
        if isinstance(value, (list, tuple)):
            return [self._walk(v, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
        raise _fail(path, f"not JSON data: {type(value).__name__}")


class Nested(Spec):
    """A nested record (a :class:`Record` subclass), given as an instance or a JSON object."""

    def __init__(self, cls: type[Record]) -> None:
        self.cls = cls

    def check(self, value: Any, path: str) -> Record:
        if isinstance(value, self.cls):
            return value
        if isinstance(value, Mapping):
            return self.cls.from_dict(value, path)
        raise _fail(path, f"must be an object, got {type(value).__name__}")

    def to_json(self, value: Any) -> dict[str, Any]:
        return value.to_dict()

    def describe(self) -> str:
        return self.cls.__name__


class Array(Spec):
    """A numpy float64 array of a given shape (``None`` = any length), all finite."""

    def __init__(self, shape: tuple[int | None, ...], max_rows: int = 100_000) -> None:
        self.shape, self.max_rows = shape, max_rows

    def check(self, value: Any, path: str) -> np.ndarray:
        if isinstance(value, np.ndarray) and value.dtype == np.float64:
            arr = value
        else:
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise _fail(path, "must be an array of numbers") from None
        shape = arr.shape
        if len(shape) != len(self.shape) or any(
            want is not None and got != want for got, want in zip(shape, self.shape, strict=True)
        ):
            want = tuple("n" if s is None else s for s in self.shape)
            raise _fail(path, f"must have shape {want}, got {arr.shape}")
        if shape and shape[0] > self.max_rows:
            raise _fail(path, f"more than {self.max_rows} rows")
        # NaN and inf propagate through a float sum: for the small arrays of a stream message
        # (an F/T batch) that is several times cheaper than np.isfinite; a sum that overflows
        # gets the exact test
        small = arr.size <= SMALL_ARRAY
        if (not small or not math.isfinite(sum(arr.ravel().tolist()))) and not np.isfinite(arr).all():
            raise _fail(path, "must be finite (NaN or inf found)")
        if arr.flags.writeable or not arr.flags.c_contiguous:
            arr = np.array(arr, dtype=np.float64, order="C")  # a private, read-only copy
            arr.setflags(write=False)
        return arr

    def to_json(self, value: Any) -> Any:
        return value.tolist()


def fld(spec: Spec, default: Any = dataclasses.MISSING, **kwargs: Any) -> Any:
    """A dataclass field carrying its validation spec."""
    return dataclasses.field(default=default, metadata={"spec": spec}, **kwargs)


class Record:
    """A frozen dataclass validated field by field from the specs in its metadata.

    Subclasses are ``@dataclass(frozen=True)``; construction validates and normalises every
    field (lists become tuples, ints become floats where a float is expected).
    """

    def __post_init__(self) -> None:
        specs = type(self).__dict__.get("_specs")
        if specs is None:
            specs = tuple(
                (f.name, f.metadata["spec"])
                for f in dataclasses.fields(self)  # type: ignore[arg-type]
                if "spec" in f.metadata
            )
            type.__setattr__(type(self), "_specs", specs)
        for name, spec in specs:
            object.__setattr__(self, name, spec.check(getattr(self, name), name))
        self.validate()

    def validate(self) -> None:
        """Cross-field checks; override and raise :class:`MessageError`."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of this record (no envelope)."""
        out = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            spec: Spec = f.metadata["spec"]
            out[f.name] = spec.to_json(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "") -> Any:
        """Build from a JSON object: rejects unknown and missing fields, naming them."""
        where = f"{path}." if path else ""
        if not isinstance(data, Mapping):
            raise MessageError(f"{path or cls.__name__}: must be an object")
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise MessageError(f"{where}{unknown[0]}: unknown field")
        for name, f in fields.items():
            if (
                name not in data
                and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING
            ):
                raise MessageError(f"{where}{name}: missing required field")
        try:
            return cls(**data)
        except MessageError as exc:
            raise exc.prefixed(path) if path else exc from None
