"""A cell's bus streams logged to Foxglove channels: the recorder's and the bridge's core.

:class:`CellLogger` subscribes to one cell's F/T streams, arm states, sim ground truth and the
controller's state, marking, skills and events (the latest-state keys with history, so a
logger that joins late starts from the current state) and logs each message on its topic of
:mod:`controller.observe.recording.topics` in a ``foxglove.Context``. Whatever sinks the context has
get them: an MCAP file (:mod:`~controller.observe.recording.recorder`) or a WebSocket server for the
Foxglove app (:mod:`~controller.observe.recording.bridge`). It only reads the bus.
"""

from __future__ import annotations

import json
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import foxglove
import zenoh

from bus.errors import MessageError
from bus.keys import CellKeys
from bus.messages import (
    ActiveSkills,
    ArmState,
    ControllerState,
    Event,
    GroundTruth,
    Marking,
    WrenchBatch,
)
from bus.pubsub import EVENTS_HISTORY, Subscription, subscribe, subscribe_state
from controller.observe.recording import topics

#: a sample's spacing in log time when batches come slower than real time (1 kHz sensors)
SAMPLE_NS = 1_000_000
#: F/T messages queued for the drain thread (a minute of the sim's two sensors at 100 batches/s)
FT_QUEUE = 12_000
#: how often the drain thread wakes up (s)
DRAIN_PERIOD_S = 0.005


