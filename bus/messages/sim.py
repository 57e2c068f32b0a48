"""Simulation-only messages: clock, ground truth, error injection, reset.

A real arm driver does not implement these keys.
"""

# fld() is our dataclass field specifier (it wraps dataclasses.field), not a shared default.
# ruff: noqa: RUF009

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar, Self

from bus.codec import BinaryMessage, JsonMessage, register, unpack
from bus.messages.common import ID, PRIMITIVES, raise_length
from bus.messages.hw import Command
from bus.schema import Bool, Enum, Float, Int, List, Map, Nested, Opt, Pose, Vec, fld

SEED = Int(0, 2**63 - 1)
CONTACT_STATES = ("none", "chamfer", "insertion", "full_insertion")
"""Contact states of seed 004: no contact, chamfer crossing, insertion, full insertion."""

_CLOCK = struct.Struct("<dQddBxxx")


@register
@dataclass(frozen=True)
class SimClock(BinaryMessage):
    """The simulation clock, published after each step batch.

    ``t``: sim time (s) of the latest published samples; ``step``: physics steps since start;
    ``dt``: physics step (s); ``lookahead_s``: how far the sim may run past the controller's
    last acknowledged time; ``realtime``: paced to wall time; ``lockstep``: a controller is
    connected and the sim is waiting for its acknowledgements.
    """

    TYPE: ClassVar[str] = "sim.clock"
    TYPE_ID: ClassVar[int] = 4
    t: float = fld(Float(lo=0.0))
    step: int = fld(Int(0, 2**64 - 1))
    dt: float = fld(Float(gt=0.0, hi=1.0))
    lookahead_s: float = fld(Float(lo=0.0, hi=10.0))
    realtime: bool = fld(Bool())
    lockstep: bool = fld(Bool())

    def _pack(self) -> bytes:
        flags = (1 if self.realtime else 0) | (2 if self.lockstep else 0)
        return _CLOCK.pack(self.t, self.step, self.dt, self.lookahead_s, flags)

    @classmethod
    def _unpack(cls, body: memoryview) -> Self:
        if len(body) != _CLOCK.size:
            raise_length("sim.clock", _CLOCK.size, len(body))
        t, step, dt, look, flags = unpack(_CLOCK, body, 0, "sim.clock")
        if flags & ~3:
            from bus.errors import MessageError

            raise MessageError(f"flags: unknown bits set ({flags:#x})")
        return cls(t, step, dt, look, bool(flags & 1), bool(flags & 2))


OFFSET = Vec(2, -0.05, 0.05)
GRASP_OFFSET = Vec(3, -0.05, 0.05)
GRASP_ANGLE = Vec(3, -0.5, 0.5)
BIAS = Vec(6, -1000.0, 1000.0)


@register
@dataclass(frozen=True)
class Injection(JsonMessage):
    """The errors the sim injects into a cycle (all drawn from ``seed`` unless given).

    ``hole_offset_m``: hole position error [x, y] in the world frame. ``grasp_offset_m``: peg
    position in the gripper vs nominal, [x, y, z] in the TCP frame. ``grasp_angle_offset_rad``:
    peg orientation error as a rotation vector in the TCP frame. ``bad_part``: the peg does not
    fit (e.g. oversized). ``friction``: peg/hole friction coefficient. ``clearance_m``: hole
    diameter minus peg diameter. ``sensor_bias``: per sensor, a wrench added after tare (drift).
    ``profile``: the randomisation profile's other draws (``KEY`` or ``SENSOR.KEY`` -> values).
    """

    TYPE: ClassVar[str] = "sim.injection"
    VERSION: ClassVar[int] = 2
    seed: int = fld(SEED)
    hole_offset_m: tuple[float, ...] = fld(OFFSET)
    grasp_offset_m: tuple[float, ...] = fld(GRASP_OFFSET)
    grasp_angle_offset_rad: tuple[float, ...] = fld(GRASP_ANGLE)
    bad_part: bool = fld(Bool())
    friction: float = fld(Float(0.0, 5.0))
    clearance_m: float = fld(Float(0.0, 0.01))
    sensor_bias: dict[str, tuple[float, ...]] = fld(Map(BIAS, 64), default_factory=dict)
    # schema 2: the randomisation profile's other draws (sim/profile.py); {} for a nominal cell
    profile: dict[str, tuple[float, ...]] = fld(Map(List(Float(-1e6, 1e6), 6), 128), default_factory=dict)


