"""Free-space motion: ``move_to``, ``retract``, ``orient`` and ``gripper``."""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from skills import geometry
from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.params import DAMPING, STIFFNESS, FrameParams, Gains, Primitive
from skills.registry import SKILLS


class _PoseMotion(Skill):
    """Ramps the impedance target to a goal pose, then waits until the arm is there."""

    @abstractmethod
    def goal(self, ctx: SkillContext) -> np.ndarray:
        """The pose to reach, computed when the skill starts."""

    def on_start(self, ctx: SkillContext) -> None:
        self._goal = self.goal(ctx)
        self._deadline_left = float(self.params.timeout_s)
        self._resumed_at = ctx.now
        self._issue(ctx)

    def _issue(self, ctx: SkillContext) -> None:
        link = ctx.arm(self.arm_name)
        p = self.params
        dist = float(np.linalg.norm(self._goal[:3] - link.pose[:3]))
        turn = _angle_between(self._goal[3:], link.pose[3:])
        ramp = max(dist / p.speed_mps, turn / p.angular_speed, 0.01)
        self._cmd = link.impedance(self._goal, p.stiffness or STIFFNESS, p.damping or DAMPING,
                                   ramp_s=min(ramp, 60.0), primitive=p.primitive)

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        link = ctx.arm(self.arm_name)
        p = self.params
        status = link.settled(self._cmd)
        err = float(np.linalg.norm(link.pose[:3] - self._goal[:3]))
        if status == "holding" and err <= p.tolerance_m:
            return Outcome.done(pose=link.pose.tolist(), error_m=err)
        if status in ("watchdog", "fault", "stopped"):
            return Outcome.failed(f"arm {status} before reaching the goal", pose=link.pose.tolist())
        if ctx.now - self._resumed_at > self._deadline_left:
            return Outcome.failed(f"goal not reached within {p.timeout_s} s (error {err * 1e3:.1f} mm)",
                                  pose=link.pose.tolist())
        return None

    def on_pause(self, ctx: SkillContext) -> None:
        self._deadline_left -= ctx.now - self._resumed_at

    def on_resume(self, ctx: SkillContext) -> None:
        self._resumed_at = ctx.now
        self._issue(ctx)  # same goal, from wherever the arm is now


def _angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    dot = abs(float(np.dot(q1, q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2) or 1.0))
    return 2.0 * math.acos(min(1.0, dot))


class MoveToParams(SkillParams):
    pose: tuple[float, float, float, float, float, float, float] | None = None
    offset: tuple[float, float, float] | None = Field(
        default=None, description="relative move of the TCP, m, world frame")
    speed_mps: float = Field(default=0.05, gt=0.0, le=1.0)
    angular_speed: float = Field(default=0.5, gt=0.0, le=3.0)
    stiffness: Gains | None = None
    damping: Gains | None = None
    tolerance_m: float = Field(default=0.002, gt=0.0)
    timeout_s: float = Field(default=10.0, gt=0.0)
    primitive: Primitive = "free_air"

    @model_validator(mode="after")
    def _one_goal(self) -> MoveToParams:
        if (self.pose is None) == (self.offset is None):
            raise ValueError("give exactly one of pose or offset")
        return self


@SKILLS.register
class MoveTo(_PoseMotion):
    """Move the TCP to a pose (or by an offset) with impedance control, ramping the target."""

    kind = "move_to"
    Params = MoveToParams

    def goal(self, ctx: SkillContext) -> np.ndarray:
        p = self.params
        if p.pose is not None:
            return np.asarray(p.pose, dtype=float)
        here = ctx.arm(self.arm_name).pose.copy()
        here[:3] += np.asarray(p.offset)
        return here


class RetractParams(FrameParams):
    distance_m: float = Field(default=0.02, gt=0.0, le=0.5)
    speed_mps: float = Field(default=0.02, gt=0.0, le=1.0)
    angular_speed: float = Field(default=0.5, gt=0.0, le=3.0)
    stiffness: Gains | None = None
    damping: Gains | None = None
    tolerance_m: float = Field(default=0.002, gt=0.0)
    timeout_s: float = Field(default=10.0, gt=0.0)
    upright: bool = Field(default=True, description="also align the tool with the approach axis")
    primitive: Literal["extraction", "free_air"] = "extraction"


