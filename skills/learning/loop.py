"""The skills of seed 001's learning loop (Fig. 2), run by ``cells/nets/exception_learning.yaml``.

``recall_strategy``
    the failure's context (the book's sensors' wrenches at the failure, given by the net or
    measured at the start while the arm still holds it), the
    strategies within ``h`` (:class:`~skills.learning.book.StrategyBook`), and, if there are
    any, the one generalised from them by LWR, executed like ``dmp_strategy``. Done with
    ``found: false`` (and the context) at once when none is close enough.
``demonstration``
    a demonstration for the context it was asked for, recorded from the arm state at
    ``rate_hz`` and stored: by the simulated operator, who knows the ground truth (where the
    hole is against the peg) and performs a corrective motion with a person's variability
    (:func:`~skills.learning.demonstrator.demonstrate`), or by a person teleoperating the arm
    with ``cell teach`` (the cell file's ``learning.demonstrator`` says which).
``strategy_outcome``
    counts a success or failure for the strategies a generalisation was weighted from; moves
    nothing.

They find the book and the ground truth on the skill context (``ctx.strategies``,
``ctx.truth()``): the controller provides them from the cell file's ``learning:`` block and
the simulator's ``/sim/truth``; a skill refuses to start without what it needs.
"""

from __future__ import annotations

import math
import time
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.learning.execute import DmpStrategy, FollowParams, _wfirst
from skills.learning.store import StoreError
from skills.registry import SKILLS

__all__ = ["Demonstration", "DemonstrationParams", "RecallParams", "RecallStrategy", "StrategyOutcome"]

NO_BOOK = "the cell has no learning: block (no strategy store)"
Label = Annotated[str, Field(min_length=1, max_length=64)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Wrench = Annotated[list[Finite], Field(min_length=6, max_length=6)]


def _book(ctx: SkillContext) -> Any:
    return getattr(ctx, "strategies", None)


class RecallParams(FollowParams):
    wrench: dict[str, Wrench] | None = Field(default=None, max_length=16,
                                             description="sensor -> wrench at the failure; None: measured at the start")
    labels: list[Label] = Field(default_factory=list, max_length=16, description="the failure's label path, if known")
    wrench_window_s: float = Field(default=0.1, gt=0.0, le=2.0, description="mean of the wrist over this window")


class _LoopSkill(DmpStrategy):
    """A DMP follower that first needs the book (and measures the failure's context)."""

    def _measured_context(self, ctx: SkillContext) -> list[float]:
        """The book's sensors' mean wrenches over ``wrench_window_s``, scaled: the arm still
        holds the failure (the place before has not moved it)."""
        book, r = _book(ctx), ctx.readings
        return book.context_of({s: r.mean(s, self.params.wrench_window_s) for s in book.sensors if r.has(s)}).tolist()

    def _begin(self, ctx: SkillContext) -> bool:
        self._answer: Outcome | None = None
        if not self._check_start(ctx):
            return False
        if _book(ctx) is None:
            self._refused = NO_BOOK
            return False
        return True


@SKILLS.register
class RecallStrategy(_LoopSkill):
    """Context -> strategies within h? -> generalise by LWR and execute (seed 001 Fig. 2)."""

    kind = "recall_strategy"
    Params = RecallParams

    def on_start(self, ctx: SkillContext) -> None:
        if not self._begin(ctx):
            return
        book = _book(ctx)
        p = self.params
        try:
            self._ctx_vec = (book.context_of(p.wrench).tolist() if p.wrench is not None
                             else self._measured_context(ctx))
            answer = book.lookup(self._ctx_vec, p.labels)
        except (ValueError, StoreError) as exc:  # a wrench without the book's sensors, a store gone bad
            self._refused = f"no lookup: {exc}"
            return
        if answer is None:
            self._answer = Outcome.done(found=False, context=self._ctx_vec, strategies=[], known=len(book),
                                        labels=list(p.labels), pose=ctx.arm(self.arm_name).pose.tolist())
            return
        self._found = answer
        self._start_dmp(ctx, answer.dmp)

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._refused is not None:
            return Outcome.failed(self._refused, strategies=[])
        if self._answer is not None:
            return self._answer
        out = super().on_update(ctx)
        if out is None:
            return None
        a = self._found
        extra = {"found": True, "context": self._ctx_vec, "strategies": list(a.strategy_ids),
                 "weights": list(a.weights), "nearest": a.nearest, "labels": list(self.params.labels)}
        return Outcome(out.event, {**out.data, **extra})

    def on_resume(self, ctx: SkillContext) -> None:
        if self._answer is None:
            super().on_resume(ctx)


class DemonstrationParams(FollowParams):
    context: list[Finite] = Field(min_length=6, max_length=96, description="the failure's context (recall's answer)")
    labels: list[Label] = Field(default_factory=list, max_length=16)
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="sim: the operator's variability (e.g. =cycle)")
    rate_hz: float = Field(default=100.0, ge=100.0, le=1000.0, description="recording rate from the arm state")
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    f_max: float = Field(default=40.0, gt=0.0)
    tolerance_m: float = Field(default=0.003, gt=0.0, le=0.05)
    # an operator's teleoperation (cell teach): what a step may ask for, and how long to wait
    teach_speed_mps: float = Field(default=0.02, gt=0.0, le=0.25, description="operator: fastest TCP speed")
    teach_turn: float = Field(default=0.2, gt=0.0, le=1.0, description="operator: fastest turn, rad/s")
    teach_lead_m: float = Field(default=0.005, gt=0.0, le=0.05,
                                description="operator: how far the target may run ahead of the measured TCP")
    teach_timeout_s: float = Field(default=300.0, gt=0.0, le=3600.0,
                                   description="operator: wall time to wait for the demonstration's end")


