"""Hardware messages: arm commands and state, F/T wrench batches, camera snapshots, driver info.

Units are SI (m, rad, s, N, Nm); poses are ``[x, y, z, qx, qy, qz, qw]`` in the world frame;
twists ``[vx, vy, vz, wx, wy, wz]`` in the world frame; wrenches ``[fx, fy, fz, tx, ty, tz]``
in the sensor frame (see ``docs/protocol.md``).
"""

# fld() is our dataclass field specifier (it wraps dataclasses.field), not a shared default.
# ruff: noqa: RUF009

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import numpy as np

from bus.codec import (
    BinaryMessage,
    JsonMessage,
    Message,
    dump_json,
    parse_json,
    register,
    unpack,
)
from bus.errors import MessageError
from bus.messages.common import ID, PRIMITIVES, raise_length
from bus.schema import (
    Array,
    Bool,
    Enum,
    Float,
    Int,
    List,
    Map,
    Nested,
    Opt,
    Pose,
    Record,
    Spec,
    Str,
    Vec,
    fld,
)

STIFFNESS_MAX = 1e5  # N/m and Nm/rad: a sanity bound; drivers publish their own limits
DAMPING_MAX = 1e4  # Ns/m and Nms/rad
LINEAR_SPEED_MAX = 1.0  # m/s: protocol bound on a guarded move
ANGULAR_SPEED_MAX = 3.0  # rad/s
NAME = Str(64, name=True)


def _vel_check(twist: tuple[float, ...], path: str) -> None:
    lin = math.sqrt(sum(v * v for v in twist[:3]))
    ang = math.sqrt(sum(v * v for v in twist[3:]))
    if lin > LINEAR_SPEED_MAX:
        raise MessageError(f"{path}: linear speed {lin:.3g} m/s above {LINEAR_SPEED_MAX} m/s")
    if ang > ANGULAR_SPEED_MAX:
        raise MessageError(f"{path}: angular speed {ang:.3g} rad/s above {ANGULAR_SPEED_MAX} rad/s")


class Command(JsonMessage):
    """A request served by a :class:`bus.rpc.CommandServer`; ``REPLY`` is its success reply."""

    REPLY: ClassVar[type[Message] | None] = None  # None: a plain Ack


# --- arm commands ---------------------------------------------------------------------------------


@register
@dataclass(frozen=True)
class ImpedanceTarget(Command):
    """Cartesian impedance control: move the TCP target to ``pose``, ramped over ``ramp_s``.

    ``stiffness``: [kx, ky, kz] N/m then [krx, kry, krz] Nm/rad, along and about the world
    axes; ``damping``: N s/m and N m s/rad. ``ramp_s``: the driver
    interpolates the target from its current target (linear position, slerp orientation).
    """

    TYPE: ClassVar[str] = "arm.impedance"
    id: int = fld(ID)
    pose: tuple[float, ...] = fld(Pose())
    stiffness: tuple[float, ...] = fld(Vec(6, 0.0, STIFFNESS_MAX))
    damping: tuple[float, ...] = fld(Vec(6, 0.0, DAMPING_MAX))
    ramp_s: float = fld(Float(0.0, 60.0), default=0.0)
    primitive: str | None = fld(Opt(Enum(*PRIMITIVES)), default=None)


