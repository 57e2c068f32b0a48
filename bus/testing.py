"""Loopback sessions for tests and benchmarks: a free port, isolated from every other test.

Each pair uses its own ``tcp/127.0.0.1:<free port>`` with multicast scouting off, so tests
running in parallel (other engineers, other processes) never see each other's traffic.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import zenoh

from bus.codec import Message
from bus.errors import BusConfigError
from bus.session import loopback, open_session


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def open_listener(attempts: int = 5) -> tuple[zenoh.Session, int]:
    """Open a session listening on a free loopback port; return it and the port."""
    last: BusConfigError | None = None
    for _ in range(attempts):
        port = free_port()
        try:
            return open_session(loopback(port, listen=True)), port
        except BusConfigError as exc:  # the port was taken in between: try another
            last = exc
    assert last is not None
    raise last


def bus_block(port: int) -> dict[str, Any]:
    """The ``bus:`` block of a process that connects to ``port`` (e.g. for ``python -m sim``)."""
    return loopback(port, listen=False)


@contextmanager
def loopback_pair() -> Iterator[tuple[zenoh.Session, zenoh.Session, int]]:
    """Two connected sessions ``(listener, connector, port)``; both closed on exit."""
    a, port = open_listener()
    try:
        b = open_session(bus_block(port))
        try:
            yield a, b, port
        finally:
            b.close()
    finally:
        a.close()


def sample_messages() -> list[Message]:
    """One valid instance of every message type (for round-trip tests and examples)."""
    from bus.messages import (
        Ack,
        ActiveSkills,
        ArmInfo,
        ArmState,
        CameraInfo,
        CameraRequest,
        CameraSnapshot,
        ControllerCommand,
        ControllerState,
        DriverInfo,
        ErrorReply,
        Event,
        FtTare,
        Gripper,
        GroundTruth,
        GuardedMove,
        Heartbeat,
        ImpedanceTarget,
        InfoRequest,
        Injection,
        InjectRequest,
        Intrinsics,
        Marking,
        Part,
        ResetDone,
        ResetRequest,
        SensorInfo,
        SimClock,
        SkillInfo,
        Stop,
        TeachCommand,
        WrenchBatch,
    )

    down = (0.0, 1.0, 0.0, 0.0)  # TCP z pointing down: 180 degrees about world x
    pose = (0.4, 0.1, 0.2, *down)
    injection = Injection(
        seed=7,
        hole_offset_m=(0.004, 0.0),
        grasp_offset_m=(0.0, 0.001, -0.002),
        grasp_angle_offset_rad=(0.0, 0.05, 0.0),
        bad_part=False,
        friction=0.4,
        clearance_m=0.0005,
        sensor_bias={"left_wrist": (0.1, 0.0, -0.2, 0.0, 0.01, 0.0)},
    )
    masks = np.zeros((6, 8), dtype=np.uint16)
    masks[2:4, 3:5] = 1
    masks[4:, :2] = 2
    rgb = np.arange(6 * 8 * 3, dtype=np.uint8).reshape(6, 8, 3)
    return [
        ImpedanceTarget(
            id=1,
            pose=pose,
            stiffness=(2000.0, 2000.0, 800.0, 150.0, 150.0, 150.0),
            damping=(90.0, 90.0, 55.0, 8.0, 8.0, 8.0),
            ramp_s=0.5,
            primitive="free_air",
        ),
        GuardedMove(
            id=2,
            twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0),
            guard="max",
            f_limit=10.0,
            timeout_s=5.0,
            max_distance_m=0.05,
            primitive="insertion",
        ),
        GuardedMove(id=3, twist=(0.0,) * 6, guard="min", f_limit=0.5, sensor="fixture"),
        Stop(id=4),
        Gripper(id=5, action="close", force_n=40.0),
        FtTare(id=6),
        CameraRequest(id=7, depth=True),
        InfoRequest(id=8),
        InjectRequest(id=9, seed=7, hole_offset_m=(0.004, 0.0)),
        ResetRequest(id=10, seed=None),
        ControllerCommand(id=11, command="swap", transition="t_contact", classifier="dnn"),
        ControllerCommand(id=12, command="pause", reason="operator"),
        TeachCommand(id=13, op="move", velocity=(0.01, 0.0, -0.005, 0.0, 0.0, 0.1), hold_s=0.25),
        Ack(id=1, t=1.25, detail={"note": "ok"}),
        ErrorReply(code="rejected", reason="stiffness[0]: above this arm's 3000 N/m", id=1),
        Heartbeat(seq=3, t_ack=0.03, wall=1.7e9),
        SimClock(t=0.03, step=30, dt=0.001, lookahead_s=0.02, realtime=False, lockstep=True),
        ArmState(
            t=0.03,
            seq=8,
            cmd_id=2,
            status="guarded",
            gripper="holding",
            pose=pose,
            twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0),
            target=pose,
            gripper_width=0.021,
            q=(0.0, -0.78, 0.0, -2.35, 0.0, 1.57, 0.78),
            dq=(0.0,) * 7,
            tau=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7),
        ),
        WrenchBatch(
            seq=3,
            t=np.arange(10) * 0.001 + 0.02,
            wrench=np.tile([0.5, -0.2, -10.0, 0.01, 0.02, 0.0], (10, 1)),
        ),
        CameraSnapshot(
            t=0.5,
            intrinsics=Intrinsics(width=8, height=6, fx=10.0, fy=10.0, cx=4.0, cy=3.0),
            pose=(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0),
            parts=(Part(id=1, name="peg"), Part(id=2, name="plate")),
            rgb=rgb,
            masks=masks,
            depth=np.full((6, 8), 0.75, dtype=np.float32),
        ),
        DriverInfo(
            driver="sim",
            kind="sim",
            protocol=1,
            watchdog_s=0.1,
            arms=(
                ArmInfo(
                    name="left",
                    joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
                    wrist_sensor="left_wrist",
                    tcp_in_flange=(0.0, 0.0, 0.1034, 0.0, 0.0, -0.3826834, 0.9238795),
                    stiffness_max=(3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0),
                    damping_max=(300.0, 300.0, 300.0, 30.0, 30.0, 30.0),
                    speed_max_mps=0.25,
                    angular_speed_max=1.0,
                    gripper_width_max_m=0.08,
                    state_rate_hz=250.0,
                ),
            ),
            sensors=(
                SensorInfo(
                    name="left_wrist",
                    attached_to="left",
                    frame="tcp",
                    origin=(0.0, 0.0, -0.1034),
                    rate_hz=1000.0,
                    batch=10,
                ),
                SensorInfo(
                    name="fixture",
                    attached_to="fixture",
                    frame="world",
                    origin=(0.0, 0.0, 0.0),
                    rate_hz=1000.0,
                    batch=10,
                ),
            ),
            cameras=(CameraInfo(name="top", width=640, height=480),),
            messages={"arm.impedance": 1, "arm.state": 1},
        ),
        injection,
        ResetDone(id=10, t=0.0, cycle=2, injection=injection, step=41230),
        GroundTruth(
            t=0.03,
            cycle=2,
            injection=injection,
            insertion_depth_m=0.0,
            inserted=False,
            contact="chamfer",
            primitive="insertion",
            peg_pose=pose,
            hole_pose=None,
        ),
        ControllerState(t=0.03, seq=1, lifecycle="running", net="peg_in_hole", cycle=2),
        Marking(t=0.03, seq=4, places={"p_ready": ({},), "p_parts": ({"id": 1}, {"id": 2})}),
        ActiveSkills(
            t=0.03,
            seq=2,
            skills=(SkillInfo(place="p_insert", skill="insert", started_t=0.01, arm="left"),),
        ),
        Event(t=0.03, seq=9, kind="firing", name="t_insert", data={"consumed": ["p_ready"]}),
    ]
