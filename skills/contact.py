"""Guarded and contact motions: ``move_max``, ``move_min``, ``insert``, ``lateral_search``,
``spiral_search``, ``center`` and ``wait_stable`` (seed 002, eq. 4-6 and Table 1)."""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from skills import geometry
from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.params import DAMPING, STIFFNESS, Direction, FrameParams, Gains, Primitive
from skills.registry import SKILLS


def wrenches(ctx: SkillContext) -> dict[str, Any]:
    """Contact data every contact skill reports: each sensor's newest wrench, ``ft`` (all
    sensors' wrenches concatenated in the cell's sensor order: seed 002's eq. 8 vector)."""
    r = ctx.readings
    per = {s: r.latest(s).tolist() for s in r.sensors}
    return {"wrench": per, "ft": [v for s in r.sensors for v in per[s]]}


def _force(ctx: SkillContext, sensor: str | None, arm: str) -> float:
    name = sensor or ctx.arm(arm).wrist_sensor
    return ctx.readings.force(name) if name and ctx.readings.has(name) else 0.0


# -- seed 002's guarded moves --------------------------------------------------------------------


class GuardedParams(FrameParams):
    direction: Direction | None = Field(default=None, description="None: along approach")
    speed_mps: float = Field(default=0.005, gt=0.0, le=1.0)
    max_distance_m: float | None = Field(default=0.05, gt=0.0, le=10.0)
    timeout_s: float = Field(default=20.0, gt=0.0, le=600.0)
    sensor: str | None = Field(default=None, description="guarded sensor; None: the arm's wrist")
    stiffness: Gains | None = None
    damping: Gains | None = None
    primitive: Primitive = "insertion"


class MoveMaxParams(GuardedParams):
    f_max: float = Field(default=10.0, gt=0.0, description="stop when |f| >= f_max (N)")
    hold_n: float | None = Field(
        default=None, ge=0.0, le=200.0,
        description="after contact, keep pressing along the move with this force (N), as a stiff "
                    "robot stopped at f_max does; None: hold the set-point where the guard hit")


class MoveMinParams(GuardedParams):
    f_min: float = Field(default=1.0, ge=0.0, description="stop when |f| <= f_min (N)")


class _Guarded(Skill):
    """A guarded velocity move whose force condition the driver checks at 1 kHz."""

    guard = "max"

    @abstractmethod
    def limit(self) -> float:
        """The force the driver's guard compares against (N)."""

    def on_start(self, ctx: SkillContext) -> None:
        self._origin = ctx.arm(self.arm_name).pose[:3].copy()
        self._time_left = float(self.params.timeout_s)
        self._travelled_before = 0.0
        self._issue(ctx)

    def move_direction(self) -> np.ndarray:
        """The unit direction of the move (world)."""
        p = self.params
        return p.frame().approach if p.direction is None else geometry.direction(p.direction)

    def remaining(self, ctx: SkillContext) -> float | None:
        """Distance still to go (None: unlimited)."""
        p = self.params
        return None if p.max_distance_m is None else p.max_distance_m - self._travelled_before

    def gains(self) -> tuple[Gains, Gains]:
        return self.params.stiffness or STIFFNESS, self.params.damping or DAMPING

    def _issue(self, ctx: SkillContext) -> None:
        p = self.params
        link = ctx.arm(self.arm_name)
        self._leg_origin = link.pose[:3].copy()
        self._leg_start = ctx.now
        left = self.remaining(ctx)
        k, d = self.gains()
        self._cmd = link.guarded(
            [*(self.move_direction() * p.speed_mps), 0.0, 0.0, 0.0], self.guard, self.limit(),
            timeout_s=max(self._time_left, 1e-3), max_distance_m=None if left is None else max(left, 1e-4),
            sensor=p.sensor, stiffness=k, damping=d, primitive=getattr(p, "primitive", "insertion"),
        )

    def travelled(self, ctx: SkillContext) -> float:
        pose = ctx.arm(self.arm_name).pose[:3]
        return self._travelled_before + float(np.linalg.norm(pose - self._leg_origin))

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        status = ctx.arm(self.arm_name).settled(self._cmd)
        if status is None:
            return None
        if status in ("guard_hit", "guard_expired"):
            return self.result(ctx, contact=status == "guard_hit")
        return Outcome.failed(f"arm {status} during {self.kind}", **wrenches(ctx))

    def result(self, ctx: SkillContext, contact: bool) -> Outcome:
        link = ctx.arm(self.arm_name)
        return Outcome.done(
            contact=contact, force=_force(ctx, self.params.sensor, self.arm_name),
            travelled_m=self.travelled(ctx), pose=link.pose.tolist(), **wrenches(ctx),
        )

    def on_pause(self, ctx: SkillContext) -> None:
        self._travelled_before = self.travelled(ctx)
        self._time_left -= ctx.now - self._leg_start

    def on_resume(self, ctx: SkillContext) -> None:
        self._issue(ctx)  # the rest of the distance and time, from the current pose


