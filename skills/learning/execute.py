"""``dmp_strategy``: execute a learned exception strategy (a Cartesian DMP) on an arm.

Seed 001 (Fig. 2) answers a failure with an exception strategy: a demonstrated one, or one
generalised by LWR from its neighbours (:mod:`skills.learning.lwr`). This skill executes it.
The strategy arrives as plain data in the skill's parameters, ``strategy``: the DMP's
:meth:`~skills.learning.dmp.CartesianDmp.to_arrays` as numbers and lists (numpy arrays are
accepted too; the demonstration's ``demo_*`` arrays, which execution does not need, are
dropped). Plain data rather than a handle to a DMP held somewhere in the controller: the
event log and ``ctl.skills`` then show exactly what was executed, a net can pass a strategy
on in a token, and nothing is shared between processes. :func:`strategy_params` gives it.

On start the DMP is reproduced (:meth:`CartesianDmp.reproduce`) from the arm's measured pose:
with ``frame: relative`` (default; a corrective motion is relative) the goal is the DMP's
goal displaced as the start is (translation in the world frame, rotation ``g_o * conj(s_o)``
applied in the world frame: the DMP's equations are invariant under both, so the path is the
demonstrated one, moved); with ``frame: world`` the goal is the DMP's own and only the start
is the arm's. ``speed_scale`` divides the duration (``tau = tau0 / speed_scale``); if the
reproduced path would exceed ``max_speed_mps`` or ``max_angular_speed`` it is slowed further
(same path, a longer ``tau``; the outcome says so). The path is then streamed as impedance
set-points, one every ``dt`` (each the reference one period ahead, ramped over that period),
the wrist force and torque checked on every sample that arrives: at ``f_max`` (or
``t_max_nm``) the arm is stopped and the skill fails. After the path's end the arm has
``settle_s`` to come within ``tolerance_m`` / ``tolerance_deg`` of the goal (``done``),
else the skill fails.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.contact import wrenches
from skills.learning import quaternion as quat
from skills.params import DAMPING, STIFFNESS, Gains, Primitive
from skills.registry import SKILLS

if TYPE_CHECKING:
    from skills.learning.dmp import CartesianDmp

__all__ = ["DmpStrategy", "DmpStrategyParams", "FollowParams", "StrategyArrays", "strategy_params"]

_DEMO_KEYS = ("demo_times", "demo_positions", "demo_quaternions")


def strategy_params(dmp: CartesianDmp) -> dict[str, Any]:
    """``dmp`` as the ``strategy`` parameter: its arrays without the demonstration, as lists."""
    return {k: v.tolist() for k, v in dmp.to_arrays().items() if k not in _DEMO_KEYS}


class StrategyArrays(BaseModel):
    """A Cartesian DMP as plain numbers: the keys of ``CartesianDmp.to_arrays`` (docs/learning.md).

    Quaternions are w-first, positions in metres, ``tau0`` in seconds. Validated as a DMP:
    shapes (3 x N weights, 3 and 4 vectors), finite values, unit quaternions, positive gains.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    format_version: int
    weights_position: list[list[float]]
    weights_orientation: list[list[float]]
    tau0: float
    start_position: list[float]
    start_orientation: list[float]
    goal_position: list[float]
    goal_orientation: list[float]
    alpha_z: float
    beta_z: float

    @model_validator(mode="before")
    @classmethod
    def _plain(cls, data: Any) -> Any:
        # to_arrays' own output is accepted: numpy arrays become lists, the demo is dropped
        if not isinstance(data, Mapping):
            return data
        # a missing array is an error in the strategy given, not a value a net may still supply
        missing = [k for k in cls.model_fields if k not in data]
        if missing:
            raise ValueError(f"{missing[0]}: missing (a DMP's arrays need {', '.join(cls.model_fields)})")
        return {k: (v.tolist() if isinstance(v, np.ndarray | np.generic) else v)
                for k, v in data.items() if k not in _DEMO_KEYS}

    @model_validator(mode="after")
    def _a_dmp(self) -> StrategyArrays:
        self.dmp()
        return self

    def dmp(self) -> CartesianDmp:
        """The DMP these arrays describe (a ``ValueError`` naming the array if they do not)."""
        # movement_primitives loads only when a strategy is used, not with every `import skills`
        from skills.learning.dmp import CartesianDmp, DmpError

        try:
            return CartesianDmp.from_arrays(self.model_dump())
        except DmpError as exc:
            raise ValueError(str(exc)) from None


