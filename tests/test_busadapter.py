"""controller.busadapter's arm channel over real Zenoh on loopback: every arm command carries
the driver time it was decided at, and is "in flight" until its reply, which the
adapter's heartbeat waits for (so no heartbeat can overtake a command, docs/protocol.md 10)."""

from __future__ import annotations

import threading

from bus.keys import CellKeys
from bus.messages import ARM_COMMANDS, SimClock, Stop
from bus.rpc import CommandServer
from bus.testing import loopback_pair
from controller.busadapter import BusOutputs
from waiting import queryable_known, wait_until

KEYS = CellKeys("adapter")


def test_an_arm_command_carries_t_ack_and_holds_the_floor_until_answered() -> None:
    with loopback_pair() as (driver, controller, _port):
        release = threading.Event()
        seen: list[float | None] = []

        def handle(_cmd, info):  # type: ignore[no-untyped-def]
            seen.append(info.t_ack)
            release.wait(5)  # the reply waits: the command stays in flight

        server = CommandServer(driver, KEYS.arm_cmd("arm"), ARM_COMMANDS, handle, info=True)
        outputs = BusOutputs(controller, KEYS)
        try:
            queryable_known(controller, KEYS.arm_cmd("arm"))
            outputs.ack_time = lambda: 0.42
            settled = threading.Event()
            outputs.on_settled = settled.set
            arm = outputs.arm("arm")
            replies: list[object] = []
            arm.send(Stop(id=0), replies.append)
            wait_until(lambda: seen == [0.42], 5, "the command with its t_ack")
            assert outputs.inflight_floor() == 0.42 and not settled.is_set()
            release.set()
            wait_until(lambda: replies, 5, "the reply")
            assert settled.is_set() and outputs.inflight_floor() is None
            outputs.ack_time = None  # no heartbeat (LocalPorts-like use): nothing attached
            release.clear()
            release.set()
            arm.send(Stop(id=0))
            wait_until(lambda: len(seen) == 2, 5, "a second command")
            assert seen[1] is None
        finally:
            outputs.close()
            server.close()


def test_the_acknowledgement_waits_behind_a_command_in_flight() -> None:
    """HeldAck never acknowledges past an unanswered command's t_ack; its reply releases it."""
    from bus.lockstep import HeartbeatSender
    from controller.busadapter import HeldAck

    with loopback_pair() as (_driver, controller, _port):
        heartbeat = HeartbeatSender(controller, KEYS)
        try:
            floor: list[float] = []
            ack = HeldAck(heartbeat, lambda: min(floor, default=None))
            ack.processed(0.10)
            assert heartbeat.t_ack == 0.10
            floor.append(0.10)  # a command sent with t_ack 0.10, not answered yet
            ack.processed(0.11)
            ack.processed(0.12)
            assert heartbeat.t_ack == 0.10
            floor.clear()  # its reply
            ack.release()
            assert heartbeat.t_ack == 0.12
            ack.restart(0.0)  # a new epoch: from its start again
            heartbeat.restart(0.0)
            ack.processed(0.01)
            assert heartbeat.t_ack == 0.01
        finally:
            heartbeat.close()


def _tick(t: float, step: int) -> SimClock:
    return SimClock(t=t, step=step, dt=0.001, lookahead_s=0.02, realtime=False, lockstep=True)


def test_the_epoch_filter_tells_clock_ticks_apart_by_their_step() -> None:
    """Ticks that arrive while a reset is in flight are held; the reply's step says which are
    of the new epoch, even when the old epoch's times are as small (a reset sent again)."""
    from controller.busadapter import EpochFilter

    f = EpochFilter()
    assert f.tick_fresh(_tick(0.01, 4010)) and f.tick_fresh(_tick(0.02, 4020))  # the old epoch, just begun
    f.restart(0.0)
    assert f.hold(_tick(0.03, 4030))  # old epoch, delivered late
    assert f.hold(_tick(0.01, 4040))  # new epoch: the sim reset after step 4030
    assert f.hold(_tick(0.02, 4050))
    assert [k.t for k in f.begin(4030)] == [0.01, 0.02]
    assert not f.hold(_tick(0.03, 4060))  # the reply came: nothing is held any more
    assert f.tick_fresh(_tick(0.03, 4060))
    assert not f.tick_fresh(_tick(0.04, 4030))  # at or before the epoch's first step: older
    # a driver that does not say: times alone decide, as before
    f.restart(0.0)
    assert f.hold(_tick(5.0, 10)) and f.hold(_tick(0.01, 20))
    assert [k.t for k in f.begin(None)] == [0.01]


def test_a_hold_keeps_the_acknowledgement_at_the_cycle_start_until_released() -> None:
    """After a reset the controller holds its acknowledgement at the reset's time (a lock-stepped
    sim then waits at its lookahead) until the cycle has started: the cycle's first commands
    land at the same sim time in every run of a seed."""
    from bus.lockstep import HeartbeatSender
    from controller.busadapter import HeldAck

    with loopback_pair() as (_driver, controller, _port):
        heartbeat = HeartbeatSender(controller, KEYS)
        try:
            floor: list[float] = []
            ack = HeldAck(heartbeat, lambda: min(floor, default=None))
            ack.hold(0.0)
            ack.processed(0.01)
            ack.processed(0.02)
            assert heartbeat.t_ack == 0.0 and ack.wanted == 0.02
            floor.append(0.02)  # the cycle's first command, decided at the tick of 0.02
            ack.unhold()
            assert heartbeat.t_ack == 0.02 and ack.ceiling is None  # up to the command's time
            ack.processed(0.03)
            assert heartbeat.t_ack == 0.02  # and no further while it is in flight
            floor.clear()
            ack.release()
            assert heartbeat.t_ack == 0.03
        finally:
            heartbeat.close()