@SKILLS.register
class MoveMax(_Guarded):
    """Move while |f| < f_max (seed 002, eq. 4): the approach to first contact."""

    kind = "move_max"
    Params = MoveMaxParams
    guard = "max"

    def limit(self) -> float:
        return self.params.f_max

    def on_start(self, ctx: SkillContext) -> None:
        self._pressing: int | None = None  # the press command, once the contact is made
        super().on_start(ctx)

    def on_pause(self, ctx: SkillContext) -> None:
        if self._pressing is None:
            super().on_pause(ctx)

    def on_resume(self, ctx: SkillContext) -> None:
        # Paused while pressing: the contact is made, so press again towards the same target.
        # (The guarded move again would wait for a contact that is already there, and the
        # press it replaced would never settle: seen as a cycle that timed out after resume.)
        if self._pressing is not None:
            self._press(ctx)
        else:
            super().on_resume(ctx)

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._pressing is not None:
            return self._press_done(ctx)
        outcome = super().on_update(ctx)
        p = self.params
        if outcome is None or p.hold_n is None or not outcome.data.get("contact"):
            return outcome
        # An impedance-controlled arm rebounds after the impact; press on with hold_n so the
        # settled contact force is the one a stiff robot stopped at f_max would keep.
        link = ctx.arm(self.arm_name)
        d = p.frame().approach if p.direction is None else geometry.direction(p.direction)
        k = p.stiffness or STIFFNESS
        along = float(np.dot(np.abs(d), k[:3]))
        self._press_target = link.pose.copy()
        self._press_target[:3] += d * (p.hold_n / max(along, 1.0))
        self._contact = outcome
        self._press(ctx)
        return None

    def _press(self, ctx: SkillContext) -> None:
        p = self.params
        self._pressing = ctx.arm(self.arm_name).impedance(
            self._press_target, p.stiffness or STIFFNESS, p.damping or DAMPING, ramp_s=0.05, primitive=p.primitive)

    def _press_done(self, ctx: SkillContext) -> Outcome | None:
        status = ctx.arm(self.arm_name).settled(self._pressing)
        if status is None:
            return None
        if status != "holding":
            return Outcome.failed(f"arm {status} while pressing after contact", **wrenches(ctx))
        return Outcome.done(**{**self._contact.data, **wrenches(ctx),
                               "force": _force(ctx, self.params.sensor, self.arm_name)})


@SKILLS.register
class MoveMin(_Guarded):
    """Move while |f| > f_min (seed 002, eq. 5): back off until the contact is released."""

    kind = "move_min"
    Params = MoveMinParams
    guard = "min"

    def limit(self) -> float:
        return self.params.f_min


class InsertParams(FrameParams):
    depth_m: float = Field(default=0.02, gt=0.0, le=0.5, description="travel down the hole axis")
    goal_along_m: float | None = Field(
        default=None, ge=-10.0, le=10.0,
        description="where the TCP is when the peg is fully in, as its coordinate along the approach "
                    "axis (world); when given, success is reaching it, however deep the peg started")
    speed_mps: float = Field(default=0.005, gt=0.0, le=0.5)
    f_max: float = Field(default=20.0, gt=0.0, description="jam limit: stop when |f| >= f_max")
    tolerance_m: float = Field(default=0.001, gt=0.0)
    timeout_s: float = Field(default=30.0, gt=0.0)
    sensor: str | None = None
    stiffness: Gains | None = None
    damping: Gains | None = None
    relative_to: str | None = Field(
        default=None, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$",
        description="the arm holding the part with the hole: depth and goal are measured from its "
                    "TCP (the hole part's frame), so pushing a compliant hole arm back is no insertion")