class FollowParams(SkillParams):
    """How a Cartesian path is executed: speeds, the force guard, tolerances, gains."""

    frame: Literal["relative", "world"] = Field(
        default="relative", description="relative: the path moved to start at the arm's pose; world: the DMP's goal")
    speed_scale: float = Field(default=1.0, gt=0.0, le=4.0, description="1: as demonstrated; tau = tau0 / speed_scale")
    max_speed_mps: float = Field(default=0.05, gt=0.0, le=1.0, description="slower if the path would be faster")
    max_angular_speed: float = Field(default=0.5, gt=0.0, le=3.0, description="rad/s, as max_speed_mps")
    f_max: float = Field(default=20.0, gt=0.0, description="stop and fail when the wrist's |f| reaches it (N)")
    t_max_nm: float | None = Field(default=None, gt=0.0, description="the same for |torque| (N m); None: no guard")
    sensor: str | None = Field(default=None, description="the guarded sensor; None: the arm's wrist")
    tolerance_m: float = Field(default=0.002, gt=0.0, le=0.05)
    tolerance_deg: float = Field(default=2.0, gt=0.0, le=45.0)
    settle_s: float = Field(default=2.0, gt=0.0, le=60.0, description="time after the path's end to reach the goal")
    stiffness: Gains | None = None
    damping: Gains | None = None
    primitive: Primitive = "free_air"
    dt: float = Field(default=0.01, ge=0.001, le=0.05, description="reproduction step and set-point period (s)")


class DmpStrategyParams(FollowParams):
    strategy: StrategyArrays = Field(description="the DMP's arrays (strategy_params(dmp)); the controller fills it")

    @model_validator(mode="after")
    def _enough_samples(self) -> DmpStrategyParams:
        from skills.learning.dmp import MIN_SAMPLES

        tau = self.strategy.tau0 / self.speed_scale
        if self.dt > tau / (MIN_SAMPLES - 1):
            # keyed dt (a model validator's own errors have no key, read as "still incomplete")
            problem = ValueError(f"{self.dt:g} s gives fewer than {MIN_SAMPLES} samples over tau = {tau:g} s")
            raise ValidationError.from_exception_data(type(self).__name__, [
                {"type": "value_error", "loc": ("dt",), "input": self.dt, "ctx": {"error": problem}}])
        return self