@SKILLS.register
class Demonstration(_LoopSkill):
    """A demonstration for the failure's context, recorded from the arm state and stored.

    Who demonstrates is the book's ``demonstrator`` (the cell file's ``learning.demonstrator``):
    ``sim``, the simulated operator, who knows from the ground truth where the hole is and
    moves the arm there with a person's variability; ``operator``, a person teleoperating the
    arm with ``cell teach`` (:meth:`teach` takes each validated step; the controller holds the
    cell in ``teaching`` meanwhile); ``none``, nobody: the skill fails at once.
    """

    kind = "demonstration"
    Params = DemonstrationParams

    @property
    def by_operator(self) -> bool:
        """Whether a person demonstrates (through ``cell teach``): the controller is teaching."""
        return getattr(self, "_mode", None) == "operator"

    def on_start(self, ctx: SkillContext) -> None:
        self._record: list[tuple[float, np.ndarray]] = []
        self._last_seq: int | None = None
        self._mode = "none"
        self._correction: list[float] | None = None
        if not self._begin(ctx):
            return
        self._mode = _book(ctx).demonstrator
        if self._mode == "sim":
            self._start_sim(ctx)
        elif self._mode == "operator":
            self._start_operator(ctx)
        else:
            self._refused = "nobody to demonstrate (learning.demonstrator: none)"

    # -- the simulated operator -------------------------------------------------------------------

    def _start_sim(self, ctx: SkillContext) -> None:
        from skills.learning.demonstrator import demonstrate

        p = self.params
        truth_of = getattr(ctx, "truth", None)
        truth = truth_of() if truth_of is not None else None
        hole, peg = (truth or {}).get("hole_pose"), (truth or {}).get("peg_pose")
        if hole is None or peg is None:
            self._refused = "no ground truth with the peg's and the hole's pose: the sim demonstrator needs the simulator"
            return
        # across the insertion axis only (``up``: away from the hole; world z for a plate, the
        # dual-arm cell's -y): the descent's depth is the policy's, not the demonstrator's
        d = np.asarray(hole[:3], dtype=float) - np.asarray(peg[:3], dtype=float)
        u = np.asarray(p.up, dtype=float)
        u = u / (np.linalg.norm(u) or 1.0)
        across = d - float(d @ u) * u
        self._correction = [float(v) for v in across]
        link = ctx.arm(self.arm_name)
        q0 = _wfirst(link.pose)
        try:
            demo = demonstrate(self._correction, int(p.seed), start_position=link.pose[:3], up=p.up,
                               start_orientation=q0 / np.linalg.norm(q0), rate_hz=1.0 / p.dt)
        except ValueError as exc:  # the demonstrator refuses what it cannot perform (one line)
            self._refused = f"no demonstration: {exc}"
            return
        self._follow(ctx, demo, float(demo.times[-1]), slowed=False)
        self._sample(ctx)

    # -- a person, through cell teach ---------------------------------------------------------------

    def _start_operator(self, ctx: SkillContext) -> None:
        # a person's steps are in wall time (a simulator's clock may run faster or slower):
        # the target moves at the speed asked for per wall second, and stops hold_s of wall time
        # after the last step
        link = ctx.arm(self.arm_name)
        self._target = link.pose.astype(float).copy()
        self._pose = self._target.copy()
        self._velocity = np.zeros(6)
        now = time.monotonic()
        self._until = now
        self._moved = False
        self._ended: str | None = None  # "done" / "abort" once the operator said so
        self._t_last = now
        self._sent = -math.inf
        self._waiting_since = now

    def teach(self, op: str, velocity: Any, hold_s: float) -> dict[str, Any]:
        """One teleoperation step (a validated :class:`~bus.messages.TeachCommand`'s fields,
        ``hold_s`` of wall time); the reply's detail. ``ValueError`` (one line) refuses it: not teaching, or faster than
        this skill's ``teach_speed_mps`` / ``teach_turn``."""
        from skills.base import Phase

        if self._mode != "operator" or self.phase is not Phase.RUNNING or self._ended is not None:
            raise ValueError("no demonstration is being taught now")
        p = self.params
        v = np.asarray(velocity, dtype=float).reshape(6)
        if not np.isfinite(v).all():
            raise ValueError("velocity: not finite")
        speed, turn = float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))
        if speed > p.teach_speed_mps * (1 + 1e-9):
            raise ValueError(f"velocity: {speed:.3g} m/s is above this demonstration's {p.teach_speed_mps:g} m/s")
        if turn > p.teach_turn * (1 + 1e-9):
            raise ValueError(f"velocity: {turn:.3g} rad/s is above this demonstration's {p.teach_turn:g} rad/s")
        now = time.monotonic()
        self._advance(now)  # the velocity so far applies up to now
        if op == "move":
            self._velocity, self._until = v, now + float(hold_s)
            self._moved = self._moved or bool(speed or turn)
        elif op == "hold":
            self._velocity, self._until = np.zeros(6), now
        elif op in ("done", "abort"):
            self._velocity, self._until = np.zeros(6), now
            self._ended = op
        else:
            raise ValueError(f"op: {op!r} is not a teach step")
        return {"op": op, "samples": len(self._record)}

    def _advance(self, now: float) -> None:
        """Move the target by the velocity over the wall time since the last advance (up to
        the step's end)."""
        from skills.learning import quaternion as quat

        dt = max(0.0, min(now, self._until) - self._t_last)
        self._t_last = now
        if dt > 0.0 and np.any(self._velocity):
            target = self._target.copy()
            target[:3] += self._velocity[:3] * dt
            q = quat.mul(quat.exp_rotvec(self._velocity[3:] * dt), _wfirst(target))
            target[3:] = q[[1, 2, 3, 0]] / np.linalg.norm(q)
            # the target never runs further ahead of the measured TCP than teach_lead_m: an arm
            # held back by a contact is not wound up to jump when it comes free
            here = self._pose[:3]
            lead = target[:3] - here
            if np.linalg.norm(lead) > self.params.teach_lead_m:
                target[:3] = here + lead * (self.params.teach_lead_m / np.linalg.norm(lead))
            self._target = target

    def _operator_update(self, ctx: SkillContext) -> Outcome | None:
        p = self.params
        link = ctx.arm(self.arm_name)
        self._pose = link.pose.astype(float)
        if self._ended == "abort":
            link.stop()
            return Outcome.failed("the operator abandoned the demonstration")
        if self._ended == "done":
            link.stop()
            return None  # stored by on_update
        now = time.monotonic()
        self._advance(now)
        if ctx.now - self._sent >= p.dt:
            k, d = self._gains()
            self._cmd = link.impedance(self._target, k, d, ramp_s=p.dt, primitive=p.primitive)
            self._sent = ctx.now
        if now - self._waiting_since > p.teach_timeout_s:
            link.stop()
            return Outcome.failed(f"no demonstration within {p.teach_timeout_s:g} s")
        return None

    # -- both ---------------------------------------------------------------------------------------

    def _sample(self, ctx: SkillContext) -> None:
        if self._mode == "operator" and not self._moved:
            return  # the demonstration starts with the operator's first move
        state = ctx.arm(self.arm_name).state
        if state is not None and state.seq != self._last_seq:
            self._last_seq = state.seq
            if not self._record or state.t > self._record[-1][0]:
                self._record.append((float(state.t), np.asarray(state.pose, dtype=float)))

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._refused is not None:
            return Outcome.failed(self._refused)
        self._sample(ctx)
        if self._mode == "operator":
            out = self._operator_update(ctx)
            if out is not None or self._ended != "done":
                return out
            out = Outcome.done(pose=ctx.arm(self.arm_name).pose.tolist())
        else:
            out = super().on_update(ctx)
            if out is None or out.event != "skill.done":
                return out
        try:
            demo = self._recorded()
            meta = {"source": f"{self._mode}_demonstration", "seed": int(self.params.seed)}
            if self._correction is not None:
                meta["correction_m"] = self._correction
            sid = _book(ctx).add(self.params.context, demo, self.params.labels, meta=meta)
        except (ValueError, StoreError) as exc:  # the book's, the strategy's or the store's: one line
            return Outcome.failed(f"demonstration not stored: {exc}")
        return Outcome.done(**out.data, demonstrated=True, by=self._mode, strategy_id=sid, samples=demo.samples,
                            **({"correction_m": self._correction} if self._correction is not None else {}))

    def on_pause(self, ctx: SkillContext) -> None:
        if self._mode == "operator":
            self._velocity, self._until = np.zeros(6), time.monotonic()
        else:
            super().on_pause(ctx)

    def on_resume(self, ctx: SkillContext) -> None:
        if self._mode == "operator":
            self._target = ctx.arm(self.arm_name).pose.astype(float).copy()
            self._t_last = time.monotonic()
        elif self._refused is None:
            super().on_resume(ctx)

    def _recorded(self) -> Any:
        """The arm states recorded, resampled on a uniform ``rate_hz`` grid from the first."""
        from skills.learning.store import Demonstration as Recorded

        if len(self._record) < 2:
            raise ValueError("fewer than two arm states recorded")
        t = np.array([r[0] for r in self._record])
        poses = np.stack([r[1] for r in self._record])
        rate = self.params.rate_hz
        n = math.floor((t[-1] - t[0]) * rate + 1e-9) + 1
        grid = t[0] + np.arange(n) / rate
        pos = np.stack([np.interp(grid, t, poses[:, k]) for k in range(3)], axis=1)
        q = _continuous(poses[:, [6, 3, 4, 5]])  # the bus's xyzw, w-first; interpolated then normalised
        qi = np.stack([np.interp(grid, t, q[:, k]) for k in range(4)], axis=1)
        qi /= np.linalg.norm(qi, axis=1, keepdims=True)
        return Recorded(times=grid - grid[0], positions=pos, quaternions=qi)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions with signs flipped so neighbours are in one hemisphere (q and -q are one)."""
    out = q.copy()
    for i in range(1, len(out)):
        if float(out[i] @ out[i - 1]) < 0.0:
            out[i] = -out[i]
    return out


class OutcomeParams(SkillParams):
    strategies: list[str] = Field(default_factory=list, max_length=1000, description="ids from recall_strategy")
    success: bool


@SKILLS.register
class StrategyOutcome(Skill):
    """Count one outcome for each strategy a generalisation used; commands nothing."""

    kind = "strategy_outcome"
    Params = OutcomeParams

    def on_start(self, ctx: SkillContext) -> None:
        book = _book(ctx)
        self._result: Outcome
        if book is None:
            self._result = Outcome.failed(NO_BOOK)
            return
        try:
            book.record(self.params.strategies, self.params.success)
        except (ValueError, KeyError, StoreError) as exc:  # an unknown id, a store gone bad
            self._result = Outcome.failed(f"outcome not counted: {exc}")
            return
        self._result = Outcome.done(counted=len(self.params.strategies), success=self.params.success)

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        return self._result

    def on_cancel(self, ctx: SkillContext) -> None:
        return  # it moved nothing: stopping the arm here would cut another skill's motion
