"""bus.lockstep: the 100 ms watchdog, the sim's lock-step gate, the controller heartbeat."""

from __future__ import annotations

import itertools
import threading

from bus.keys import CellKeys
from bus.lockstep import HeartbeatSender, LockstepGate, Watchdog
from bus.messages import Heartbeat
from bus.pubsub import subscribe
from bus.testing import loopback_pair
from waiting import subscriber_known, wait_until

KEYS = CellKeys("lockstep")


def test_watchdog_holds_after_100_ms_without_feed() -> None:
    wd = Watchdog()
    assert wd.expired(0.0)  # nothing fed yet: hold
    wd.feed(1.0)
    assert not wd.expired(1.1)
    assert wd.expired(1.1001)
    wd.feed(0.5)  # an older time never moves it back
    assert wd.expired(1.11)
    wd.reset()
    assert wd.expired(0.0)


def test_gate_free_running_without_controller_or_in_realtime() -> None:
    gate = LockstepGate(0.02)
    assert gate.limit() is None and gate.wait_for(100.0, timeout=0)
    rt = LockstepGate(0.02, realtime=True)
    rt.controller_present(True, 0.0)
    assert not rt.active and rt.limit() is None and rt.wait_for(100.0, timeout=0)


def test_gate_limits_to_ack_plus_lookahead() -> None:
    gate = LockstepGate(0.02)
    gate.restart(1.0)  # the sim is at 1.0 s
    gate.controller_present(True, now=1.0)
    assert gate.active and gate.limit() == 1.02
    assert gate.wait_for(1.02, timeout=0)
    assert not gate.wait_for(1.021, timeout=0.01)
    assert gate.on_heartbeat(Heartbeat(seq=1, t_ack=1.01, wall=0.0))
    assert abs(gate.limit() - 1.03) < 1e-12
    gate.on_heartbeat(Heartbeat(seq=2, t_ack=0.5, wall=0.0))  # never backwards
    assert abs(gate.limit() - 1.03) < 1e-12
    gate.restart(0.0)
    assert gate.limit() == 0.02
    gate.controller_present(False, now=0.0)
    assert gate.limit() is None


def _blocked(gate: LockstepGate) -> bool:
    # a thread inside Condition.wait is on its waiter list, and notify takes it off: so "on the
    # list again after a notify" means it woke, looked, and went back to waiting (no fixed sleep)
    return bool(gate._cond._waiters)  # type: ignore[attr-defined]


def test_gate_wakes_the_sim_on_heartbeat_and_on_controller_loss() -> None:
    gate = LockstepGate(0.02)
    gate.controller_present(True, now=0.0)
    assert gate.wait_for(0.02, timeout=0)
    woke: list[bool] = []
    t = threading.Thread(target=lambda: woke.append(gate.wait_for(0.05, timeout=10)))
    t.start()
    wait_until(lambda: _blocked(gate), 5, "the sim blocked in wait_for(0.05)")
    assert not woke
    gate.on_heartbeat(Heartbeat(seq=1, t_ack=0.02, wall=0.0))
    wait_until(lambda: _blocked(gate) or woke, 5, "the sim to wake on the heartbeat and wait again")
    assert not woke  # 0.05 > 0.02 + 0.02 still
    assert gate.wait_for(0.04, timeout=0)
    gate.on_heartbeat(Heartbeat(seq=2, t_ack=0.04, wall=0.0))
    t.join(5)
    assert woke == [True]
    t = threading.Thread(target=lambda: woke.append(gate.wait_for(1.0, timeout=10)))
    t.start()
    wait_until(lambda: _blocked(gate), 5, "the sim blocked in wait_for(1.0)")
    gate.controller_present(False, now=0.05)
    t.join(5)
    assert woke == [True, True]


def test_heartbeat_sender_over_zenoh() -> None:
    with loopback_pair() as (a, b, _port):
        got: list[Heartbeat] = []
        sub = subscribe(a, KEYS.ctl_heartbeat, Heartbeat, lambda k, m: got.append(m))
        with HeartbeatSender(b, KEYS, period_s=0.01, resend_s=0.05) as hb:
            subscriber_known(b, KEYS.ctl_heartbeat)
            hb.beat()
            wait_until(lambda: got, 5, "the first heartbeat")
            got.clear()
            for i in range(1, 21):  # 20 ms of sim time processed in 1 ms steps -> 2 beats
                hb.processed(i * 0.001)
            wait_until(lambda: len(got) >= 2, 5, "two heartbeats for 20 ms of processed time")
            acks = [round(h.t_ack, 9) for h in got]
            assert acks[:2] == [0.01, 0.02], acks  # one beat per 10 ms of processed time
            assert all(x.seq < y.seq for x, y in itertools.pairwise(got))
            # no progress: the wall-clock resend keeps the watchdog fed with the same t_ack
            hb.start()
            got.clear()
            wait_until(lambda: len(got) >= 2, 5, "two wall-clock resends")
            assert {h.t_ack for h in got} == {hb.t_ack}
        sub.close()


def test_heartbeat_that_overtakes_the_token_is_kept() -> None:
    gate = LockstepGate(0.02)
    gate.restart(0.5)  # free-running sim reached 0.5 s
    assert gate.on_heartbeat(Heartbeat(seq=1, t_ack=0.5, wall=0.0))
    gate.controller_present(True, now=0.4)
    assert abs(gate.limit() - 0.52) < 1e-12


def test_stale_heartbeat_from_before_a_reset_is_ignored() -> None:
    gate = LockstepGate(0.02)
    gate.controller_present(True, now=0.0)
    for i in range(1, 251):  # a cycle of 5 s in 20 ms steps, acknowledged as it goes
        assert gate.wait_for(i * 0.02, timeout=0)
        assert gate.on_heartbeat(Heartbeat(seq=i, t_ack=i * 0.02, wall=0.0))
    gate.restart(0.0)  # sim.reset: sim time starts again at 0
    assert not gate.on_heartbeat(Heartbeat(seq=251, t_ack=5.0, wall=0.0))  # in flight
    assert gate.limit() == 0.02
    assert not gate.wait_for(0.03, timeout=0)
