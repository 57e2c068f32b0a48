"""bus.rpc: the command server validates before acting; the client gets acks or errors."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
import zenoh

from bus.errors import BusTimeout, CommandError, CommandRejected
from bus.keys import CellKeys
from bus.messages import (
    ARM_COMMANDS,
    Ack,
    ErrorReply,
    Gripper,
    GuardedMove,
    ImpedanceTarget,
    Injection,
    InjectRequest,
    ResetDone,
    ResetRequest,
    Stop,
)
from bus.rpc import CommandClient, CommandServer
from bus.testing import loopback_pair, sample_messages
from waiting import queryable_known, wait_until

KEYS = CellKeys("rpc")
ARM = KEYS.arm_cmd("left")


@pytest.fixture
def pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    with loopback_pair() as (a, b, _port):
        yield a, b


def _wait_for_queryable(client: CommandClient) -> None:
    def answers() -> bool:
        try:
            client.call(Stop(id=0), timeout=0.2)
            return True
        except BusTimeout:
            return False

    wait_until(answers, 10, f"the queryable on {client.key} to answer")


def test_ack_for_every_arm_command(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    seen: list[object] = []
    with CommandServer(a, ARM, ARM_COMMANDS, seen.append, clock=lambda: 12.5) as _srv:
        client = CommandClient(b, ARM)
        _wait_for_queryable(client)
        seen.clear()
        for cmd in [m for m in sample_messages() if isinstance(m, ARM_COMMANDS)]:
            ack = client.call(cmd)
            assert isinstance(ack, Ack) and ack.id == cmd.id and ack.t == 12.5
        assert [type(c) for c in seen] == [ImpedanceTarget, GuardedMove, GuardedMove, Stop, Gripper]
        client.close()


def test_fresh_ids_are_assigned(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    ids: list[int] = []
    with CommandServer(a, ARM, ARM_COMMANDS, lambda c: ids.append(c.id)):
        client = CommandClient(b, ARM)
        _wait_for_queryable(client)
        first, second = client.call(Stop(id=0)), client.call(Stop(id=0))
        assert first.id != second.id and first.id > 0 and ids[-2:] == [first.id, second.id]
        client.close()


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (None, "payload: missing"),
        (b"not json", "payload: invalid JSON"),
        (b'{"msg":"arm.stop","v":1,"id":"seven"}', "id: must be an integer, got str"),
        (
            b'{"msg":"arm.impedance","v":1,"id":4,"pose":[0,0,0,0,0,0,1],"stiffness":[1,1,1,1,1,1],'
            b'"damping":[1,1,1,1,1,1],"ramp_s":-1}',
            "ramp_s: must be >= 0.0",
        ),
        (
            b'{"msg":"ctl.command","v":1,"id":1,"command":"pause"}',
            "msg: unknown message type 'ctl.command'",
        ),
    ],
)
def test_malformed_command_gets_an_error_and_the_handler_never_runs(
    pair: tuple[zenoh.Session, zenoh.Session], payload: bytes | None, reason: str
) -> None:
    a, b = pair
    calls: list[object] = []
    with CommandServer(a, ARM, ARM_COMMANDS, calls.append) as srv:
        _wait_for_queryable(CommandClient(b, ARM))
        calls.clear()
        replies = list(b.get(ARM, payload=payload, timeout=1.0))
        assert len(replies) == 1 and replies[0].err is not None
        err = ErrorReply.decode(replies[0].err.payload)
        assert err.code == "malformed" and reason in err.reason
        assert calls == [] and srv.refused == 1
    if payload and b'"id":4' in payload:
        assert err.id == 4


def test_rejection_and_internal_errors_reach_the_client(
    pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    a, b = pair

    def handler(cmd: object) -> None:
        if isinstance(cmd, Gripper):
            raise CommandRejected("gripper: width 0.3 m above this gripper's 0.08 m")
        if isinstance(cmd, GuardedMove):
            raise RuntimeError("boom")

    with CommandServer(a, ARM, ARM_COMMANDS, handler):
        client = CommandClient(b, ARM)
        _wait_for_queryable(client)
        with pytest.raises(CommandError) as exc:
            client.call(Gripper(id=0, action="open", width_m=0.3))
        assert exc.value.code == "rejected" and "above this gripper" in exc.value.reason
        assert str(exc.value).startswith(f"{ARM}: rejected: gripper:")
        with pytest.raises(CommandError, match="internal: RuntimeError: boom") as exc:
            client.call(GuardedMove(id=0, twist=(0.0,) * 6, guard="min", f_limit=1.0))
        client.close()


def test_typed_replies(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    inj = next(m for m in sample_messages() if isinstance(m, Injection))

    def handle(cmd: object) -> object:
        if isinstance(cmd, InjectRequest):
            return inj
        if isinstance(cmd, ResetRequest):
            return ResetDone(id=cmd.id, t=0.0, cycle=1, injection=inj)
        return Ack(id=0, t=0.0)  # wrong type on purpose for the next check

    with CommandServer(a, KEYS.sim_reset, (ResetRequest, InjectRequest), handle):
        client = CommandClient(b, KEYS.sim_reset)
        queryable_known(b, KEYS.sim_reset)
        done = client.call(ResetRequest(id=0, seed=3))
        assert isinstance(done, ResetDone) and done.injection == inj
        assert client.call(InjectRequest(id=0, seed=3)) == inj
        client.close()


def test_no_server_is_a_timeout_not_a_hang(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    _a, b = pair
    client = CommandClient(b, KEYS.arm_cmd("nobody"), timeout=0.3)
    t0 = time.monotonic()
    with pytest.raises(BusTimeout, match=r"no reply within 0\.3 s"):
        client.call(Stop(id=0))
    assert time.monotonic() - t0 < 1.0
    client.close()


def test_slow_server_times_out(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    release = threading.Event()
    with CommandServer(a, ARM, ARM_COMMANDS, lambda c: release.wait(2) and None):
        client = CommandClient(b, ARM, timeout=0.3)
        release.set()
        _wait_for_queryable(client)
        release.clear()
        with pytest.raises(BusTimeout):
            client.call(Stop(id=0))
        release.set()
        client.close()


def test_send_is_non_blocking_and_reports_once(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    with CommandServer(a, ARM, ARM_COMMANDS, lambda c: None):
        client = CommandClient(b, ARM, timeout=0.5)
        _wait_for_queryable(client)
        results: list[object] = []
        done = threading.Event()

        def on_reply(r: object) -> None:
            results.append(r)
            done.set()

        cid = client.send(Stop(id=0), on_reply=on_reply)
        assert done.wait(2)
        # a negative, so time passing is the test: past the client's 0.5 s timeout, a second
        # report (a timeout after the ack) would have come
        time.sleep(0.6)
        assert len(results) == 1 and isinstance(results[0], Ack) and results[0].id == cid
        client.close()
    lost = CommandClient(b, KEYS.arm_cmd("nobody"), timeout=0.2)
    results.clear()
    done.clear()
    t0 = time.monotonic()
    lost.send(Stop(id=0), on_reply=on_reply)
    assert time.monotonic() - t0 < 0.1
    assert done.wait(2)
    assert len(results) == 1 and isinstance(results[0], BusTimeout)
    lost.close()


def test_full_size_camera_snapshot_through_a_query(
    pair: tuple[zenoh.Session, zenoh.Session],
) -> None:
    import numpy as np

    from bus.messages import CameraRequest, CameraSnapshot, Intrinsics, Part

    a, b = pair
    h, w = 480, 640
    rng = np.random.default_rng(1)
    masks = np.zeros((h, w), dtype=np.uint16)
    masks[100:200, 300:400] = 1
    masks[300:, :] = 2

    def snap(req: CameraRequest) -> CameraSnapshot:
        return CameraSnapshot(
            t=1.0,
            intrinsics=Intrinsics(width=w, height=h, fx=500.0, fy=500.0, cx=320.0, cy=240.0),
            pose=(0.0, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0),
            parts=(Part(id=1, name="peg"), Part(id=2, name="plate")),
            rgb=rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
            masks=masks,
            depth=np.full((h, w), 1.1, dtype=np.float32) if req.depth else None,
        )

    key = KEYS.camera("top")
    with CommandServer(a, key, (CameraRequest,), snap):
        client = CommandClient(b, key, timeout=5.0)
        queryable_known(b, key)
        got = client.call(CameraRequest(id=0, depth=True))
        assert isinstance(got, CameraSnapshot)
        assert got.rgb.shape == (h, w, 3) and got.depth is not None and got.depth.shape == (h, w)
        assert int(got.part_mask("peg").sum()) == 100 * 100
        assert np.array_equal(got.masks, masks)
        client.close()


def test_the_acknowledged_time_travels_with_a_command(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    """``t_ack=`` rides as the query's attachment; a server built with ``info=True`` gets it, and
    refuses an attachment that is not one, before its handler runs."""
    import struct

    from bus.rpc import CommandInfo

    a, b = pair
    seen: list[CommandInfo] = []
    with CommandServer(a, ARM, ARM_COMMANDS, lambda _cmd, info: seen.append(info), info=True):
        queryable_known(b, ARM)
        with CommandClient(b, ARM) as client:
            client.call(Stop(id=0), t_ack=0.25)
            client.call(Stop(id=0))
            done = threading.Event()
            client.send(Stop(id=0), lambda _r: done.set(), t_ack=1.5)
            assert done.wait(5)
        assert [i.t_ack for i in seen] == [0.25, None, 1.5]
        for junk in (b"junk", b"petricell.t_ack:" + b"\x00" * 3,
                     b"petricell.t_ack:" + struct.pack("<d", float("nan"))):
            replies = list(b.get(ARM, payload=Stop(id=7).encode(), encoding=Stop.ENCODING,
                                 attachment=junk, timeout=2.0))
            err = ErrorReply.decode(replies[0].err.payload.to_bytes())
            assert err.code == "malformed" and "attachment" in err.reason
        assert len(seen) == 3  # the handler never saw them