def _wfirst(pose: np.ndarray) -> np.ndarray:
    """xyzw (the bus) to w-first (the DMP)."""
    return np.array([pose[6], pose[3], pose[4], pose[5]])


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) between w-first orientations, row by row."""
    return np.linalg.norm(quat.rotvec(quat.mul(a, quat.conj(b))), axis=-1)


@SKILLS.register
class DmpStrategy(Skill):
    """Execute an exception strategy (a Cartesian DMP) from the arm's pose, force-guarded."""

    kind = "dmp_strategy"
    Params = DmpStrategyParams

    def on_start(self, ctx: SkillContext) -> None:
        if self._check_start(ctx):
            self._start_dmp(ctx, self.params.strategy.dmp())

    def _check_start(self, ctx: SkillContext) -> bool:
        """Whether the arm has a pose and the guarded sensor exists; else the refusal is kept
        for the first update (on_start has no outcome)."""
        link = ctx.arm(self.arm_name)
        sensor = self.params.sensor or link.wrist_sensor
        # without a pose the path's start is unknown, and a guard on a sensor that does not
        # exist would never trip
        self._refused = (
            f"{self.arm_name}: no arm state yet, the strategy's start is unknown" if link.state is None
            else f"no F/T sensor {sensor!r} to guard the strategy (sensors: {', '.join(ctx.readings.sensors)})"
            if sensor is None or not ctx.readings.has(sensor) else None)
        return self._refused is None

    def _start_dmp(self, ctx: SkillContext, dmp: CartesianDmp) -> None:
        """Reproduce ``dmp`` from the arm's pose (``frame``, ``speed_scale``, speed limits) and
        start following it."""
        p = self.params
        link = ctx.arm(self.arm_name)
        p0, q0 = link.pose[:3].copy(), _wfirst(link.pose)
        q0 /= np.linalg.norm(q0)  # a driver's float32-ish quaternion is not refused as non-unit
        if p.frame == "relative":
            goal_p = p0 + (dmp.goal_position - dmp.start_position)
            goal_q = quat.mul(quat.mul(dmp.goal_orientation, quat.conj(dmp.start_orientation)), q0)
        else:
            goal_p, goal_q = dmp.goal_position, dmp.goal_orientation
        tau = dmp.tau0 / p.speed_scale
        ref = dmp.reproduce(dt=p.dt, goal_position=goal_p, goal_orientation=goal_q, tau=tau,
                            start_position=p0, start_orientation=q0)
        # the DMP is time-invariant in tau: a path's speeds scale as 1 / tau
        slow = self._slowdown(ref)
        if slow > 1.0:
            tau *= slow * 1.001
            ref = dmp.reproduce(dt=p.dt, goal_position=goal_p, goal_orientation=goal_q, tau=tau,
                                start_position=p0, start_orientation=q0)
        self._follow(ctx, ref, tau, slowed=slow > 1.0)

    def _slowdown(self, ref: Any) -> float:
        """How many times faster than ``max_speed_mps`` / ``max_angular_speed`` ``ref`` is."""
        p = self.params
        steps = np.diff(ref.times)
        lin = float(np.max(np.linalg.norm(np.diff(ref.positions, axis=0), axis=1) / steps))
        ang = float(np.max(_angles(ref.quaternions[1:], ref.quaternions[:-1]) / steps))
        return max(lin / p.max_speed_mps, ang / p.max_angular_speed)

    def _follow(self, ctx: SkillContext, ref: Any, tau: float, *, slowed: bool) -> None:
        """Stream ``ref`` (times from 0 every ``dt``, positions, w-first quaternions)."""
        self._slowed = slowed
        self._tau = tau
        self._ref = ref
        self._xyzw = np.hstack((ref.positions, ref.quaternions[:, [1, 2, 3, 0]]))
        self._goal_p, self._goal_q = ref.positions[-1].copy(), ref.quaternions[-1].copy()
        self._lag_max = 0.0
        self._final: int | None = None
        self._t0 = ctx.now
        self._checked = ctx.now
        self._force = 0.0
        self._sent = -math.inf
        self._send(ctx, 0.0)

    # -- streaming ------------------------------------------------------------------------------

    def _gains(self) -> tuple[Gains, Gains]:
        return self.params.stiffness or STIFFNESS, self.params.damping or DAMPING

    def _index(self, t: float) -> int:
        return int(min(max(round(t / self.params.dt), 0), len(self._ref.times) - 1))

    def _send(self, ctx: SkillContext, t: float) -> None:
        # the reference one period ahead, reached over that period: the set-point arrives
        # where the path is when the next one is sent
        k, d = self._gains()
        i = self._index(t + self.params.dt)
        self._cmd = ctx.arm(self.arm_name).impedance(self._xyzw[i], k, d, ramp_s=self.params.dt,
                                                     primitive=self.params.primitive)
        self._sent = ctx.now
        if i == len(self._ref.times) - 1:
            self._final = self._cmd

    def _guard(self, ctx: SkillContext) -> str | None:
        p = self.params
        name = p.sensor or ctx.arm(self.arm_name).wrist_sensor
        r = ctx.readings
        # every sample since the last check, not only the newest: a spike between updates counts
        w = r.window(name, max(ctx.now - self._checked, 1e-3))
        w = w if len(w) else r.latest(name)[None, :]
        self._checked = ctx.now
        f = float(np.max(np.linalg.norm(w[:, :3], axis=1)))
        self._force = f
        if f >= p.f_max:
            return f"|f| {f:.1f} N reached f_max {p.f_max:g} N"
        if p.t_max_nm is not None:
            t = float(np.max(np.linalg.norm(w[:, 3:], axis=1)))
            if t >= p.t_max_nm:
                return f"|torque| {t:.2f} N m reached t_max_nm {p.t_max_nm:g} N m"
        return None

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._refused is not None:
            return Outcome.failed(self._refused)
        p = self.params
        link = ctx.arm(self.arm_name)
        t = ctx.now - self._t0
        pose = link.pose
        err = float(np.linalg.norm(pose[:3] - self._goal_p))
        err_deg = math.degrees(float(_angles(_wfirst(pose)[None, :], self._goal_q[None, :])[0]))
        if link.state is not None:
            self._lag_max = max(self._lag_max, float(np.linalg.norm(pose[:3] - self._ref.positions[self._index(t)])))
        reason = self._guard(ctx)
        if reason is not None:
            link.stop()
            return Outcome.failed(f"{reason} at {min(t / self._tau, 1.0):.0%} of the strategy",
                                  force=self._force, **self._report(pose, err, err_deg), **wrenches(ctx))
        status = link.settled(self._cmd)
        if status in ("watchdog", "fault", "stopped"):
            return Outcome.failed(f"arm {status} during {self.kind}", **self._report(pose, err, err_deg))
        if self._final is not None and status == "holding" and err <= p.tolerance_m and err_deg <= p.tolerance_deg:
            return Outcome.done(**self._report(pose, err, err_deg))
        if t > self._tau + p.settle_s:
            return Outcome.failed(
                f"goal not reached within {p.settle_s:g} s of the path's end (error {err * 1e3:.1f} mm, "
                f"{err_deg:.1f} deg)", **self._report(pose, err, err_deg))
        if self._final is None and ctx.now - self._sent >= p.dt:
            self._send(ctx, t)
        return None

    def _report(self, pose: np.ndarray, err: float, err_deg: float) -> dict[str, Any]:
        goal = np.hstack((self._goal_p, self._goal_q[[1, 2, 3, 0]]))
        return {"pose": pose.tolist(), "goal": goal.tolist(), "start": self._xyzw[0].tolist(),
                "started_t": self._t0, "error_m": err, "error_deg": err_deg, "tau_s": self._tau,
                "slowed": self._slowed, "max_lag_m": self._lag_max}

    # -- pause / resume -------------------------------------------------------------------------

    def on_resume(self, ctx: SkillContext) -> None:
        """Continue along the same path from the reference point nearest the arm (the arm was
        stopped where it lagged the reference), not from the start."""
        if self._refused is not None:
            return
        elapsed = self._paused_at - self._t0
        upto = self._index(elapsed) + 1
        here = ctx.arm(self.arm_name).pose[:3]
        i = int(np.argmin(np.linalg.norm(self._ref.positions[:upto] - here, axis=1)))
        self._t0 = ctx.now - float(self._ref.times[i])
        self._checked = ctx.now
        self._final = None
        self._send(ctx, float(self._ref.times[i]))

    def on_pause(self, ctx: SkillContext) -> None:
        self._paused_at = ctx.now