@register
@dataclass(frozen=True)
class GuardedMove(Command):
    """A guarded Cartesian velocity move (seed 002, eq. 4-6).

    Move the TCP with ``twist`` (world frame, m/s and rad/s) until the force condition holds on
    ``sensor`` (default: the arm's wrist sensor), with ``f = |(fx, fy, fz)|``:
    ``guard="max"`` (move_max) stops when ``f >= f_limit``; ``guard="min"`` (move_min) stops
    when ``f <= f_limit``. Also stops after ``timeout_s`` or ``max_distance_m`` (status
    ``guard_expired``). After stopping the arm holds the reached pose.
    """

    TYPE: ClassVar[str] = "arm.guarded_move"
    id: int = fld(ID)
    twist: tuple[float, ...] = fld(Vec(6))
    guard: str = fld(Enum("max", "min"))
    f_limit: float = fld(Float(0.0, 1e4))
    timeout_s: float = fld(Float(gt=0.0, hi=600.0), default=10.0)
    max_distance_m: float | None = fld(Opt(Float(gt=0.0, hi=10.0)), default=None)
    sensor: str | None = fld(Opt(NAME), default=None)
    stiffness: tuple[float, ...] | None = fld(Opt(Vec(6, 0.0, STIFFNESS_MAX)), default=None)
    damping: tuple[float, ...] | None = fld(Opt(Vec(6, 0.0, DAMPING_MAX)), default=None)
    primitive: str | None = fld(Opt(Enum(*PRIMITIVES)), default=None)

    def validate(self) -> None:
        _vel_check(self.twist, "twist")
        if self.guard == "max" and self.f_limit <= 0.0:
            raise MessageError("f_limit: must be > 0 for guard 'max'")


@register
@dataclass(frozen=True)
class Stop(Command):
    """Stop any motion now and hold the current pose (impedance with the current gains)."""

    TYPE: ClassVar[str] = "arm.stop"
    id: int = fld(ID)


@register
@dataclass(frozen=True)
class Gripper(Command):
    """Open (to ``width_m``, default fully) or close (with ``force_n``) the gripper."""

    TYPE: ClassVar[str] = "arm.gripper"
    id: int = fld(ID)
    action: str = fld(Enum("open", "close"))
    width_m: float | None = fld(Opt(Float(0.0, 0.5)), default=None)
    force_n: float | None = fld(Opt(Float(gt=0.0, hi=1000.0)), default=None)
    speed_mps: float | None = fld(Opt(Float(gt=0.0, hi=1.0)), default=None)


ARM_COMMANDS: tuple[type[Command], ...] = (ImpedanceTarget, GuardedMove, Stop, Gripper)
"""Everything an arm's command queryable accepts."""


@register
@dataclass(frozen=True)
class FtTare(Command):
    """Re-zero an F/T sensor: average ``duration_s`` of readings and subtract from now on."""

    TYPE: ClassVar[str] = "ft.tare"
    id: int = fld(ID)
    duration_s: float = fld(Float(0.0, 5.0), default=0.05)


# --- arm state (binary) ----------------------------------------------------------------------------

MOTION_STATUS = (
    "holding",
    "ramping",
    "guarded",
    "guard_hit",
    "guard_expired",
    "stopped",
    "watchdog",
    "fault",
)
"""Arm motion status, u8 code = index: ``holding`` (impedance target reached or held),
``ramping`` (an impedance ramp in progress), ``guarded`` (a guarded move in progress),
``guard_hit`` (the guarded move met its force condition, holding), ``guard_expired`` (it hit its
timeout or distance first, holding), ``stopped`` (after a stop command, holding),
``watchdog`` (no command/heartbeat for 100 ms, holding), ``fault`` (driver fault; commands are
refused with ``faulted``)."""

GRIPPER_STATUS = ("open", "moving", "holding", "closed", "fault")
"""Gripper status, u8 code = index: ``holding`` = closed on an object, ``closed`` = closed empty."""

_ARM_HEAD = struct.Struct("<dIIBBBB")
_ARM_FIXED = struct.Struct("<21d")
MAX_JOINTS = 32


