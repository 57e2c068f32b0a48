"""Reading a recording (``run.mcap``) back: its messages as dicts, its F/T streams as arrays.

A recording whose writer was killed has no summary and may end in a cut record: everything
before the cut is read, nothing after it. Anything that is not an MCAP recording of ours is a
:class:`RecordingError` naming the file (and the topic, for a message that is not JSON).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader, make_reader

from petri import limits

#: how an MCAP file begins and, once its writer closed it, ends
MAGIC = b"\x89MCAP0\r\n"


class RecordingError(ValueError):
    """A file that cannot be read as a recording; the message names it."""


@dataclass(frozen=True)
class Recorded:
    """One recorded message: its topic, log time (wall clock, ns) and JSON body."""

    topic: str
    log_ns: int
    data: dict[str, Any]


def _open(path: Path) -> Any:
    """The recording, opened: a regular file within ``RECORDING_BYTES`` (petri.limits)."""
    try:
        st = limits.check_regular(path)
        max_bytes = limits.limit("RECORDING_BYTES")
        if st.st_size > max_bytes:
            raise RecordingError(f"{path}: the recording is {st.st_size:,} bytes, above the limit of {max_bytes:,} "
                                 "(PETRICELL_LIMIT_RECORDING_BYTES)")
        return open(path, "rb")
    except limits.LimitError as exc:
        raise RecordingError(str(exc)) from None
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read the recording ({exc.strerror or exc})") from None


def read_messages(path: Path, topics: Iterable[str] | None = None) -> Iterator[Recorded]:
    """The messages of ``path`` (only ``topics``, if given) in log-time order (in file order,
    which the recorder writes in nearly the same order, for a recording cut short)."""
    path = Path(path)
    wanted = list(topics) if topics is not None else None
    with _open(path) as f:
        try:
            closed = _closed(f)
            reader = make_reader(f) if closed else NonSeekingReader(f)
            # a cut recording in file order: sorting would need the whole file first
            for number, (_schema, channel, message) in enumerate(
                    reader.iter_messages(topics=wanted, log_time_order=closed), start=1):
                if channel.message_encoding != "json":
                    continue
                if len(message.data) > limits.limit("JSON_BYTES"):
                    raise RecordingError(f"{path}: message {number} on {channel.topic} is above the JSON limit")
                try:
                    data = json.loads(message.data)
                except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
                    raise RecordingError(f"{path}: message {number} on {channel.topic} is not JSON") from None
                if isinstance(data, dict):
                    yield Recorded(channel.topic, int(message.log_time), data)
        except (EndOfFile, struct.error):
            return  # a recording cut short (its writer was killed): what was complete is read
        except (McapError, ValueError, OSError, KeyError, IndexError, MemoryError, OverflowError) as exc:
            if isinstance(exc, RecordingError):
                raise
            raise RecordingError(f"{path}: not a readable MCAP recording ({_short(exc)})") from None


def _closed(f: Any) -> bool:
    """Whether the file ends like a closed MCAP (its footer read from the end is sound); a
    recording cut short is read from the start instead."""
    f.seek(0, 2)
    size = f.tell()
    if size < 2 * len(MAGIC):
        f.seek(0)
        return False
    f.seek(size - len(MAGIC))
    closed = f.read(len(MAGIC)) == MAGIC
    f.seek(0)
    return closed


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:200]


def metadata(path: Path) -> dict[str, str]:
    """The recording's ``petricell`` metadata ({} if it has none or no summary)."""
    path = Path(path)
    with _open(path) as f:
        try:
            if not _closed(f):
                return {}
            for meta in make_reader(f).iter_metadata():
                if meta.name == "petricell":
                    return dict(meta.metadata)
        except (McapError, ValueError, OSError):
            return {}
    return {}


def topics(path: Path) -> dict[str, int]:
    """Messages per topic."""
    out: dict[str, int] = {}
    for m in read_messages(path):
        out[m.topic] = out.get(m.topic, 0) + 1
    return out


@dataclass(frozen=True)
class FtStream:
    """One sensor's recorded samples: times (driver clock, s), wrenches (n, 6), log times (ns)
    and the bus batch each sample came in."""

    sensor: str
    t: np.ndarray
    wrench: np.ndarray
    log_ns: np.ndarray
    seq: np.ndarray


def ft_streams(path: Path) -> dict[str, FtStream]:
    """Every ``/ft/<sensor>`` stream of the recording, by sensor."""
    rows: dict[str, list[tuple[float, list[float], int, int]]] = {}
    for m in read_messages(path):
        if not m.topic.startswith("/ft/"):
            continue
        d = m.data
        try:
            f, tq = d["force"], d["torque"]
            rows.setdefault(m.topic[4:], []).append(
                (float(d["t"]), [f["x"], f["y"], f["z"], tq["x"], tq["y"], tq["z"]], m.log_ns, int(d["seq"])))
        except (KeyError, TypeError, ValueError):
            raise RecordingError(f"{path}: a message on {m.topic} is not an F/T sample") from None
    out = {}
    for sensor, rs in rows.items():
        out[sensor] = FtStream(sensor, np.array([r[0] for r in rs]), np.array([r[1] for r in rs], dtype=float),
                               np.array([r[2] for r in rs], dtype=np.int64), np.array([r[3] for r in rs], dtype=np.int64))
    return out
