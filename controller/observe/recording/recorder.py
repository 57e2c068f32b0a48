"""Recording a cell into an MCAP file (Foxglove's format) from the bus.

:func:`record` logs a cell's streams (:class:`~controller.observe.recording.logger.CellLogger`) into
``run.mcap`` until told to stop, then waits for the streams to go quiet and closes the file
(its summary and index written: Foxglove opens it and seeks in it). The recorder is a reader
of the bus like the monitor, so it runs beside the controller, not in it: ``cell run`` starts
it as its own process (:class:`~controller.observe.recording.process.RecorderProcess`), and the
control loop shares neither its interpreter lock nor its disk writes. ``cell record`` runs it
from any machine that reaches the cell's Zenoh network.

``python -m controller.observe.recording --connect EP --cell-id ID --out FILE.mcap`` prints ``ready``
once subscribed, and stops on SIGINT/SIGTERM; with ``--stdin-control`` also on a line
``stop {"marking": 12, ...}`` (the last seq the controller published per ctl key: it waits
for those first) and when its standard input closes (its parent died), so a recording is
always complete and closed properly.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import foxglove
import zenoh
from foxglove.mcap import MCAPWriteOptions

from bus.stopflag import StopFlag
from controller.observe.recording.logger import CellLogger

FILENAME = "run.mcap"
#: how long the F/T streams must be silent before a recorder stopped without the controller's
#: last seqs (``cell record``, a signal) closes its file (s)
QUIET_S = 0.2
#: how long a recorder waits after its first F/T sample before it says it is ready (s)
SETTLE_S = 0.3
#: the longest a stopped recorder waits for them to go silent and the last state to arrive (s)
DRAIN_MAX_S = 5.0


@dataclass
class RecordStats:
    """What a recording holds: messages per topic, and samples rejected by the bus codec."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    rejected: int = 0

    @property
    def messages(self) -> int:
        """Messages written."""
        return sum(self.counts.values())


def writer_options() -> MCAPWriteOptions:
    """Zstd chunks compressed on the logging thread (no pool: the cell has two cores)."""
    return MCAPWriteOptions(compression_threads=0)


def record(session: zenoh.Session, cell_id: str, path: Path, stop: threading.Event | StopFlag, *,
           ready: Callable[[], None] | None = None, metadata: dict[str, str] | None = None,
           first_sample_s: float = 0.0, expect: dict[str, int] | None = None) -> RecordStats:
    """Record ``cell_id`` into ``path`` (which must not exist) until ``stop`` is set.

    ``ready`` is called once subscribed and, with ``first_sample_s``, once the first F/T
    sample arrived (or that many seconds passed): the driver's side then knows our
    subscribers, so what the caller starts next is recorded from its first sample.
    ``expect`` (filled in by whoever sets ``stop``): the last ``seq`` the controller published
    per ctl key; the recorder waits for those before it closes (up to :data:`DRAIN_MAX_S`).
    """
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path}: exists; a recording never overwrites one")
    context = foxglove.Context()
    writer = foxglove.open_mcap(path, context=context, writer_options=writer_options())
    try:
        meta = {"cell": cell_id, "started": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                "topics": "docs/monitoring.md#recordings"}
        meta.update(metadata or {})
        writer.write_metadata("petricell", meta)
        logger = CellLogger(session, cell_id, context)
        try:
            deadline = time.monotonic() + first_sample_s
            while logger.quiet_for() == float("inf") and time.monotonic() < deadline and not stop.is_set():
                time.sleep(0.01)
            if first_sample_s and logger.quiet_for() != float("inf"):
                # the links Zenoh is still meshing can drop a sample in the first moments (seen
                # once under load: one batch lost right after the first); let them settle
                time.sleep(SETTLE_S)
            if ready is not None:
                ready()
            stop.wait()
            # with the controller's last seqs, exactly those; without, until the F/T streams go
            # quiet (a driver keeps streaming after a run: that alone would wait DRAIN_MAX_S)
            def drained() -> bool:
                return logger.has_seen(expect) if expect else logger.quiet_for() >= QUIET_S

            deadline = time.monotonic() + DRAIN_MAX_S
            while time.monotonic() < deadline and not drained():
                time.sleep(0.05)
        finally:
            logger.close()
        return RecordStats(path, dict(logger.counts), logger.rejected)
    finally:
        writer.close()