@register
@dataclass(frozen=True)
class ArmState(BinaryMessage):
    """State of one arm, published by the driver at its state rate (sim default 100 Hz).

    ``t``: driver clock (s; sim time in the sim). ``cmd_id``: id of the command that set the
    current motion (0 before any). ``pose``/``target``: measured TCP pose and the current
    (ramped) impedance target, world frame. ``twist``: measured TCP twist, world frame.
    ``q``, ``dq``, ``tau``: joint positions (rad), velocities (rad/s), torques (Nm), in the
    driver's joint order (see :class:`DriverInfo`).
    """

    TYPE: ClassVar[str] = "arm.state"
    TYPE_ID: ClassVar[int] = 2
    t: float = fld(Float())
    seq: int = fld(ID)
    cmd_id: int = fld(ID)
    status: str = fld(Enum(*MOTION_STATUS))
    gripper: str = fld(Enum(*GRIPPER_STATUS))
    pose: tuple[float, ...] = fld(Pose())
    twist: tuple[float, ...] = fld(Vec(6))
    target: tuple[float, ...] = fld(Pose())
    gripper_width: float = fld(Float(0.0, 1.0))
    q: tuple[float, ...] = fld(List(Float(), MAX_JOINTS))
    dq: tuple[float, ...] = fld(List(Float(), MAX_JOINTS))
    tau: tuple[float, ...] = fld(List(Float(), MAX_JOINTS))

    def validate(self) -> None:
        if not len(self.q) == len(self.dq) == len(self.tau):
            raise MessageError(
                f"q: q, dq, tau must have equal lengths, got {len(self.q)}, "
                f"{len(self.dq)}, {len(self.tau)}"
            )

    def _pack(self) -> bytes:
        n = len(self.q)
        head = _ARM_HEAD.pack(
            self.t,
            self.seq,
            self.cmd_id,
            MOTION_STATUS.index(self.status),
            GRIPPER_STATUS.index(self.gripper),
            n,
            0,
        )
        fixed = _ARM_FIXED.pack(*self.pose, *self.twist, *self.target, self.gripper_width)
        return head + fixed + struct.pack(f"<{3 * n}d", *self.q, *self.dq, *self.tau)

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        t, seq, cmd_id, status, gripper, n, _ = unpack(_ARM_HEAD, body, 0, "arm.state")
        if status >= len(MOTION_STATUS):
            raise MessageError(f"status: unknown motion status code {status}")
        if gripper >= len(GRIPPER_STATUS):
            raise MessageError(f"gripper: unknown gripper status code {gripper}")
        if n > MAX_JOINTS:
            raise MessageError(f"q: {n} joints, more than {MAX_JOINTS}")
        want = _ARM_HEAD.size + _ARM_FIXED.size + 24 * n
        if len(body) != want:
            raise_length(f"arm.state ({n} joints)", want, len(body))
        f = _ARM_FIXED.unpack_from(body, _ARM_HEAD.size)
        joints = struct.unpack_from(f"<{3 * n}d", body, _ARM_HEAD.size + _ARM_FIXED.size)
        return cls(
            t=t,
            seq=seq,
            cmd_id=cmd_id,
            status=MOTION_STATUS[status],
            gripper=GRIPPER_STATUS[gripper],
            pose=f[0:7],
            twist=f[7:13],
            target=f[13:20],
            gripper_width=f[20],
            q=joints[0:n],
            dq=joints[n : 2 * n],
            tau=joints[2 * n :],
        )


# --- F/T wrench batches (binary) -------------------------------------------------------------------

_WRENCH_HEAD = struct.Struct("<IHH")
MAX_BATCH = 4096


