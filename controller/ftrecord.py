"""A decimated F/T recording beside the run log: ``runs/<run-id>/ft.jsonl``.

One line per recorded F/T batch, ``{"wall", "t", "sensor", "n", "mean": [6], "peak_n"}``:
the newest batch's mean wrench and its peak force norm, for each sensor every 10 ms of wall
time (the sim's 10-sample batches at real-time pace: about every batch). The recorder has its
own Zenoh subscriber with a ring channel (not the controller's ordered stream subscription,
not its lock, no Python callback per message) and its own thread, so the control loop never
waits for a disk and shares little of its CPU. ``PETRICELL_RECORD_FT=1`` turns it on (off by default: see :func:`enabled`).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from bus.errors import MessageError
from bus.keys import CellKeys
from bus.messages import WrenchBatch

FILENAME = "ft.jsonl"
ENV = "PETRICELL_RECORD_FT"
#: how often (wall time, s) the newest batch of each sensor is written: 100 Hz
PERIOD_S = 0.01
#: samples the ring channel holds between two wake-ups (two sensors at 1 kHz, 1 per message)
RING = 64


def enabled() -> bool:
    """Whether F/T recording is on: ``PETRICELL_RECORD_FT=1``. Off by default until the
    loop-latency bench shows it costs the control loop nothing (docs/benchmarks.md)."""
    return os.environ.get(ENV, "0").strip().lower() in ("1", "true", "yes", "on")


class FtRecorder:
    """Records every F/T stream of ``keys``' cell into ``run_dir/ft.jsonl``. Close when done.

    Samples go into a Zenoh ring channel (Rust side: no Python runs per message, the control
    loop's GIL is not touched); a thread of its own wakes every :data:`PERIOD_S`, takes the
    newest batch of each sensor, decodes it and writes its row.
    """

    def __init__(self, session: zenoh.Session, keys: CellKeys, run_dir: Path) -> None:
        self.path = Path(run_dir) / FILENAME
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
        self.rows = 0
        self._stop = threading.Event()
        self._sub = session.declare_subscriber(keys.all_ft, zenoh.handlers.RingChannel(RING))
        self._seen: dict[str, float] = {}  # sensor -> driver time of its last row
        self._thread = threading.Thread(target=self._run, name="ft-record", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(PERIOD_S):
            self._drain()
        self._drain()
        self._file.flush()

    def _drain(self) -> None:
        newest: dict[str, Any] = {}
        while True:
            try:
                sample = self._sub.try_recv()
            except zenoh.ZError:
                break  # undeclared while draining
            if sample is None:
                break
            newest[str(sample.key_expr)] = sample
        for key, sample in newest.items():
            try:
                msg = WrenchBatch.decode(sample.payload)
            except MessageError:
                continue  # the controller's own subscription reports malformed samples
            sensor = key.split("/")[-2]
            t = float(msg.t[-1])
            if self._seen.get(sensor) == t:
                continue
            self._seen[sensor] = t
            w = msg.wrench
            self._file.write(json.dumps({
                "wall": round(time.time(), 4), "t": round(t, 4), "sensor": sensor, "n": len(msg.t),
                "mean": [round(float(v), 4) for v in w.mean(axis=0)],
                "peak_n": round(float(np.linalg.norm(w[:, :3], axis=1).max()), 4)}) + "\n")
            self.rows += 1

    def close(self) -> None:
        """Write what is pending, stop, close the file."""
        self._stop.set()
        self._thread.join(timeout=10)
        self._sub.undeclare()
        self._file.close()


def read_ft(run_dir: Path) -> list[dict[str, Any]]:
    """The rows of ``run_dir/ft.jsonl`` ([] if the run has none); a cut last line is skipped."""
    path = Path(run_dir) / FILENAME
    if not path.is_file():
        return []
    rows = []
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    for number, line in enumerate(lines, start=1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as exc:
            if number == len(lines) and not line.endswith("\n"):
                break
            raise ValueError(f"{path}:{number}: not a JSON record ({exc.msg})") from None
    return rows
