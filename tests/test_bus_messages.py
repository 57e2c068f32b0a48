"""bus.messages: every message round-trips; malformed payloads are refused naming the field."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus.codec import BINARY_TYPES, JSON_TYPES, decode_any
from bus.errors import MessageError
from bus.messages import (
    ARM_COMMANDS,
    ArmState,
    CameraSnapshot,
    ControllerCommand,
    Heartbeat,
    ImpedanceTarget,
    Marking,
    SimClock,
    Stop,
    WrenchBatch,
)
from bus.testing import sample_messages

SAMPLES = sample_messages()


def _id(m: object) -> str:
    return type(m).__name__


def test_samples_cover_every_registered_type() -> None:
    registered = set(JSON_TYPES) | {c.TYPE for c in BINARY_TYPES.values()}
    assert {type(m).TYPE for m in SAMPLES} == registered


@pytest.mark.parametrize("msg", SAMPLES, ids=_id)
def test_round_trip(msg: object) -> None:
    data = msg.encode()  # type: ignore[attr-defined]
    assert isinstance(data, bytes)
    assert type(msg).decode(data) == msg  # type: ignore[attr-defined]
    assert decode_any(data) == msg


@pytest.mark.parametrize(
    "msg", [m for m in SAMPLES if m.ENCODING == JSON_TYPES["ack"].ENCODING], ids=_id
)
def test_json_carries_type_and_version(msg: object) -> None:
    obj = json.loads(msg.encode())  # type: ignore[attr-defined]
    assert obj["msg"] == type(msg).TYPE and obj["v"] == type(msg).VERSION  # type: ignore[attr-defined]


def _impedance(**changes: object) -> bytes:
    obj = json.loads(SAMPLES[0].encode())
    obj.update(changes)
    return json.dumps(obj).encode()


@pytest.mark.parametrize(
    ("payload", "error"),
    [
        (b"", "payload: invalid JSON"),
        (b"\xff\xfe", "payload: not a petricell message"),
        (b"[1, 2]", "payload: must be a JSON object"),
        (b'{"v": 1}', "msg: missing required field"),
        (b'{"msg": "arm.fly", "v": 1}', "msg: unknown message type 'arm.fly'"),
        (_impedance(v=2), "v: arm.impedance schema version 2 is not supported"),
        (_impedance(v="1"), "v: must be an integer"),
        (_impedance(extra=1), "extra: unknown field"),
        (_impedance(stiffness=[1, 2, 3]), "stiffness: must have 6 elements, got 3"),
        (_impedance(stiffness=[1, 2, -3, 4, 5, 6]), "stiffness[2]: must be >= 0.0"),
        (_impedance(stiffness=[1, 2, "3", 4, 5, 6]), "stiffness[2]: must be a number"),
        (_impedance(pose=[0, 0, 0, 0, 0, 0, 2]), "pose: quaternion [qx, qy, qz, qw] must be unit"),
        (_impedance(id=-1), "id: must be >= 0"),
        (_impedance(id=True), "id: must be an integer, got bool"),
        (_impedance(ramp_s=1e9), "ramp_s: must be <= 60.0"),
        (_impedance(primitive="dance"), "primitive: must be one of"),
        (b'{"msg":"arm.stop","v":1,"id":1,"id":2}', "id: duplicate field"),
        (b'{"msg":"arm.stop","v":1,"id":NaN}', "payload: NaN is not allowed"),
        (b'{"msg":"arm.stop","v":1}', "id: missing required field"),
        (b'{"msg":"ft.wrench","v":1}', "msg: unknown message type 'ft.wrench'"),
        (
            b'{"msg":"arm.guarded_move","v":1,"id":1,"twist":[2,0,0,0,0,0],"guard":"max","f_limit":5}',
            "twist: linear speed 2 m/s above 1.0 m/s",
        ),
        (
            b'{"msg":"arm.guarded_move","v":1,"id":1,"twist":[0,0,0,0,0,0],"guard":"max","f_limit":0}',
            "f_limit: must be > 0 for guard 'max'",
        ),
        (
            b'{"msg":"arm.guarded_move","v":1,"id":1,"twist":[0,0,0,0,0,0],"guard":"max","f_limit":5,"sensor":"a/b"}',
            "sensor: 'a/b' contains forbidden character(s) '/'",
        ),
    ],
)
def test_malformed_arm_commands_name_the_field(payload: bytes, error: str) -> None:
    with pytest.raises(MessageError) as exc:
        decode_any(payload, ARM_COMMANDS)
    assert error in str(exc.value)
    assert "\n" not in str(exc.value)


def test_binary_message_refused_on_a_command_key() -> None:
    with pytest.raises(MessageError, match="msg: heartbeat not accepted here"):
        decode_any(Heartbeat(seq=1, t_ack=0.0, wall=0.0).encode(), ARM_COMMANDS)


def test_building_an_invalid_message_fails_before_sending() -> None:
    with pytest.raises(MessageError, match="damping: must have 6 elements"):
        ImpedanceTarget(id=1, pose=(0, 0, 0, 0, 0, 0, 1), stiffness=(0,) * 6, damping=(0,) * 5)
    with pytest.raises(MessageError, match="classifier: required by command 'swap'"):
        ControllerCommand(id=1, command="swap", transition="t1")
    with pytest.raises(MessageError, match="transition: only allowed with command 'swap'"):
        ControllerCommand(id=1, command="pause", transition="t1")
    with pytest.raises(MessageError, match=r"places\.p1\[0\]\.x: must be finite"):
        Marking(t=0.0, seq=0, places={"p1": ({"x": float("nan")},)})


def _wrench() -> WrenchBatch:
    return next(m for m in SAMPLES if isinstance(m, WrenchBatch))


def test_binary_malformed() -> None:
    good = _wrench().encode()
    cases = [
        (b"PC", "shorter than the 4-byte header"),
        (b"XY" + good[2:], "payload: not a petricell message"),
        (good[:2] + bytes([99]) + good[3:], "unknown binary type id 99"),
        (good[:3] + bytes([2]) + good[4:], "v: ft.wrench schema version 2 is not supported"),
        (good[:-8], "ft.wrench (10 samples) body must be 568 bytes, got 560"),
        (good + b"\0", "body must be 568 bytes, got 569"),
    ]
    for payload, error in cases:
        with pytest.raises(MessageError) as exc:
            decode_any(payload)
        assert error in str(exc.value), (payload[:8], str(exc.value))
    with pytest.raises(MessageError, match="payload: bad magic b'XY'"):
        WrenchBatch.decode(b"XY" + good[2:])
    with pytest.raises(MessageError, match=r"payload: type id 2 \(arm.state\), expected 1"):
        WrenchBatch.decode(good[:2] + bytes([2]) + good[3:])
    nan = bytearray(good)
    struct.pack_into("<d", nan, 12 + 80 + 16, float("nan"))
    with pytest.raises(MessageError, match="wrench: must be finite"):
        WrenchBatch.decode(bytes(nan))
    inf = bytearray(good)
    struct.pack_into("<d", inf, 12 + 80 + 8 * 59, float("-inf"))  # the batch's last value
    with pytest.raises(MessageError, match="wrench: must be finite"):
        WrenchBatch.decode(bytes(inf))
    # huge but finite values whose sum overflows are still finite: accepted
    big = WrenchBatch(seq=1, t=np.array([0.0, 0.001]), wrench=np.full((2, 6), 1.7e308))
    assert np.all(WrenchBatch.decode(big.encode()).wrench == 1.7e308)
    back = bytearray(good)
    struct.pack_into("<d", back, 12 + 8, 0.0)  # second timestamp before the first
    with pytest.raises(MessageError, match="t: sample times must be non-decreasing"):
        WrenchBatch.decode(bytes(back))


def test_arm_state_binary_checks() -> None:
    state = next(m for m in SAMPLES if isinstance(m, ArmState))
    data = bytearray(state.encode())
    assert len(data) == 192 + 24 * 7
    bad = bytearray(data)
    bad[20] = 42
    with pytest.raises(MessageError, match="status: unknown motion status code 42"):
        ArmState.decode(bytes(bad))
    bad = bytearray(data)
    struct.pack_into("<d", bad, 24 + 8 * 6, 3.0)  # qw = 3: not a unit quaternion
    with pytest.raises(MessageError, match="pose: quaternion"):
        ArmState.decode(bytes(bad))
    with pytest.raises(MessageError, match="q: q, dq, tau must have equal lengths"):
        ArmState(**{**state.__dict__, "dq": (0.0,)})


def test_camera_snapshot_checks() -> None:
    snap = next(m for m in SAMPLES if isinstance(m, CameraSnapshot))
    assert snap.part_mask("peg").sum() == 4
    data = snap.encode()
    with pytest.raises(MessageError, match="payload: 1 bytes after the last image"):
        CameraSnapshot.decode(data + b"\0")
    with pytest.raises(MessageError, match="depth: truncated"):
        CameraSnapshot.decode(data[:-1])
    masks = snap.masks.copy()
    masks[0, 0] = 9
    with pytest.raises(MessageError, match="masks: pixel value 9 is not a listed part id"):
        CameraSnapshot(**{**snap.__dict__, "masks": masks})
    with pytest.raises(MessageError, match="rgb: dtype must be uint8"):
        CameraSnapshot(**{**snap.__dict__, "rgb": snap.rgb.astype(np.float32)})


def test_sim_clock_flags_round_trip() -> None:
    for realtime in (False, True):
        for lockstep in (False, True):
            c = SimClock(
                t=1.0, step=1, dt=0.001, lookahead_s=0.02, realtime=realtime, lockstep=lockstep
            )
            assert SimClock.decode(c.encode()) == c
    assert len(c.encode()) == 40


def test_wrench_batch_force_norm() -> None:
    w = WrenchBatch(seq=0, t=[0.0], wrench=[[3.0, 4.0, 0.0, 9.0, 9.0, 9.0]])
    assert w.force_norm.tolist() == [5.0]


# --- property tests ---------------------------------------------------------------------------

finite = st.floats(
    allow_nan=False, allow_infinity=False, width=64, min_value=-1e300, max_value=1e300
)
u32 = st.integers(0, 2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 50), seq=u32, data=st.data())
def test_wrench_batch_property(n: int, seq: int, data: st.DataObject) -> None:
    t = np.sort(np.array(data.draw(st.lists(finite, min_size=n, max_size=n))))
    w = np.array(
        data.draw(st.lists(st.lists(finite, min_size=6, max_size=6), min_size=n, max_size=n))
    )
    msg = WrenchBatch(seq=seq, t=t, wrench=w)
    assert WrenchBatch.decode(msg.encode()) == msg


@settings(max_examples=60, deadline=None)
@given(
    cid=u32,
    xyz=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
    quat=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
        lambda q: sum(c * c for c in q) > 0.1
    ),
    k=st.lists(st.floats(0, 1e5), min_size=6, max_size=6),
    d=st.lists(st.floats(0, 1e4), min_size=6, max_size=6),
    ramp=st.floats(0, 60),
)
def test_impedance_property(cid, xyz, quat, k, d, ramp) -> None:  # type: ignore[no-untyped-def]
    norm = sum(c * c for c in quat) ** 0.5
    pose = (*xyz, *(c / norm for c in quat))
    msg = ImpedanceTarget(id=cid, pose=pose, stiffness=k, damping=d, ramp_s=ramp)
    assert ImpedanceTarget.decode(msg.encode()) == msg


@settings(max_examples=60, deadline=None)
@given(
    t=finite,
    seq=u32,
    cmd=u32,
    n=st.integers(0, 32),
    data=st.data(),
    status=st.sampled_from(["holding", "guarded", "fault"]),
)
def test_arm_state_property(t, seq, cmd, n, data, status) -> None:  # type: ignore[no-untyped-def]
    joints = [tuple(data.draw(st.lists(finite, min_size=n, max_size=n))) for _ in range(3)]
    pose = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    msg = ArmState(
        t=t,
        seq=seq,
        cmd_id=cmd,
        status=status,
        gripper="open",
        pose=pose,
        twist=tuple(data.draw(st.lists(finite, min_size=6, max_size=6))),
        target=pose,
        gripper_width=0.04,
        q=joints[0],
        dq=joints[1],
        tau=joints[2],
    )
    assert ArmState.decode(msg.encode()) == msg


json_leaf = st.none() | st.booleans() | st.integers(-(2**53), 2**53) | finite | st.text(max_size=8)
json_value = st.recursive(
    json_leaf,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=10,
)


@settings(max_examples=60, deadline=None)
@given(tokens=st.lists(json_value, max_size=5), seq=u32)
def test_marking_property(tokens: list[object], seq: int) -> None:
    msg = Marking(t=0.0, seq=seq, places={"p": tuple(tokens)})
    back = Marking.decode(msg.encode())
    assert back == Marking(t=0.0, seq=seq, places={"p": tuple(json.loads(json.dumps(tokens)))})


@settings(max_examples=100, deadline=None)
@given(junk=st.binary(max_size=200))
def test_random_bytes_never_escape_as_other_errors(junk: bytes) -> None:
    try:
        decode_any(junk)
    except MessageError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=100, deadline=None)
@given(cut=st.integers(0, 200), flip=st.integers(0, 255), pos=st.integers(0, 199))
def test_corrupted_binary_frames_fail_cleanly(cut: int, flip: int, pos: int) -> None:
    for msg in SAMPLES:
        if msg.ENCODING == Stop(id=1).ENCODING:
            continue
        data = bytearray(msg.encode()[: max(cut, 4)] if cut < 100 else msg.encode())
        if pos < len(data):
            data[pos] ^= flip
        try:
            decoded = decode_any(bytes(data))
        except MessageError:
            continue
        assert type(decoded).TYPE  # decoded into some valid message


JSON_SAMPLES = [m for m in SAMPLES if m.encode()[:1] == b"{"]


@pytest.mark.parametrize("msg", JSON_SAMPLES, ids=_id)
def test_every_field_is_checked(msg: object) -> None:
    import dataclasses

    cls = type(msg)
    good = json.loads(msg.encode())  # type: ignore[attr-defined]
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required:
            missing = {k: v for k, v in good.items() if k != f.name}
            with pytest.raises(MessageError, match=rf"^{f.name}: missing required field"):
                decode_any(json.dumps(missing).encode())
        wrong = {**good, f.name: {"not": ["the", "right", "type"]}}
        if isinstance(good.get(f.name), dict):
            wrong[f.name] = [1]  # objects (maps, free JSON data): a list is the wrong type
        with pytest.raises(MessageError) as exc:
            decode_any(json.dumps(wrong).encode())
        assert str(exc.value).startswith(f.name), (cls.TYPE, f.name, str(exc.value))


def test_oversized_json_fails_at_the_sender() -> None:
    big = Marking(t=0.0, seq=0, places={"p": tuple({"blob": "x" * 1000} for _ in range(1100))})
    with pytest.raises(
        MessageError, match=r"payload: ctl.marking encodes to \d+ bytes, over 1048576"
    ):
        big.encode()


def test_spoken_and_incompatible() -> None:
    from bus.messages import incompatible, spoken

    ours = spoken()
    assert ours["arm.impedance"] == 1 and ours["ft.wrench"] == 1 and len(ours) == len(SAMPLES) - 2
    assert incompatible(ours) == []
    assert incompatible({"arm.stop": 2, "arm.fly": 1}) == [
        "arm.stop: the other side speaks v2, this side v1",
        "arm.fly: unknown to this side",
    ]
    assert incompatible({}, needed=("arm.state",)) == ["arm.state: not spoken by the other side"]