@register
@dataclass(frozen=True, eq=False)
class WrenchBatch(BinaryMessage):
    """``n`` consecutive samples of one F/T sensor (1 kHz), oldest first.

    ``t``: shape (n,), sample times on the driver clock (s), non-decreasing.
    ``wrench``: shape (n, 6), ``[fx, fy, fz, tx, ty, tz]`` (N, Nm): the wrench the environment
    exerts on the body the sensor carries (tool or plate), about the sensor origin, in the
    sensor frame, tared. ``seq``: batch counter (gaps mean lost batches).
    """

    TYPE: ClassVar[str] = "ft.wrench"
    TYPE_ID: ClassVar[int] = 1
    seq: int = fld(ID)
    t: np.ndarray = fld(Array((None,), MAX_BATCH))
    wrench: np.ndarray = fld(Array((None, 6), MAX_BATCH))

    def validate(self) -> None:
        n = len(self.t)
        if n == 0:
            raise MessageError("t: a batch needs at least one sample")
        if self.wrench.shape[0] != n:
            raise MessageError(f"wrench: {self.wrench.shape[0]} rows for {n} timestamps")
        if n > 1 and bool((self.t[1:] < self.t[:-1]).any()):
            raise MessageError("t: sample times must be non-decreasing")

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, WrenchBatch)
            and self.seq == other.seq
            and np.array_equal(self.t, other.t)
            and np.array_equal(self.wrench, other.wrench)
        )

    __hash__ = None  # type: ignore[assignment]

    def _pack(self) -> bytes:
        return (
            _WRENCH_HEAD.pack(self.seq, len(self.t), 0) + self.t.tobytes() + self.wrench.tobytes()
        )

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        seq, n, _ = unpack(_WRENCH_HEAD, body, 0, "ft.wrench")
        want = _WRENCH_HEAD.size + 56 * n
        if len(body) != want:
            raise_length(f"ft.wrench ({n} samples)", want, len(body))
        off = _WRENCH_HEAD.size
        t = np.frombuffer(body, dtype="<f8", count=n, offset=off)
        w = np.frombuffer(body, dtype="<f8", count=6 * n, offset=off + 8 * n).reshape(n, 6)
        return cls(seq=seq, t=t, wrench=w)

    @property
    def force_norm(self) -> np.ndarray:
        """``|(fx, fy, fz)|`` per sample (seed 002, eq. 6)."""
        return np.linalg.norm(self.wrench[:, :3], axis=1)


# --- camera ----------------------------------------------------------------------------------------


@register
@dataclass(frozen=True)
class CameraRequest(Command):
    """Ask a camera for one snapshot; ``depth`` also returns a depth image."""

    TYPE: ClassVar[str] = "camera.request"
    id: int = fld(ID)
    depth: bool = fld(Bool(), default=False)


@dataclass(frozen=True)
class Intrinsics(Record):
    """Pinhole intrinsics in pixels (OpenCV convention), and distortion coefficients."""

    width: int = fld(Int(1, 16384))
    height: int = fld(Int(1, 16384))
    fx: float = fld(Float(gt=0.0))
    fy: float = fld(Float(gt=0.0))
    cx: float = fld(Float())
    cy: float = fld(Float())
    distortion: tuple[float, ...] = fld(List(Float(), 14), default=())


@dataclass(frozen=True)
class Part(Record):
    """One segmented instance: ``id`` is its pixel value in the mask image."""

    id: int = fld(Int(1, 65535))
    name: str = fld(NAME)


class _Image(Spec):
    """A numpy image of a fixed dtype and channel count."""

    def __init__(self, dtype: str, channels: int | None) -> None:
        self.dtype, self.channels = np.dtype(dtype), channels

    def check(self, value: Any, path: str) -> np.ndarray:
        if not isinstance(value, np.ndarray):
            raise MessageError(f"{path}: must be a numpy array, got {type(value).__name__}")
        if value.dtype != self.dtype:
            raise MessageError(f"{path}: dtype must be {self.dtype}, got {value.dtype}")
        ndim = 2 if self.channels is None else 3
        if value.ndim != ndim or (self.channels is not None and value.shape[2] != self.channels):
            want = "(h, w)" if self.channels is None else f"(h, w, {self.channels})"
            raise MessageError(f"{path}: shape must be {want}, got {value.shape}")
        arr = np.ascontiguousarray(value)
        arr.setflags(write=False)
        return arr


_SNAP_HEAD = struct.Struct("<I")
_BLOCKS = (("rgb", "|u1", 3), ("masks", "<u2", None), ("depth", "<f4", None))


