"""``python -m bus.probe``: check that a running driver speaks the protocol.

Connects to a cell, waits for a driver's liveliness token, asks ``hw/info/<driver>``,
listens to every key of the cell for ``--seconds``, and checks what arrives: every payload
decodes and validates, rates match ``hw.info``, sequence numbers have no gaps, times never
go backwards, every arm's command queryable refuses a malformed command with ``malformed``
(which changes nothing). Prints a JSON report; exit status 0 if no problem was found, 1 if
some were, 2 for bad arguments or no driver. Meant for the author of a real-arm driver::

    python -m bus.probe --connect tcp/127.0.0.1:7447 --cell cell1
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import zenoh

from bus.codec import Message, decode_any, incompatible
from bus.driver import needed_messages as driver_messages
from bus.errors import BusError, CommandError, MessageError
from bus.keys import PROTOCOL_VERSION, CellKeys, parse_alive_key
from bus.liveliness import LivelinessWatcher
from bus.messages import (
    ArmState,
    DriverInfo,
    ErrorReply,
    GroundTruth,
    InfoRequest,
    SimClock,
    WrenchBatch,
)
from bus.rpc import CommandClient
from bus.session import open_session

RATE_TOLERANCE = 0.5  # a stream below half its advertised rate is a problem


@dataclass
class _KeyStats:
    count: int = 0
    samples: int = 0
    errors: list[str] = field(default_factory=list)
    gaps: int = 0
    backwards: int = 0
    last_seq: int | None = None
    last_t: float | None = None
    first_wall: float | None = None
    last_wall: float | None = None


class Probe:
    """Collects and checks everything a driver publishes on one cell."""

    def __init__(self, session: zenoh.Session, keys: CellKeys) -> None:
        self.session = session
        self.keys = keys
        self.stats: dict[str, _KeyStats] = defaultdict(_KeyStats)
        self._lock = threading.Lock()
        self._expect: dict[str, tuple[type[Message], ...]] = {}
        self._sub: Any = None

    def expect(self, info: DriverInfo) -> None:
        """Declare which message type each key of ``info`` must carry."""
        k = self.keys
        for arm in info.arms:
            self._expect[k.arm_state(arm.name)] = (ArmState,)
        for sensor in info.sensors:
            self._expect[k.ft(sensor.name)] = (WrenchBatch,)
        if info.kind == "sim":
            self._expect[k.sim_clock] = (SimClock,)
            self._expect[k.sim_truth] = (GroundTruth,)

    def start(self) -> None:
        """Subscribe to every key of the cell (publications only, not queries)."""
        self._sub = self.session.declare_subscriber(
            self.keys.everything, zenoh.handlers.Callback(self._on_sample)
        )

    def stop(self) -> None:
        """Stop listening."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        allowed = self._expect.get(key)
        if allowed is None:
            return  # controller keys and keys this driver did not announce
        now = time.monotonic()
        with self._lock:
            st = self.stats[key]
            st.count += 1
            st.first_wall = now if st.first_wall is None else st.first_wall
            st.last_wall = now
            try:
                msg = decode_any(sample.payload, allowed)
            except MessageError as exc:
                if len(st.errors) < 5:
                    st.errors.append(str(exc))
                return
            seq = getattr(msg, "seq", None)
            if seq is not None:
                if st.last_seq is not None and seq != (st.last_seq + 1) % 2**32:
                    st.gaps += 1
                st.last_seq = seq
            t = float(msg.t[-1]) if isinstance(msg, WrenchBatch) else getattr(msg, "t", None)
            first_t = float(msg.t[0]) if isinstance(msg, WrenchBatch) else t
            if t is not None and first_t is not None:
                if st.last_t is not None and first_t < st.last_t:
                    st.backwards += 1
                st.last_t = t
            st.samples += len(msg.t) if isinstance(msg, WrenchBatch) else 1

    def rates(self) -> dict[str, float]:
        """Messages (or F/T samples) per second of wall time, per key."""
        out = {}
        with self._lock:
            for key, st in self.stats.items():
                if st.first_wall is not None and st.last_wall is not None and st.count > 1:
                    span = st.last_wall - st.first_wall
                    out[key] = (st.samples - (st.samples / st.count)) / span if span > 0 else 0.0
        return out


def needed_messages(info: DriverInfo) -> tuple[str, ...]:
    """The message types a driver with this description must speak."""
    return driver_messages(info.kind, bool(info.cameras))