class CellLogger:
    """Logs the streams of cell ``cell_id`` into ``context`` until closed.

    ``counts`` holds the messages logged per topic, ``rejected`` the bus samples that did not
    decode (they are not logged: the bus contract says a malformed sample is never acted on).
    """

    def __init__(self, session: zenoh.Session, cell_id: str, context: foxglove.Context, *,
                 clock: Callable[[], int] = time.time_ns) -> None:
        self.keys = CellKeys(cell_id)
        self.context = context
        self.counts: Counter[str] = Counter()
        self.rejected = 0
        self._clock = clock
        self._lock = threading.Lock()
        self._channels: dict[str, foxglove.Channel] = {}
        self._last_ns: dict[str, int] = {}
        #: the ``seq`` of the newest message seen per ctl key (state, marking, skills, events)
        self.last_seq: dict[str, int] = {}
        k = self.keys
        on_error = self._on_error
        # F/T (most of the traffic) is drained in batches by a thread of ours from a FIFO
        # channel: no Python callback per message on Zenoh's threads
        self._ft_sub = session.declare_subscriber(k.all_ft, zenoh.handlers.FifoChannel(FT_QUEUE))
        self._stopping = threading.Event()
        self._ft_thread = threading.Thread(target=self._drain_ft, name="record-ft", daemon=True)
        self._ft_thread.start()
        self._subs: list[Subscription] = [
            subscribe(session, k.all_arm_states, ArmState, self._on_arm, on_error=on_error),
            subscribe(session, k.sim_truth, GroundTruth, self._on_truth, on_error=on_error),
            subscribe_state(session, k.ctl_state, ControllerState, self._on_state, on_error=on_error),
            subscribe_state(session, k.ctl_marking, Marking, self._on_marking, on_error=on_error),
            subscribe_state(session, k.ctl_skills, ActiveSkills, self._on_skills, on_error=on_error),
            subscribe_state(session, k.ctl_events, Event, self._on_event, history=EVENTS_HISTORY,
                            on_error=on_error),
        ]

    # -- channels -------------------------------------------------------------------------------

    def _channel(self, topic: str, schema: dict[str, Any]) -> foxglove.Channel:
        ch = self._channels.get(topic)
        if ch is None:
            with self._lock:
                ch = self._channels.get(topic)
                if ch is None:
                    ch = foxglove.Channel(topic, schema=schema, context=self.context)
                    self._channels[topic] = ch
        return ch

    def _log(self, topic: str, schema: dict[str, Any], row: dict[str, Any], log_ns: int | None = None) -> None:
        self._channel(topic, schema).log(json.dumps(row, separators=(",", ":")).encode(),
                                         log_time=self._clock() if log_ns is None else log_ns)
        self.counts[topic] += 1

    # -- subscribers ----------------------------------------------------------------------------

    def _on_error(self, key: str, err: MessageError) -> None:
        with self._lock:
            self.rejected += 1

    def _drain_ft(self) -> None:
        while True:
            stopping = self._stopping.wait(DRAIN_PERIOD_S)
            while True:
                try:
                    sample = self._ft_sub.try_recv()
                except zenoh.ZError:
                    return  # undeclared
                if sample is None:
                    break
                if sample.kind != zenoh.SampleKind.PUT:
                    continue
                key = str(sample.key_expr)
                try:
                    msg = WrenchBatch.decode(sample.payload)
                except MessageError as exc:
                    self._on_error(key, exc)
                    continue
                self._on_ft(key, msg)
            if stopping:
                return

    def _on_ft(self, key: str, msg: WrenchBatch) -> None:
        parts = key.split("/")
        if len(parts) < 2:
            return
        topic = topics.ft_topic(parts[-2])
        self._seen("ft/" + parts[-2], msg.seq)
        ch = self._channel(topic, topics.FT_SAMPLE)
        rows = topics.ft_json(msg)
        now = self._clock()
        n = len(rows)
        # the samples of a batch arrive together: spread their log times back from now, never
        # before the previous batch's last one, so each sensor's log time only increases
        last = self._last_ns.get(topic, 0)
        dt = min(SAMPLE_NS, max(now - last, 0) // max(n, 1)) if last else SAMPLE_NS
        for i, row in enumerate(rows):
            ch.log(row, log_time=now - (n - 1 - i) * dt)
        self._last_ns[topic] = now
        self.counts[topic] += n

    def _on_arm(self, key: str, msg: ArmState) -> None:
        parts = key.split("/")
        self._seen("arm/" + parts[-2], msg.seq)
        self._log(topics.arm_topic(parts[-2]), topics.ARM_STATE, topics.arm_row(msg))

    def _on_truth(self, key: str, msg: GroundTruth) -> None:
        self._log("/sim/truth", topics.TRUTH, topics.truth_row(msg))

    def _seen(self, key: str, seq: int) -> None:
        if seq > self.last_seq.get(key, 0):
            self.last_seq[key] = seq

    def _on_state(self, key: str, msg: ControllerState) -> None:
        self._seen("state", msg.seq)
        self._log("/ctl/state", topics.CTL_STATE, msg.to_dict())

    def _on_marking(self, key: str, msg: Marking) -> None:
        self._seen("marking", msg.seq)
        self._log("/ctl/marking", topics.MARKING, topics.marking_row(msg))

    def _on_skills(self, key: str, msg: ActiveSkills) -> None:
        self._seen("skills", msg.seq)
        self._log("/ctl/skills", topics.SKILLS, topics.skills_row(msg))

    def _on_event(self, key: str, msg: Event) -> None:
        self._seen("events", msg.seq)
        now = self._clock()
        self._log("/ctl/events", topics.EVENT, msg.to_dict(), now)
        decision = topics.decision_row(msg)
        if decision is not None:
            self._log("/ctl/decisions", topics.DECISION, decision, now)

    # -- lifecycle ------------------------------------------------------------------------------

    def has_seen(self, seqs: dict[str, int]) -> bool:
        """Whether every key's message up to ``seqs[key]`` has arrived: the ctl keys
        (``state``, ``marking``, ``skills``, ``events``), ``ft/<sensor>`` and ``arm/<arm>``."""
        return all(self.last_seq.get(k, 0) >= int(v) for k, v in seqs.items())

    def quiet_for(self) -> float:
        """Seconds since the last F/T batch (inf before the first): to drain before closing."""
        last = max(self._last_ns.values(), default=0)
        return float("inf") if not last else (self._clock() - last) / 1e9

    def close(self) -> None:
        """Undeclare the subscribers (what is queued is logged first); messages already
        logged stay in the sinks."""
        self._stopping.set()
        self._ft_thread.join(timeout=10)
        self._ft_sub.undeclare()
        for sub in self._subs:
            sub.close()
        self._subs = []

    def __enter__(self) -> CellLogger:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
