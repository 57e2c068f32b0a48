"""The skills of seed 001's learning loop (Fig. 2), run by ``cells/nets/exception_learning.yaml``.

``recall_strategy``
    the failure's context (the wrist wrench the arm holds at the failure, or one given), the
    strategies within ``h`` (:class:`~skills.learning.book.StrategyBook`), and, if there are
    any, the one generalised from them by LWR, executed like ``dmp_strategy``. Done with
    ``found: false`` (and the context) at once when none is close enough.
``sim_demonstration``
    the simulated operator: knows the ground truth (where the hole is against the peg),
    performs a corrective motion with a person's variability
    (:func:`~skills.learning.demonstrator.demonstrate`), records it from the arm state at
    ``rate_hz`` and stores it for the context it was asked for. A real cell is taught with
    ``cell teach`` instead.
``strategy_outcome``
    counts a success or failure for the strategies a generalisation was weighted from; moves
    nothing.

They find the book and the ground truth on the skill context (``ctx.strategies``,
``ctx.truth()``): the controller provides them from the cell file's ``learning:`` block and
the simulator's ``/sim/truth``; a skill refuses to start without what it needs.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from skills.base import Outcome, Skill, SkillContext, SkillParams
from skills.learning.execute import DmpStrategy, FollowParams, _wfirst
from skills.registry import SKILLS

__all__ = ["RecallParams", "RecallStrategy", "SimDemonstration", "SimDemonstrationParams", "StrategyOutcome"]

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
        self._ctx_vec = (book.context_of(p.wrench).tolist() if p.wrench is not None
                         else self._measured_context(ctx))
        answer = book.lookup(self._ctx_vec, p.labels)
        if answer is None:
            self._answer = Outcome.done(found=False, context=self._ctx_vec, strategies=[], known=len(book),
                                        pose=ctx.arm(self.arm_name).pose.tolist())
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
                 "weights": list(a.weights), "nearest": a.nearest}
        return Outcome(out.event, {**out.data, **extra})

    def on_resume(self, ctx: SkillContext) -> None:
        if self._answer is None:
            super().on_resume(ctx)


class SimDemonstrationParams(FollowParams):
    context: list[Finite] = Field(min_length=6, max_length=96, description="the failure's context (recall's answer)")
    labels: list[Label] = Field(default_factory=list, max_length=16)
    seed: int = Field(default=0, ge=0, le=2**31 - 1, description="the operator's variability (e.g. =cycle)")
    rate_hz: float = Field(default=100.0, ge=100.0, le=1000.0, description="recording rate from the arm state")
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    f_max: float = Field(default=40.0, gt=0.0)
    tolerance_m: float = Field(default=0.003, gt=0.0, le=0.05)


@SKILLS.register
class SimDemonstration(_LoopSkill):
    """The simulated operator's corrective demonstration, recorded and stored."""

    kind = "sim_demonstration"
    Params = SimDemonstrationParams

    def on_start(self, ctx: SkillContext) -> None:
        from skills.learning.demonstrator import demonstrate

        self._record: list[tuple[float, np.ndarray]] = []
        self._last_seq: int | None = None
        if not self._begin(ctx):
            return
        if _book(ctx).demonstrator != "sim":
            self._refused = f"no simulated operator (learning.demonstrator: {_book(ctx).demonstrator})"
            return
        p = self.params
        truth_of = getattr(ctx, "truth", None)
        truth = truth_of() if truth_of is not None else None
        hole, peg = (truth or {}).get("hole_pose"), (truth or {}).get("peg_pose")
        if hole is None or peg is None:
            self._refused = "no ground truth with the peg's and the hole's pose: the sim demonstrator needs the simulator"
            return
        self._correction = [float(hole[0] - peg[0]), float(hole[1] - peg[1])]
        link = ctx.arm(self.arm_name)
        q0 = _wfirst(link.pose)
        demo = demonstrate(self._correction, int(p.seed), start_position=link.pose[:3], up=p.up,
                           start_orientation=q0 / np.linalg.norm(q0), rate_hz=1.0 / p.dt)
        self._follow(ctx, demo, float(demo.times[-1]), slowed=False)
        self._sample(ctx)

    def _sample(self, ctx: SkillContext) -> None:
        state = ctx.arm(self.arm_name).state
        if state is not None and state.seq != self._last_seq:
            self._last_seq = state.seq
            if not self._record or state.t > self._record[-1][0]:
                self._record.append((float(state.t), np.asarray(state.pose, dtype=float)))

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        if self._refused is not None:
            return Outcome.failed(self._refused)
        self._sample(ctx)
        out = super().on_update(ctx)
        if out is None or out.event != "skill.done":
            return out
        try:
            demo = self._recorded()
            sid = _book(ctx).add(self.params.context, demo, self.params.labels,
                                 meta={"source": "sim_demonstration", "correction_m": self._correction,
                                       "seed": int(self.params.seed)})
        except ValueError as exc:  # a BookError or the store's StrategyError: one line
            return Outcome.failed(f"demonstration not stored: {exc}")
        return Outcome.done(**out.data, demonstrated=True, strategy_id=sid, samples=demo.samples,
                            correction_m=self._correction)

    def _recorded(self) -> Any:
        """The arm states recorded, resampled on a uniform ``rate_hz`` grid from the first."""
        from skills.learning.store import Demonstration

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
        return Demonstration(times=grid - grid[0], positions=pos, quaternions=qi)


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
        except (ValueError, KeyError) as exc:
            self._result = Outcome.failed(f"outcome not counted: {exc}")
            return
        self._result = Outcome.done(counted=len(self.params.strategies), success=self.params.success)

    def on_update(self, ctx: SkillContext) -> Outcome | None:
        return self._result

    def on_cancel(self, ctx: SkillContext) -> None:
        return  # it moved nothing: stopping the arm here would cut another skill's motion