@SKILLS.register
class Insert(_Guarded):
    """Compliant insertion along the approach axis to a depth; stops at the jam force
    (seed 002, S5)."""

    kind = "insert"
    Params = InsertParams
    guard = "max"

    def limit(self) -> float:
        return self.params.f_max

    def move_direction(self) -> np.ndarray:
        return self.params.frame().approach

    def remaining(self, ctx: SkillContext) -> float | None:
        return self._left(ctx)

    def gains(self) -> tuple[Gains, Gains]:
        return self.params.stiffness or self.params.compliant(), self.params.damping or DAMPING

    def _pos(self, ctx: SkillContext) -> np.ndarray:
        """The TCP's position, in the hole arm's TCP frame's origin when ``relative_to``."""
        pos = np.asarray(ctx.arm(self.arm_name).pose[:3], dtype=float)
        ref = self.params.relative_to
        return pos if ref is None else pos - np.asarray(ctx.arm(ref).pose[:3], dtype=float)

    def on_start(self, ctx: SkillContext) -> None:
        self._rel_origin = self._pos(ctx)  # before the move is issued: remaining() needs it
        super().on_start(ctx)

    def _depth(self, ctx: SkillContext) -> float:
        if self.params.relative_to is None:
            moved = ctx.arm(self.arm_name).pose[:3] - self._origin
        else:
            moved = self._pos(ctx) - self._rel_origin
        return float(np.dot(moved, self.params.frame().approach))

    def _left(self, ctx: SkillContext) -> float:
        p = self.params
        if p.goal_along_m is None:
            return p.depth_m - self._depth(ctx)
        along = float(np.dot(self._pos(ctx), p.frame().approach))
        return p.goal_along_m - along + p.tolerance_m  # aim a little past: the tolerance

    def result(self, ctx: SkillContext, contact: bool) -> Outcome:
        p = self.params
        depth = self._depth(ctx)
        out = super().result(ctx, contact)
        if p.goal_along_m is None:
            inserted = depth >= p.depth_m - p.tolerance_m
        else:
            along = float(np.dot(self._pos(ctx), p.frame().approach))
            inserted = along >= p.goal_along_m - p.tolerance_m
        return Outcome.done(**out.data, depth_m=depth, inserted=inserted)


# -- searches that stream impedance targets ------------------------------------------------------


