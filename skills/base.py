"""The skill lifecycle.

A skill is one motion primitive a place runs while it holds a token. Like a py_trees
behaviour it has a small, explicit lifecycle, driven by the controller:

``start(ctx)``
    the token arrived: send the first command.
``update(ctx)``
    called on every arm state and sensor batch; returns an :class:`Outcome` when the skill is
    over, ``None`` while it runs.
``pause(ctx)`` / ``resume(ctx)``
    the operator paused the cell: stop the arm but keep the progress, then continue from the
    current state (not from scratch).
``cancel(ctx)``
    the token left (abort, timeout, another transition took it): stop what was commanded.

A skill reaches the arm only through the bus, via :class:`skills.arm.ArmLink`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar, Protocol

from pydantic import BaseModel, ConfigDict, ValidationError

from skills.arm import ArmLink
from skills.readings import Readings

DONE = "skill.done"
FAILED = "skill.failed"


class SkillError(ValueError):
    """A skill that does not exist, or parameters it refuses; ``key`` names the parameter."""

    def __init__(self, message: str, key: tuple[str | int, ...] = (), kind: str = "") -> None:
        super().__init__(message)
        self.key = key
        self.kind = kind  #: pydantic's error type (``missing``, ``extra_forbidden``, ...)

    @property
    def incomplete(self) -> bool:
        """Only a required value is missing (a net may still supply it)."""
        return self.kind == "missing" or (self.kind == "value_error" and not self.key)


class SkillParams(BaseModel):
    """Base of every skill's parameters: unknown keys are errors, values are checked."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class Outcome:
    """How a skill ended: ``skill.done`` or ``skill.failed``, with its result data."""

    event: str
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def done(cls, **data: Any) -> Outcome:
        return cls(DONE, data)

    @classmethod
    def failed(cls, reason: str, **data: Any) -> Outcome:
        return cls(FAILED, {"reason": reason, **data})


class SkillContext(Protocol):
    """What the controller gives a skill: the clock, its arm, the sensor readings."""

    @property
    def now(self) -> float: ...

    @property
    def readings(self) -> Readings: ...

    def arm(self, name: str) -> ArmLink: ...


class Phase(StrEnum):
    """Where a skill is in its lifecycle."""

    NEW = "new"
    RUNNING = "running"
    PAUSED = "paused"
    OVER = "over"


class Skill(ABC):
    """A motion primitive. Subclasses set ``kind`` and ``Params`` and implement the hooks.

    ``name`` is the skill instance's name in the cell file; ``arm`` the arm it commands;
    ``params`` its parameters, as a ``Params`` or as a mapping checked by :meth:`check_params`.
    """

    kind: ClassVar[str]
    Params: ClassVar[type[SkillParams]]

    def __init__(self, name: str, arm: str, params: SkillParams | Mapping[str, Any]) -> None:
        self.name = name
        self.arm_name = arm
        self.params = params if isinstance(params, self.Params) else self.check_params(params)
        self.phase = Phase.NEW
        self.started_at: float | None = None
        self.outcome: Outcome | None = None

    @classmethod
    def check_params(cls, params: SkillParams | Mapping[str, Any]) -> SkillParams:
        """``params`` validated as this skill's ``Params``; :class:`SkillError` names the key."""
        raw = params.model_dump() if isinstance(params, SkillParams) else dict(params)
        try:
            return cls.Params.model_validate(raw)
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = tuple(err.get("loc", ()))
            where = ".".join(str(p) for p in loc) or "params"
            raise SkillError(f"{cls.kind}: {where}: {err['msg']}", loc, err.get("type", "")) from None

    # -- the controller calls these -----------------------------------------------------------

    def start(self, ctx: SkillContext) -> None:
        """Begin: the place's token arrived."""
        self.phase = Phase.RUNNING
        self.started_at = ctx.now
        self.on_start(ctx)

    def update(self, ctx: SkillContext) -> Outcome | None:
        """Advance on new data; return the outcome once, when the skill ends."""
        if self.phase is not Phase.RUNNING:
            return None
        link = ctx.arm(self.arm_name)
        refused = link.take_refusal()
        outcome = (
            Outcome.failed(f"{self.arm_name}: command refused: {refused}")
            if refused is not None
            else self.on_update(ctx)
        )
        if outcome is not None:
            self.phase = Phase.OVER
            self.outcome = outcome
        return outcome

    def pause(self, ctx: SkillContext) -> None:
        """Stop the arm, keep the progress."""
        if self.phase is Phase.RUNNING:
            self.on_pause(ctx)
            ctx.arm(self.arm_name).stop()
            self.phase = Phase.PAUSED

    def resume(self, ctx: SkillContext) -> None:
        """Continue from the current state."""
        if self.phase is Phase.PAUSED:
            self.phase = Phase.RUNNING
            self.on_resume(ctx)

    def cancel(self, ctx: SkillContext) -> None:
        """Stop what this skill commanded; it will not report an outcome."""
        if self.phase in (Phase.RUNNING, Phase.PAUSED):
            self.phase = Phase.OVER
            self.on_cancel(ctx)

    # -- subclasses implement these ---------------------------------------------------------

    @abstractmethod
    def on_start(self, ctx: SkillContext) -> None:
        """Send the first command."""

    @abstractmethod
    def on_update(self, ctx: SkillContext) -> Outcome | None:
        """Check progress; return the outcome when over."""

    def on_pause(self, ctx: SkillContext) -> None:
        """Record progress before the arm is stopped (default: nothing to record)."""
        return

    def on_resume(self, ctx: SkillContext) -> None:
        """Re-issue the motion from where it stopped (default: start again)."""
        self.on_start(ctx)

    def on_cancel(self, ctx: SkillContext) -> None:
        """Stop the arm (default)."""
        ctx.arm(self.arm_name).stop()

    def describe(self) -> dict[str, Any]:
        """The skill as published in ``ctl.skills``."""
        return {"skill": self.kind, "name": self.name, "arm": self.arm_name,
                "params": self.params.model_dump(mode="json")}