@register
@dataclass(frozen=True)
class InjectRequest(Command):
    """Set the injection used by the next reset: drawn from ``seed`` (None: the sim's next
    seed), each given field overriding the drawn value. Reply: the resolved :class:`Injection`."""

    TYPE: ClassVar[str] = "sim.inject"
    REPLY = Injection
    id: int = fld(ID)
    seed: int | None = fld(Opt(SEED), default=None)
    hole_offset_m: tuple[float, ...] | None = fld(Opt(OFFSET), default=None)
    grasp_offset_m: tuple[float, ...] | None = fld(Opt(GRASP_OFFSET), default=None)
    grasp_angle_offset_rad: tuple[float, ...] | None = fld(Opt(GRASP_ANGLE), default=None)
    bad_part: bool | None = fld(Opt(Bool()), default=None)
    friction: float | None = fld(Opt(Float(0.0, 5.0)), default=None)
    clearance_m: float | None = fld(Opt(Float(0.0, 0.01)), default=None)
    sensor_bias: dict[str, tuple[float, ...]] | None = fld(Opt(Map(BIAS, 64)), default=None)


@register
@dataclass(frozen=True)
class ResetDone(JsonMessage):
    """Reply to a reset: the sim time after reset, the cycle number and the injection applied.

    ``step``: the :attr:`SimClock.step` the new epoch began after (the clock's step count never
    goes back; a tick at or before it is of an earlier epoch, however small its time); None
    from a driver that does not say, and the controller then tells epochs apart by time.
    """

    TYPE: ClassVar[str] = "sim.reset_done"
    id: int = fld(ID)
    t: float = fld(Float(lo=0.0))
    cycle: int = fld(Int(0, 2**32 - 1))
    injection: Injection = fld(Nested(Injection))
    step: int | None = fld(Opt(Int(0, 2**64 - 1)), default=None)


@register
@dataclass(frozen=True)
class ResetRequest(Command):
    """Reset the world for a new cycle: arms home, parts in their start poses, sensors tared.

    Uses the injection set by the last :class:`InjectRequest` if any (consumed), else one drawn
    from ``seed`` (None: the sim's next seed). Reply: :class:`ResetDone`.
    """

    TYPE: ClassVar[str] = "sim.reset"
    REPLY = ResetDone
    id: int = fld(ID)
    seed: int | None = fld(Opt(SEED), default=None)


@register
@dataclass(frozen=True)
class GroundTruth(JsonMessage):
    """What really happens in the sim (published with the clock, default 100 Hz).

    ``insertion_depth_m``: peg tip below the hole rim (0 when above). ``contact``: contact
    state; ``primitive``: the task primitive of the last motion command that carried one.
    """

    TYPE: ClassVar[str] = "sim.truth"
    t: float = fld(Float(lo=0.0))
    cycle: int = fld(Int(0, 2**32 - 1))
    injection: Injection = fld(Nested(Injection))
    insertion_depth_m: float = fld(Float(lo=0.0, hi=1.0))
    inserted: bool = fld(Bool())
    contact: str = fld(Enum(*CONTACT_STATES))
    primitive: str = fld(Enum(*PRIMITIVES))
    peg_pose: tuple[float, ...] | None = fld(Opt(Pose()), default=None)
    hole_pose: tuple[float, ...] | None = fld(Opt(Pose()), default=None)