class _Streaming(Skill):
    """Moves the impedance target along a path the skill computes, pressing lightly.

    ``offset(s)`` gives the displacement in the error plane after a path length ``s``; the
    target moves at ``speed_mps`` and sits ``press_n / k`` beyond the contact along the
    approach axis, so the peg keeps touching the surface. The search ends when the tool sinks
    by ``drop_m`` along approach (the peg found the hole), when the force across the approach
    axis exceeds ``f_lateral`` (it hit the hole's wall), or at the end of the path.
    """

    period_s = 0.01  # how often the target is re-sent

    @abstractmethod
    def path_length(self) -> float:
        """Length of the whole search path (m)."""

    @abstractmethod
    def offset(self, s: float) -> np.ndarray:
        """Displacement in the error plane after path length ``s`` (m)."""

    def on_start(self, ctx: SkillContext) -> None:
        link = ctx.arm(self.arm_name)
        self._frame = self.params.frame()
        self._start = link.pose.copy()
        self._s = 0.0
        self._dropped_at = math.inf
        self._back: int | None = None
        self._last = ctx.now
        self._sent = -math.inf
        self._send(ctx)

    def _gains(self) -> tuple[Gains, Gains]:
        p = self.params
        return p.stiffness or p.sliding(), p.damping or DAMPING

    def _send(self, ctx: SkillContext) -> None:
        p = self.params
        k, d = self._gains()
        a = self._frame.approach
        stiffness_along = float(np.dot(np.abs(a), k[:3]))
        target = self._start.copy()
        target[:3] += self.offset(self._s) + a * (p.press_n / max(stiffness_along, 1.0))
        self._cmd = ctx.arm(self.arm_name).impedance(target, k, d, ramp_s=self.period_s,
                                                     primitive="insertion")
        self._sent = ctx.now

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        p = self.params
        link = ctx.arm(self.arm_name)
        if self._back is not None:
            status = link.settled(self._back)
            if status == "holding":
                return Outcome.done(**{**self._miss, "searched_to": self._miss["pose"],
                                       "pose": link.pose.tolist(), "returned": True})
            if status is not None:
                return Outcome.failed(f"arm {status} while returning to the search start")
            return None
        dt = max(0.0, ctx.now - self._last)
        self._last = ctx.now
        self._s = min(self._s + p.speed_mps * dt, self.path_length())
        wrist = link.wrist_sensor
        w = ctx.readings.latest(wrist) if wrist and ctx.readings.has(wrist) else np.zeros(6)
        # wrist wrenches are in the tool frame, whose z is the approach axis (protocol §5)
        lateral = float(math.hypot(w[0], w[1]))
        drop = float(np.dot(link.pose[:3] - self._start[:3], self._frame.approach))
        # the path's end bounds the continuation too: s stops growing there, so a drop close
        # to the end would otherwise keep the search going for ever
        if (p.after_drop_m > 0 and drop >= p.drop_m and lateral < p.f_lateral
                and self._s < min(self._dropped_at + p.after_drop_m, self.path_length())):
            # the rim dropped away under the peg's edge: the hole's centre is a little further
            self._dropped_at = min(self._dropped_at, self._s)
            if ctx.now - self._sent >= self.period_s:
                self._send(ctx)
            return None
        if drop >= p.drop_m or lateral >= p.f_lateral:
            ctx.arm(self.arm_name).stop()
            return Outcome.done(found=True, dropped=drop >= p.drop_m, lateral=lateral >= p.f_lateral,
                                drop_m=drop, searched_m=self._s, pose=link.pose.tolist(), **wrenches(ctx))
        if self._s >= self.path_length():
            miss = dict(found=False, dropped=False, lateral=False, drop_m=drop, searched_m=self._s,
                        pose=link.pose.tolist(), **wrenches(ctx))
            if not p.return_on_miss:
                return Outcome.done(**miss)
            # go back to where the search started, so a retry (S7) searches from there
            k, d = self._gains()
            self._back = link.impedance(self._start, k, d, ramp_s=max(self._s / p.speed_mps / 2, 0.05),
                                        primitive="insertion")
            self._miss = miss
            return None
        if ctx.now - self._sent >= self.period_s:
            self._send(ctx)
        return None

    def on_resume(self, ctx: SkillContext) -> None:
        self._last = ctx.now  # keep the path position: continue where it stopped
        self._send(ctx)


class LateralParams(FrameParams):
    direction_class: int | None = Field(default=None, ge=0)
    toward_deg: float | None = None
    classes: int = Field(default=8, ge=2)
    speed_mps: float = Field(default=0.004, gt=0.0, le=0.1)
    max_distance_m: float = Field(default=0.008, gt=0.0, le=0.1)
    press_n: float = Field(default=5.0, ge=0.0, le=100.0)
    f_lateral: float = Field(default=8.0, gt=0.0)
    drop_m: float = Field(default=0.0015, gt=0.0)
    after_drop_m: float = Field(default=0.0, ge=0.0, le=0.01, description="keep going this far after the drop")
    return_on_miss: bool = Field(default=True, description="back to the start when nothing is found")
    stiffness: Gains | None = None
    damping: Gains | None = None

    @model_validator(mode="after")
    def _direction(self) -> LateralParams:
        if (self.direction_class is None) == (self.toward_deg is None):
            raise ValueError("give exactly one of direction_class or toward_deg")
        return self


