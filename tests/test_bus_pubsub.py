"""bus.pubsub: typed streams over Zenoh; malformed samples never reach the callback;
late joiners get the latest state at once."""

from __future__ import annotations

import inspect
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import zenoh

from bus.errors import MessageError
from bus.keys import CellKeys
from bus.messages import ArmState, ControllerState, Event, WrenchBatch
from bus.pubsub import EVENTS_HISTORY, Publisher, StatePublisher, subscribe, subscribe_state
from bus.testing import loopback_pair, sample_messages
from waiting import subscriber_known, wait_until

KEYS = CellKeys("pubsub")


@pytest.fixture
def pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    with loopback_pair() as (a, b, _port):
        yield a, b


def _until(
    cond: Callable[[], bool], timeout: float = 5.0, every: Callable[[], None] | None = None
) -> bool:
    """``cond`` within ``timeout`` s (``every`` called before each look, e.g. to publish again
    until a subscriber's declaration has arrived); fails naming the condition's source."""

    def look() -> bool:
        if every is not None:
            every()
        return cond()

    return wait_until(look, timeout, f"`{inspect.getsource(cond).strip()}`")


def test_stream_round_trip_with_wildcard(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    batch = next(m for m in sample_messages() if isinstance(m, WrenchBatch))
    got: list[tuple[str, object]] = []
    lock = threading.Lock()

    def on_msg(key: str, msg: object) -> None:
        with lock:
            got.append((key, msg))

    sub = subscribe(b, KEYS.all_ft, WrenchBatch, on_msg)
    pubs = [Publisher(a, KEYS.ft(s), WrenchBatch) for s in ("left_wrist", "fixture")]
    assert _until(lambda: len(got) >= 2, every=lambda: [p.put(batch) for p in pubs])
    keys = {k for k, _ in got}
    assert keys == {KEYS.ft("left_wrist"), KEYS.ft("fixture")}
    assert all(m == batch for _, m in got)
    with pytest.raises(TypeError, match="expected WrenchBatch, got ArmState"):
        pubs[0].put(next(m for m in sample_messages() if isinstance(m, ArmState)))
    for p in pubs:
        p.close()
    sub.close()


def test_malformed_samples_go_to_on_error(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    good: list[object] = []
    bad: list[tuple[str, MessageError]] = []
    key = KEYS.arm_state("left")
    sub = subscribe(
        b, key, ArmState, lambda k, m: good.append(m), on_error=lambda k, e: bad.append((k, e))
    )
    state = next(m for m in sample_messages() if isinstance(m, ArmState))
    truncated = state.encode()[:-8]
    assert _until(lambda: bool(bad), every=lambda: a.put(key, truncated))
    assert good == [] and sub.received == 0 and sub.rejected >= 1
    k, err = bad[0]
    assert k == key and str(err).startswith(f"{key}: payload: arm.state (7 joints) body must be")
    assert _until(lambda: bool(good), every=lambda: a.put(key, state.encode()))
    assert good[0] == state
    sub.close()


def test_late_joiner_gets_the_current_state(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    pub = StatePublisher(a, KEYS.ctl_state, ControllerState)
    # late means after those went out: on a loaded machine the puts can still be queued when a
    # subscriber declared at once is learnt, and it then receives them live; a plain subscriber
    # on b that has seen the last one says they went out
    went_out: list[int] = []
    watch = subscribe(b, KEYS.ctl_state, ControllerState, lambda k, m: went_out.append(m.seq))
    subscriber_known(a, KEYS.ctl_state)
    for seq, life in enumerate(("idle", "starting", "running"), start=1):
        pub.put(ControllerState(t=0.1 * seq, seq=seq, lifecycle=life, net="peg"))
    wait_until(lambda: 3 in went_out, 5, "the three states to reach b")
    watch.close()
    got: list[ControllerState] = []
    t0 = time.monotonic()
    sub = subscribe_state(b, KEYS.ctl_state, ControllerState, lambda k, m: got.append(m))
    assert _until(lambda: bool(got))
    assert time.monotonic() - t0 < 1.0
    assert [m.lifecycle for m in got] == ["running"]  # only the latest, at once
    pub.put(ControllerState(t=0.5, seq=4, lifecycle="paused", net="peg"))
    assert _until(lambda: len(got) == 2)
    assert got[-1].lifecycle == "paused" and pub.latest == got[-1]
    sub.close()
    pub.close()


def test_late_joiner_gets_recent_event_history(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    assert EVENTS_HISTORY >= 10
    pub = StatePublisher(a, KEYS.ctl_events, Event, history=EVENTS_HISTORY)
    for seq in range(1, 6):
        pub.put(Event(t=seq * 0.01, seq=seq, kind="firing", name=f"t{seq}"))
    got: list[Event] = []
    sub = subscribe_state(
        b, KEYS.ctl_events, Event, lambda k, m: got.append(m), history=EVENTS_HISTORY
    )
    assert _until(lambda: len(got) == 5)
    assert [e.seq for e in got] == [1, 2, 3, 4, 5]
    sub.close()
    pub.close()


def test_state_subscriber_first_then_publisher_appears(
    pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = pair
    got: list[ControllerState] = []
    sub = subscribe_state(
        b, "petricell/v1/*/ctl/state", ControllerState, lambda k, m: got.append(m)
    )
    pub = StatePublisher(a, KEYS.ctl_state, ControllerState)
    pub.put(ControllerState(t=0.0, seq=1, lifecycle="idle"))
    assert _until(lambda: bool(got))
    assert got[0].lifecycle == "idle"
    sub.close()
    pub.close()


def test_ordered_subscription_keeps_wire_order_across_keys(
    pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    from bus.messages import SimClock
    from bus.pubsub import subscribe_ordered

    a, b = pair
    seen: list[tuple[str, int]] = []
    done = threading.Event()

    def on_batch(key: str, m: WrenchBatch) -> None:
        seen.append(("ft", m.seq))

    def on_clock(key: str, m: SimClock) -> None:
        seen.append(("clock", m.step))
        if m.step == 199:
            done.set()

    routes = {KEYS.ft("fixture"): (WrenchBatch, on_batch), KEYS.sim_clock: (SimClock, on_clock)}
    sub = subscribe_ordered(b, KEYS.prefix + "/**", routes)
    ft = Publisher(a, KEYS.ft("fixture"), WrenchBatch)
    from bus import qos

    clock = Publisher(a, KEYS.sim_clock, SimClock, qos_profile=qos.CLOCK)
    other = Publisher(a, KEYS.ft("unrouted"), WrenchBatch)
    probe = WrenchBatch(seq=99999, t=[0.0], wrench=[[0.0] * 6])
    assert _until(lambda: bool(seen), every=lambda: ft.put(probe))
    for i in range(200):
        other.put(WrenchBatch(seq=i, t=[i * 0.001], wrench=[[0.0] * 6]))
        ft.put(WrenchBatch(seq=i, t=[i * 0.001], wrench=[[0.0] * 6]))
        clock.put(
            SimClock(t=i * 0.001, step=i, dt=0.001, lookahead_s=0.02, realtime=False, lockstep=True)
        )
    assert done.wait(3)
    probes = sum(1 for x in seen if x == ("ft", 99999))
    got = [x for x in seen if x != ("ft", 99999)]
    # F/T uses DROP (a starved machine may lose some), the clock BLOCK (never lost); what
    # arrives must be in wire order: each batch before the clock tick published after it.
    assert [x for x in got if x[0] == "clock"] == [("clock", i) for i in range(200)]
    rank = {x: n for n, x in enumerate(x for i in range(200) for x in (("ft", i), ("clock", i)))}
    assert [rank[x] for x in got] == sorted(rank[x] for x in got)
    assert sub.received == len(got) + probes and sub.rejected == 0
    with pytest.raises(ValueError, match="is not inside"):
        subscribe_ordered(b, KEYS.prefix + "/sim/**", routes)
    for p in (ft, clock, other):
        p.close()
    sub.close()