def check_malformed_refused(session: zenoh.Session, key: str) -> str | None:
    """Send an invalid command to ``key``; a problem description, or None if refused right."""
    payload = b'{"msg":"arm.stop","v":1,"id":"not-a-number"}'
    replies = list(session.get(key, payload=payload, timeout=2.0))
    if not replies:
        return f"{key}: no reply to a malformed command"
    reply = replies[0]
    if reply.ok is not None:
        return f"{key}: accepted a malformed command (id was a string)"
    try:
        err = ErrorReply.decode(reply.err.payload)
    except MessageError as exc:
        return f"{key}: error reply is not an 'error' message: {exc}"
    if err.code != "malformed":
        return f"{key}: malformed command refused with code {err.code!r}, expected 'malformed'"
    return None


def run(
    session: zenoh.Session, cell: str, seconds: float, wait: float
) -> tuple[dict[str, Any], int]:
    """Probe one cell; return the report and the number of problems."""
    keys = CellKeys(cell)
    problems: list[str] = []
    with LivelinessWatcher(session, keys.alive_drivers) as watcher:
        deadline = time.monotonic() + wait
        while not watcher.alive and time.monotonic() < deadline:
            time.sleep(0.05)
        drivers = sorted(parse_alive_key(k).name for k in watcher.alive)
    if not drivers:
        raise BusError(f"{keys.alive_drivers}: no driver token within {wait} s")
    report: dict[str, Any] = {"cell": cell, "drivers": drivers, "keys": {}}
    infos: list[DriverInfo] = []
    for name in drivers:
        client = CommandClient(session, keys.hw_info(name), timeout=2.0)
        try:
            infos.append(client.call(InfoRequest(id=0)))
        except (CommandError, BusError) as exc:
            problems.append(f"{keys.hw_info(name)}: {exc}")
        finally:
            client.close()
    probe = Probe(session, keys)
    for info in infos:
        probe.expect(info)
        if info.protocol != PROTOCOL_VERSION:
            problems.append(f"{keys.hw_info(info.driver)}: protocol {info.protocol}, expected {PROTOCOL_VERSION}")
        problems += [
            f"{keys.hw_info(info.driver)}: messages: {p}"
            for p in incompatible(info.messages, needed_messages(info))
        ]
    probe.start()
    time.sleep(seconds)
    probe.stop()
    rates = probe.rates()
    for info in infos:
        wanted = {keys.arm_state(a.name): a.state_rate_hz for a in info.arms}
        wanted |= {keys.ft(s.name): s.rate_hz for s in info.sensors}
        for key, hz in wanted.items():
            got = rates.get(key, 0.0)
            if got < RATE_TOLERANCE * hz:
                problems.append(f"{key}: {got:.1f}/s, advertised {hz:g}/s")
        for arm in info.arms:
            issue = check_malformed_refused(session, keys.arm_cmd(arm.name))
            if issue:
                problems.append(issue)
    for key, st in sorted(probe.stats.items()):
        report["keys"][key] = {
            "messages": st.count,
            "rate_per_s": round(rates.get(key, 0.0), 1),
            "decode_errors": st.errors,
            "seq_gaps": st.gaps,
            "time_backwards": st.backwards,
        }
        problems += [f"{key}: {e}" for e in st.errors]
        if st.backwards:
            problems.append(f"{key}: time went backwards {st.backwards} times")
    report["problems"] = problems
    return report, len(problems)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"bus.probe: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = _Parser(prog="python -m bus.probe", description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--cell", required=True, help="cell id")
    ap.add_argument("--seconds", type=float, default=2.0, help="how long to listen (default 2)")
    ap.add_argument("--wait", type=float, default=5.0, help="how long to wait for a driver token")
    args = ap.parse_args(argv)
    if not args.seconds > 0 or not args.wait > 0:
        ap.error("--seconds and --wait must be > 0")
    try:
        CellKeys(args.cell)
        session = open_session({"connect": [args.connect]})
    except BusError as exc:
        print(f"bus.probe: error: {exc}", file=sys.stderr)
        return 2
    try:
        report, problems = run(session, args.cell, args.seconds, args.wait)
    except BusError as exc:
        print(f"bus.probe: error: {exc}", file=sys.stderr)
        return 2
    finally:
        session.close()
    print(json.dumps(report, indent=2))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