@SKILLS.register
class LateralSearch(_Streaming):
    """Slide toward the hole while pressing, until the peg drops in or hits the hole's wall
    (seed 002, Fig. 1c)."""

    kind = "lateral_search"
    Params = LateralParams

    def on_start(self, ctx: SkillContext) -> None:
        p = self.params
        angle = (geometry.class_angle(p.direction_class, p.classes) if p.direction_class is not None
                 else math.radians(p.toward_deg or 0.0))
        self._angle = angle
        super().on_start(ctx)

    def path_length(self) -> float:
        return self.params.max_distance_m

    def offset(self, s: float) -> np.ndarray:
        return self._frame.planar(self._angle) * s


class SpiralParams(FrameParams):
    pitch_m: float = Field(default=0.001, gt=0.0, le=0.02, description="radius gained per turn")
    max_radius_m: float = Field(default=0.006, gt=0.0, le=0.1)
    speed_mps: float = Field(default=0.005, gt=0.0, le=0.1)
    press_n: float = Field(default=5.0, ge=0.0, le=100.0)
    f_lateral: float = Field(default=12.0, gt=0.0)
    drop_m: float = Field(default=0.0015, gt=0.0)
    after_drop_m: float = Field(default=0.0, ge=0.0, le=0.01, description="keep going this far after the drop")
    return_on_miss: bool = Field(default=True, description="back to the start when nothing is found")
    stiffness: Gains | None = None
    damping: Gains | None = None


@SKILLS.register
class SpiralSearch(_Streaming):
    """An Archimedean spiral in the error plane while pressing, until the peg drops in."""

    kind = "spiral_search"
    Params = SpiralParams

    def path_length(self) -> float:
        # length of r = b*theta up to R is about R^2 / (2b), b = pitch / 2pi
        b = self.params.pitch_m / (2 * math.pi)
        return self.params.max_radius_m ** 2 / (2 * b)

    def offset(self, s: float) -> np.ndarray:
        b = self.params.pitch_m / (2 * math.pi)
        theta = math.sqrt(2 * s / b)
        return self._frame.planar(theta) * (b * theta)


# -- seed 002, S8: one centering step -------------------------------------------------------------


class CenterParams(FrameParams):
    move: Literal["+x", "-x", "+y", "-y", "insert"] = Field(
        description="the centering rule's action (seed 002 Table 1, in our frame)")
    step_m: float = Field(default=0.0005, gt=0.0, le=0.01)
    lift_m: float = Field(default=0.0005, ge=0.0, le=0.01, description="unload before moving")
    speed_mps: float = Field(default=0.005, gt=0.0, le=0.1)
    settle_s: float = Field(default=0.5, ge=0.0, le=5.0, description="time allowed to reach the step")
    unload_n: float | None = Field(
        default=None, gt=0.0, le=100.0,
        description="first back off along the approach axis until |f| <= unload_n (N), then lift and "
                    "step; None: lift_m from the measured pose only. A part held by a compliant arm "
                    "springs back after the peg as it lifts, so a fixed lift keeps it loaded and the "
                    "step drags the part along instead of moving the peg over it")
    unload_max_m: float = Field(default=0.02, gt=0.0, le=0.1, description="the back-off's longest travel")
    stiffness: Gains | None = None
    damping: Gains | None = None
    timeout_s: float = Field(default=3.0, gt=0.0, description="for the step (the back-off has its own)")