@register
@dataclass(frozen=True, eq=False)
class CameraSnapshot(BinaryMessage):
    """An RGB image, its instance segmentation, optional depth, and the intrinsics.

    ``rgb``: uint8 (h, w, 3). ``masks``: uint16 (h, w), each pixel the ``id`` of a
    :class:`Part` or 0 for background. ``depth``: float32 (h, w) metres along the optical
    axis, or None. ``pose``: the camera optical frame in the world (z forward, x right, y down).
    Wire: header, u32 length of a JSON header, the JSON header, then the raw arrays in order.
    """

    TYPE: ClassVar[str] = "camera.snapshot"
    TYPE_ID: ClassVar[int] = 10
    t: float = fld(Float())
    intrinsics: Intrinsics = fld(Nested(Intrinsics))
    pose: tuple[float, ...] = fld(Pose())
    parts: tuple[Part, ...] = fld(List(Nested(Part), 65535))
    rgb: np.ndarray = fld(_Image("|u1", 3))
    masks: np.ndarray = fld(_Image("<u2", None))
    depth: np.ndarray | None = fld(Opt(_Image("<f4", None)), default=None)

    def validate(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        for name in ("rgb", "masks", "depth"):
            img = getattr(self, name)
            if img is not None and img.shape[:2] != (h, w):
                raise MessageError(f"{name}: shape {img.shape[:2]} is not (height, width) {(h, w)}")
        ids = [p.id for p in self.parts]
        if len(set(ids)) != len(ids):
            raise MessageError("parts: duplicate part id")
        present = np.flatnonzero(np.bincount(self.masks.ravel(), minlength=1))  # O(h w)
        unknown = sorted(set(present.tolist()) - {0, *ids})
        if unknown:
            raise MessageError(f"masks: pixel value {unknown[0]} is not a listed part id")
        if self.depth is not None and not (
            np.isfinite(self.depth).all() and (self.depth >= 0).all()
        ):
            raise MessageError("depth: must be finite and >= 0")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CameraSnapshot):
            return False
        same_depth = (self.depth is None and other.depth is None) or (
            self.depth is not None
            and other.depth is not None
            and np.array_equal(self.depth, other.depth)
        )
        return (
            self.t == other.t
            and self.intrinsics == other.intrinsics
            and self.pose == other.pose
            and self.parts == other.parts
            and np.array_equal(self.rgb, other.rgb)
            and np.array_equal(self.masks, other.masks)
            and same_depth
        )

    __hash__ = None  # type: ignore[assignment]

    def part_mask(self, name: str) -> np.ndarray:
        """Boolean mask of the part called ``name`` (all False if it is not visible)."""
        ids = [p.id for p in self.parts if p.name == name]
        return np.isin(self.masks, ids)

    def _pack(self) -> bytes:
        header = {
            "t": self.t,
            "intrinsics": self.intrinsics.to_dict(),
            "pose": list(self.pose),
            "parts": [p.to_dict() for p in self.parts],
            "depth": self.depth is not None,
        }
        head = dump_json(header)
        blocks = [self.rgb.tobytes(), self.masks.astype("<u2").tobytes()]
        if self.depth is not None:
            blocks.append(self.depth.astype("<f4").tobytes())
        return _SNAP_HEAD.pack(len(head)) + head + b"".join(blocks)

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        (n,) = unpack(_SNAP_HEAD, body, 0, "camera.snapshot")
        off = _SNAP_HEAD.size
        if len(body) < off + n:
            raise MessageError("payload: camera.snapshot JSON header truncated")
        header = parse_json(bytes(body[off : off + n]))
        off += n
        known = {"t", "intrinsics", "pose", "parts", "depth"}
        extra = sorted(set(header) - known)
        if extra:
            raise MessageError(f"{extra[0]}: unknown field")
        for k in sorted(known):
            if k not in header:
                raise MessageError(f"{k}: missing required field")
        intr = Nested(Intrinsics).check(header["intrinsics"], "intrinsics")
        has_depth = Bool().check(header["depth"], "depth")
        h, w = intr.height, intr.width
        arrays: dict[str, np.ndarray | None] = {"depth": None}
        for name, dtype, ch in _BLOCKS:
            if name == "depth" and not has_depth:
                continue
            shape = (h, w) if ch is None else (h, w, ch)
            size = int(np.prod(shape)) * np.dtype(dtype).itemsize
            if len(body) < off + size:
                raise MessageError(f"{name}: truncated ({len(body) - off} of {size} bytes)")
            arrays[name] = np.frombuffer(
                body, dtype=dtype, count=int(np.prod(shape)), offset=off
            ).reshape(shape)
            off += size
        if off != len(body):
            raise MessageError(f"payload: {len(body) - off} bytes after the last image")
        return cls(
            t=header["t"],
            intrinsics=intr,
            pose=header["pose"],
            parts=header["parts"],
            rgb=arrays["rgb"],
            masks=arrays["masks"],
            depth=arrays["depth"],
        )


