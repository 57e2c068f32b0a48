"""Controller-side messages: lifecycle state, marking, active skills, events, commands."""

# fld() is our dataclass field specifier (it wraps dataclasses.field), not a shared default.
# ruff: noqa: RUF009

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from bus.codec import JsonMessage, register
from bus.errors import MessageError
from bus.messages.common import ID
from bus.messages.hw import NAME, Command
from bus.schema import Enum, Float, Json, List, Map, Nested, Opt, Record, Str, Vec, fld

LIFECYCLE = ("idle", "starting", "running", "paused", "teaching", "stopping", "done", "faulted")
EVENT_KINDS = ("firing", "decision", "command", "skill", "lifecycle", "swap", "error", "log")
"""``firing`` (a transition fired: name = transition), ``decision`` (a classifier decided a
guard: name = transition), ``command`` (a command sent to hardware: name = key), ``skill``
(a skill started/finished: name = skill), ``lifecycle``, ``swap`` (a classifier was swapped),
``error``, ``log``."""
CONTROLLER_COMMANDS = ("pause", "resume", "abort", "step", "swap", "estop")
MAX_TOKENS = 100_000
#: a teleoperated demonstration's steps (``cell teach``): move at a velocity, hold still, end it
#: (stored as the demonstration) or abandon it
TEACH_OPS = ("move", "hold", "done", "abort")
#: the most a teach step may ask for: the demonstration skill's own limits are lower
MAX_TEACH_SPEED = 0.25  # m/s
MAX_TEACH_TURN = 1.0  # rad/s
MAX_TEACH_HOLD_S = 1.0  # s a velocity applies unless renewed (the dead man's interval)


@register
@dataclass(frozen=True)
class ControllerState(JsonMessage):
    """Lifecycle state of the controller (latest-state key: late joiners get it at once)."""

    TYPE: ClassVar[str] = "ctl.state"
    t: float = fld(Float())
    seq: int = fld(ID)
    lifecycle: str = fld(Enum(*LIFECYCLE))
    net: str = fld(Str(256, empty=True), default="")
    cycle: int = fld(ID, default=0)
    reason: str | None = fld(Opt(Str(1000)), default=None)


@register
@dataclass(frozen=True)
class Marking(JsonMessage):
    """The marking: for every place holding tokens, its tokens (each a JSON value).

    Place ids are any non-empty string of at most 256 characters (PNML ids are not key names).
    """

    TYPE: ClassVar[str] = "ctl.marking"
    t: float = fld(Float())
    seq: int = fld(ID)
    places: dict[str, tuple[Any, ...]] = fld(Map(List(Json(), MAX_TOKENS), 100_000, key=Str(256)))


@dataclass(frozen=True)
class SkillInfo(Record):
    """One running skill: the place that started it, on which arm, since when."""

    place: str = fld(Str(256))
    skill: str = fld(Str(256))
    started_t: float = fld(Float())
    arm: str | None = fld(Opt(NAME), default=None)
    params: dict[str, Any] = fld(Json(object_only=True), default_factory=dict)


@register
@dataclass(frozen=True)
class ActiveSkills(JsonMessage):
    """The skills running now (latest-state key)."""

    TYPE: ClassVar[str] = "ctl.skills"
    t: float = fld(Float())
    seq: int = fld(ID)
    skills: tuple[SkillInfo, ...] = fld(List(Nested(SkillInfo), 1024))


@register
@dataclass(frozen=True)
class Event(JsonMessage):
    """One controller event; ``seq`` increases by one per event (gaps = lost events)."""

    TYPE: ClassVar[str] = "ctl.event"
    t: float = fld(Float())
    seq: int = fld(ID)
    kind: str = fld(Enum(*EVENT_KINDS))
    name: str = fld(Str(256, empty=True), default="")
    data: dict[str, Any] = fld(Json(object_only=True), default_factory=dict)


@register
@dataclass(frozen=True)
class ControllerCommand(Command):
    """An operator command. ``swap`` binds ``classifier`` to ``transition``'s guard; the
    other commands take no arguments (``reason`` is free text for the log)."""

    TYPE: ClassVar[str] = "ctl.command"
    id: int = fld(ID)
    command: str = fld(Enum(*CONTROLLER_COMMANDS))
    transition: str | None = fld(Opt(Str(256)), default=None)
    classifier: str | None = fld(Opt(Str(256)), default=None)
    reason: str | None = fld(Opt(Str(1000)), default=None)

    def validate(self) -> None:
        if self.command == "swap":
            for name in ("transition", "classifier"):
                if getattr(self, name) is None:
                    raise MessageError(f"{name}: required by command 'swap'")
        else:
            for name in ("transition", "classifier"):
                if getattr(self, name) is not None:
                    raise MessageError(f"{name}: only allowed with command 'swap'")


@register
@dataclass(frozen=True)
class TeachCommand(Command):
    """One step of a teleoperated demonstration (``cell teach``), sent to the controller's
    command key like a :class:`ControllerCommand` (so the same role check, rate limit and audit
    apply: only an ``engineer`` may teach on a secure cell).

    ``move``: the TCP at ``velocity`` (vx, vy, vz m/s, then wx, wy, wz rad/s, world frame) for
    ``hold_s`` unless the next step comes first (a lost connection stops the arm); ``hold``:
    still; ``done``: the demonstration is over and is stored; ``abort``: it is abandoned.
    """

    TYPE: ClassVar[str] = "ctl.teach"
    #: what the role check and the audit call it
    command: ClassVar[str] = "teach"
    id: int = fld(ID)
    op: str = fld(Enum(*TEACH_OPS))
    velocity: tuple[float, ...] = fld(Vec(6, -MAX_TEACH_TURN, MAX_TEACH_TURN), default=(0.0,) * 6)
    hold_s: float = fld(Float(0.0, MAX_TEACH_HOLD_S), default=0.25)
    reason: str | None = fld(Opt(Str(1000)), default=None)

    def validate(self) -> None:
        speed = sum(v * v for v in self.velocity[:3]) ** 0.5
        if speed > MAX_TEACH_SPEED:
            raise MessageError(f"velocity: {speed:.3g} m/s is above {MAX_TEACH_SPEED:g} m/s")
        if self.op != "move" and any(self.velocity):
            raise MessageError(f"velocity: only allowed with op 'move', not {self.op!r}")