@SKILLS.register
class Center(Skill):
    """One step of the centering rule: unload, lift slightly and move one step in the chosen
    direction; ``insert`` only unloads (Table 1's pattern 5: continue inserting)."""

    kind = "center"
    Params = CenterParams

    def on_start(self, ctx: SkillContext) -> None:
        self._cmd = None
        self._unloading: int | None = None
        p = self.params
        if p.unload_n is None:
            self._step(ctx)
            return
        link = ctx.arm(self.arm_name)
        back = -p.frame().approach * p.speed_mps
        self._unloading = link.guarded(
            [*back, 0.0, 0.0, 0.0], "min", p.unload_n, timeout_s=p.unload_max_m / p.speed_mps + 1.0,
            max_distance_m=p.unload_max_m, stiffness=p.stiffness or p.compliant(),
            damping=p.damping or DAMPING, primitive="insertion")

    def _step(self, ctx: SkillContext) -> None:
        self._since = ctx.now
        p = self.params
        link = ctx.arm(self.arm_name)
        frame = p.frame()
        # from the measured pose, not the set-point: after a jam the set-point sits deep below
        # the peg, and moving it would keep the jam's force
        goal = link.pose.copy()
        if p.move != "insert":
            goal[:3] += frame.axis(p.move) * p.step_m
        goal[:3] -= frame.approach * p.lift_m
        self._goal = goal
        self._go(ctx, max((p.step_m + p.lift_m) / p.speed_mps, 0.01))

    def _go(self, ctx: SkillContext, ramp_s: float) -> None:
        p = self.params
        self._held = None
        self._cmd = ctx.arm(self.arm_name).impedance(
            self._goal, p.stiffness or p.compliant(), p.damping or DAMPING, ramp_s=ramp_s, primitive="insertion")

    def on_resume(self, ctx: SkillContext) -> None:
        if self._cmd is None:  # paused while unloading: unloading again is harmless
            self.on_start(ctx)
            return
        # paused mid-step: on to the same goal (a new step from here would overshoot it)
        self._since = ctx.now
        left = float(np.linalg.norm(ctx.arm(self.arm_name).pose[:3] - self._goal[:3]))
        self._go(ctx, max(left / self.params.speed_mps, 0.01))

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        link = ctx.arm(self.arm_name)
        if self._unloading is not None:
            status = link.settled(self._unloading)
            if status is None:
                return None
            if status not in ("guard_hit", "guard_expired"):
                return Outcome.failed(f"arm {status} while unloading during center", **wrenches(ctx))
            self._unloading = None
            self._step(ctx)
            return None
        status = link.settled(self._cmd)
        if status == "holding":
            # a compliant arm lags its set-point: give it settle_s to get there
            self._held = ctx.now if self._held is None else self._held
            err = float(np.linalg.norm(link.pose[:3] - self._goal[:3]))
            if err <= 3e-4 or ctx.now - self._held >= self.params.settle_s:
                return Outcome.done(move=self.params.move, pose=link.pose.tolist(), error_m=err, **wrenches(ctx))
            return None
        if status is not None:
            return Outcome.failed(f"arm {status} during center", **wrenches(ctx))
        if ctx.now - self._since > self.params.timeout_s:
            return Outcome.failed(f"centering step not done within {self.params.timeout_s} s")
        return None


# -- waiting for the force to settle --------------------------------------------------------------


class WaitStableParams(SkillParams):
    window_s: float = Field(default=0.2, gt=0.0, le=4.0)
    min_s: float = Field(default=0.3, ge=0.0, le=60.0)
    max_s: float = Field(default=2.0, gt=0.0, le=60.0, description="seed 002 waits 1-2 s")
    tolerance_n: float = Field(default=0.8, gt=0.0, description="std of |f| that counts as settled")
    sensors: list[str] | None = Field(default=None, description="None: every sensor")


@SKILLS.register
class WaitStable(Skill):
    """Hold still until the contact force settles; report the mean wrench of each sensor
    over the window (the classifier's input, seed 002 §4.2)."""

    kind = "wait_stable"
    Params = WaitStableParams

    def on_start(self, ctx: SkillContext) -> None:
        self._since = ctx.now

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        p = self.params
        waited = ctx.now - self._since
        if waited < p.min_s:
            return None
        r = ctx.readings
        names = p.sensors or r.sensors
        spread = max(
            (float(np.std(np.linalg.norm(r.window(s, p.window_s)[:, :3], axis=1))) if r.has(s) else 0.0)
            for s in names
        )
        if spread <= p.tolerance_n or waited >= p.max_s:
            per = {s: r.mean(s, p.window_s).tolist() for s in r.sensors}
            return Outcome.done(stable=spread <= p.tolerance_n, waited_s=waited, spread_n=spread,
                                wrench=per, ft=[v for s in r.sensors for v in per[s]])
        return None

    def on_pause(self, ctx: SkillContext) -> None:
        self._paused_after = ctx.now - self._since

    def on_resume(self, ctx: SkillContext) -> None:
        self._since = ctx.now - self._paused_after

    def on_cancel(self, ctx: SkillContext) -> None:
        """Waiting commanded nothing: nothing to stop (a stop would release the contact)."""