# -- the recorder process ------------------------------------------------------------------------


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m controller.observe.recording",
                                description="record a cell's bus streams into an MCAP file")
    p.add_argument("--connect", required=True, metavar="ENDPOINT", help="the cell's Zenoh endpoint")
    p.add_argument("--cell-id", required=True)
    p.add_argument("--out", required=True, type=Path, metavar="FILE.mcap")
    p.add_argument("--stdin-control", action="store_true",
                   help="stop on a line 'stop [JSON of the last ctl seqs]' on standard input, or "
                        "when it closes (the parent process died)")
    p.add_argument("--first-sample-s", type=float, default=3.0, metavar="S",
                   help="say ready once the first F/T sample arrived, or after S s (default 3)")
    p.add_argument("--nice", type=int, default=0, metavar="N",
                   help="lower this process's CPU priority by N (cell run: 10, so the controller "
                        "comes first; a recording waits in Zenoh's queue, a control loop cannot)")
    p.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE",
                   help="a metadata entry of the recording (repeatable)")
    p.add_argument("--keys", metavar="KEYDIR", help="a secure cell's key directory (mutual TLS + ACL)")
    p.add_argument("--identity", default="recorder", help="with --keys: who to join as (default: recorder)")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """The recorder process: see the module docstring. Exit 2 with one line on bad input."""
    from bus.errors import BusConfigError, BusKeyError
    from controller.observe.monitor.connect import open_tool_session

    args = _parse(argv)
    meta = {}
    for item in args.meta:
        key, sep, value = item.partition("=")
        if not sep or not key:
            print(f"recorder: error: --meta {item!r}: expected KEY=VALUE", file=sys.stderr)
            return 2
        meta[key] = value
    if args.nice:
        os.nice(args.nice)
    stop = StopFlag()  # set by the handlers below: no threading.Event (bus.stopflag)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if args.stdin_control:
        # Ctrl-C in a terminal reaches the whole process group; the parent then stops us
        # itself, once it knows the controller's last messages
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    expect: dict[str, int] = {}
    if args.stdin_control:
        threading.Thread(target=_stdin_control, args=(stop, expect), daemon=True, name="stdin").start()
    try:
        session = open_tool_session(args.connect, args.keys, args.identity if args.keys else None)
    except BusConfigError as exc:
        print(f"recorder: error: --connect {args.connect}: {exc}", file=sys.stderr)
        return 2
    try:
        stats = record(session, args.cell_id, args.out, stop, ready=lambda: print("ready", flush=True),
                       metadata=meta, first_sample_s=args.first_sample_s, expect=expect)
    except (BusKeyError, FileExistsError, OSError) as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return 2
    finally:
        session.close()
    print(f"recorded {stats.messages} messages into {stats.path} ({stats.rejected} malformed samples dropped)",
          file=sys.stderr)
    return 0


def _stdin_control(stop: StopFlag, expect: dict[str, int]) -> None:
    # os.read, not sys.stdin: a daemon thread blocked inside a buffered reader holds its lock,
    # and the interpreter aborts at exit when it cannot take it
    buf = b""
    try:
        while chunk := os.read(0, 1024):
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                word, _, rest = line.decode("utf-8", "replace").strip().partition(" ")
                if word != "stop":
                    print(f"recorder: ignored an unknown control line {line[:60]!r}", file=sys.stderr)
                    continue
                try:
                    seqs = json.loads(rest) if rest.strip() else {}
                except json.JSONDecodeError:
                    seqs = {}
                if isinstance(seqs, dict):
                    expect.update({str(k): int(v) for k, v in seqs.items()
                                   if isinstance(v, int) and not isinstance(v, bool)})
                stop.set()
    except OSError:
        pass
    stop.set()