CameraRequest.REPLY = CameraSnapshot


# --- driver description ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmInfo(Record):
    """One arm: joint names (the order of ``ArmState.q``), its wrist sensor, its limits."""

    name: str = fld(NAME)
    joints: tuple[str, ...] = fld(List(Str(64), MAX_JOINTS))
    wrist_sensor: str | None = fld(Opt(NAME))
    tcp_in_flange: tuple[float, ...] = fld(Pose())
    stiffness_max: tuple[float, ...] = fld(Vec(6, 0.0, STIFFNESS_MAX))
    damping_max: tuple[float, ...] = fld(Vec(6, 0.0, DAMPING_MAX))
    speed_max_mps: float = fld(Float(gt=0.0, hi=LINEAR_SPEED_MAX))
    angular_speed_max: float = fld(Float(gt=0.0, hi=ANGULAR_SPEED_MAX))
    gripper_width_max_m: float = fld(Float(0.0, 0.5))
    state_rate_hz: float = fld(Float(gt=0.0, hi=10000.0))


@dataclass(frozen=True)
class SensorInfo(Record):
    """One F/T sensor: what carries it and its frame (``tcp``-aligned or ``world``-aligned)."""

    name: str = fld(NAME)
    attached_to: str = fld(NAME)
    frame: str = fld(Enum("tcp", "world"))
    origin: tuple[float, ...] = fld(Vec(3))
    rate_hz: float = fld(Float(gt=0.0, hi=100000.0))
    batch: int = fld(Int(1, MAX_BATCH))


@dataclass(frozen=True)
class CameraInfo(Record):
    """One camera."""

    name: str = fld(NAME)
    width: int = fld(Int(1, 16384))
    height: int = fld(Int(1, 16384))


@register
@dataclass(frozen=True)
class InfoRequest(Command):
    """Ask a driver to describe itself (reply: :class:`DriverInfo`)."""

    TYPE: ClassVar[str] = "hw.info_request"
    id: int = fld(ID)


@register
@dataclass(frozen=True)
class DriverInfo(JsonMessage):
    """What a driver serves. ``kind`` is ``sim`` or ``real``; ``origin`` of a sensor is in
    the TCP frame (``frame="tcp"``) or the world frame (``frame="world"``)."""

    TYPE: ClassVar[str] = "hw.info"
    driver: str = fld(NAME)
    kind: str = fld(Enum("sim", "real"))
    protocol: int = fld(Int(1, 255))
    watchdog_s: float = fld(Float(gt=0.0, hi=10.0))
    arms: tuple[ArmInfo, ...] = fld(List(Nested(ArmInfo), 16))
    sensors: tuple[SensorInfo, ...] = fld(List(Nested(SensorInfo), 64))
    cameras: tuple[CameraInfo, ...] = fld(List(Nested(CameraInfo), 16))
    messages: dict[str, int] = fld(Map(Int(1, 255), 256), default_factory=dict)
    """Message type -> schema version this driver speaks (e.g. ``{"arm.impedance": 1}``)."""


InfoRequest.REPLY = DriverInfo