@SKILLS.register
class Retract(_PoseMotion):
    """Move back against the insertion axis by a distance."""

    kind = "retract"
    Params = RetractParams

    def goal(self, ctx: SkillContext) -> np.ndarray:
        frame = self.params.frame()
        here = ctx.arm(self.arm_name).target.copy()
        here[:3] -= frame.approach * self.params.distance_m
        if self.params.upright:
            here[3:] = frame.aligned(here[3:])
        return here


class OrientParams(FrameParams):
    direction_class: int | None = Field(default=None, ge=0, description="seed 002 error class")
    toward_deg: float | None = Field(default=None, description="tilt direction, deg from +x")
    tilt_deg: float = Field(default=3.0, ge=0.0, le=30.0, description="0: align with approach")
    classes: int = Field(default=8, ge=2)
    speed_mps: float = Field(default=0.02, gt=0.0, le=1.0)
    angular_speed: float = Field(default=0.2, gt=0.0, le=3.0)
    stiffness: Gains | None = None
    damping: Gains | None = None
    tolerance_m: float = Field(default=0.004, gt=0.0)
    timeout_s: float = Field(default=5.0, gt=0.0)
    primitive: Literal["insertion", "free_air"] = "insertion"

    @model_validator(mode="after")
    def _direction(self) -> OrientParams:
        if self.tilt_deg > 0 and (self.direction_class is None) == (self.toward_deg is None):
            raise ValueError("give exactly one of direction_class or toward_deg (or tilt_deg: 0)")
        return self

    def toward(self) -> float:
        if self.direction_class is not None:
            return geometry.class_angle(self.direction_class, self.classes)
        return math.radians(self.toward_deg or 0.0)


@SKILLS.register
class Orient(_PoseMotion):
    """Tilt the tool toward a direction (seed 002, Fig. 1b), or align it with the approach
    axis again (tilt 0, Fig. 1d)."""

    kind = "orient"
    Params = OrientParams

    def goal(self, ctx: SkillContext) -> np.ndarray:
        p = self.params
        frame = p.frame()
        here = ctx.arm(self.arm_name).target.copy()
        up = frame.aligned(here[3:])
        here[3:] = frame.tilted(up, p.toward(), math.radians(p.tilt_deg)) if p.tilt_deg else up
        return here

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        link = ctx.arm(self.arm_name)
        status = link.settled(self._cmd)
        # In contact the position may not match exactly; the orientation is what counts.
        if status == "holding" and _angle_between(link.pose[3:], self._goal[3:]) < math.radians(1.0):
            tilt = self.params.frame().tilt_of(link.pose[3:])
            return Outcome.done(pose=link.pose.tolist(), tilt_deg=math.degrees(tilt))
        return super().on_update(ctx)


class GripperParams(SkillParams):
    action: Literal["open", "close"]
    width_m: float | None = Field(default=None, ge=0.0, le=0.5)
    force_n: float | None = Field(default=None, gt=0.0, le=1000.0)
    timeout_s: float = Field(default=3.0, gt=0.0)


@SKILLS.register
class GripperSkill(Skill):
    """Open or close the gripper and wait until it has."""

    kind = "gripper"
    Params = GripperParams

    def on_start(self, ctx: SkillContext) -> None:
        p = self.params
        ctx.arm(self.arm_name).gripper(p.action, width_m=p.width_m, force_n=p.force_n)
        self._since = ctx.now

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        st = ctx.arm(self.arm_name).state
        want = ("open",) if self.params.action == "open" else ("holding", "closed")
        if st is not None and ctx.now - self._since > 0.02 and st.gripper in want:
            return Outcome.done(gripper=st.gripper, width_m=st.gripper_width)
        if st is not None and st.gripper == "fault":
            return Outcome.failed("gripper fault")
        if ctx.now - self._since > self.params.timeout_s:
            return Outcome.failed(f"gripper did not {self.params.action} within {self.params.timeout_s} s")
        return None

    def on_cancel(self, ctx: SkillContext) -> None:
        """A gripper command is not undone by a cancel."""
