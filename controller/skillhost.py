"""Runs skills for a net's actions: the bridge between petri's actions and :mod:`skills`.

A place's action names a skill instance of the cell file (``action: approach`` or
``action: {name: approach, params: {...}}``); the action's parameters override the instance's.
When the token arrives the host builds the skill and starts it; on every tick it updates the
running skills and finishes the action with the skill's outcome (``skill.done`` /
``skill.failed`` and its data); when the token leaves, it cancels the skill.

Parameters computed from tokens (``f_max: "=token.f"``) are known only here: before a skill
starts, ``refuse(instance, params)`` may name a reason it must not (a force above the cell's
safety limits, :mod:`controller.forcelimits`); the action then fails with that reason and
the skill never commands the arm.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import skills
from petri import ActionRun
from skills import ArmLink, Outcome, Readings, Skill
from skills.camera import CameraLink


@dataclass
class SkillInstance:
    """A named skill of the cell file."""

    name: str
    kind: str
    arm: str
    params: dict[str, Any]


class Context:
    """What skills see: the clock, the readings, the arms (``skills.SkillContext``), the cell's
    cameras (``observe``); for the learning loop's skills, the cell's strategy book (None
    without a ``learning:`` block) and the simulator's newest ground truth (None on a real cell)."""

    def __init__(self, links: Mapping[str, ArmLink], readings: Readings, strategies: Any = None,
                 cameras: Mapping[str, CameraLink] | None = None) -> None:
        self._links = links
        self._cameras = dict(cameras or {})
        self.readings = readings
        self.now = 0.0
        self.strategies = strategies
        self._truth: Mapping[str, Any] | None = None

    def arm(self, name: str) -> ArmLink:
        return self._links[name]

    def camera(self, name: str) -> CameraLink:
        """Camera ``name``'s link (KeyError: the cell has no such camera)."""
        return self._cameras[name]

    def truth(self) -> Mapping[str, Any] | None:
        """The newest ground truth of this epoch (``/sim/truth`` as a dict), or None."""
        return self._truth

    def set_truth(self, truth: Mapping[str, Any] | None) -> None:
        self._truth = truth


@dataclass
class Active:
    run: ActionRun
    skill: Skill


class SkillHost:
    """Starts, updates, pauses and cancels the skills the net's places run.

    ``on_skill(kind, place, skill, data)`` reports ``started``/``done``/``failed``/
    ``cancelled`` for the log and the bus.
    """

    def __init__(
        self,
        instances: Mapping[str, SkillInstance],
        context: Context,
        on_skill: Callable[[str, str, Skill, dict[str, Any]], None] | None = None,
        refuse: Callable[[SkillInstance, dict[str, Any]], str | None] | None = None,
    ) -> None:
        self.instances = dict(instances)
        self.ctx = context
        self._on_skill = on_skill
        self._refuse = refuse
        self.active: list[Active] = []
        self.paused = False

    def start(self, run: ActionRun) -> None:
        """petri action start: build the skill and start it (unless the cell is paused)."""
        inst = self.instances[run.action]
        params = {**inst.params, **run.params}
        reason = self._refuse(inst, params) if self._refuse is not None else None
        if reason is not None:
            run.finish(skills.FAILED, {"reason": f"{inst.name}: {reason}", "refused": True})
            return
        try:
            skill = skills.create(inst.kind, inst.name, inst.arm, params)
        except skills.SkillError as exc:
            run.finish(skills.FAILED, {"reason": f"{inst.name}: {exc}"})
            return
        run.handle = skill
        self.active.append(Active(run, skill))
        skill.start(self.ctx)
        if self.paused:
            skill.pause(self.ctx)
        self._report("started", run, skill, {})

    def cancel(self, run: ActionRun) -> None:
        """petri action cancel: the token left the place."""
        for a in list(self.active):
            if a.run is run:
                a.skill.cancel(self.ctx)
                self.active.remove(a)
                self._report("cancelled", run, a.skill, {})

    def update(self) -> None:
        """Advance every running skill; finish the actions of those that ended."""
        if self.paused:
            return
        for a in list(self.active):
            outcome: Outcome | None = a.skill.update(self.ctx)
            if outcome is not None:
                self.active.remove(a)
                self._report("done" if outcome.event == skills.DONE else "failed", a.run, a.skill,
                             outcome.data)
                a.run.finish(outcome.event, outcome.data)

    def pause(self) -> None:
        """Stop every arm a skill moves; keep each skill's progress."""
        self.paused = True
        for a in self.active:
            a.skill.pause(self.ctx)

    def resume(self) -> None:
        """Continue every paused skill from its current state."""
        self.paused = False
        for a in self.active:
            a.skill.resume(self.ctx)

    def cancel_all(self) -> None:
        """Cancel every running skill (abort, end of cycle)."""
        for a in list(self.active):
            a.skill.cancel(self.ctx)
            self._report("cancelled", a.run, a.skill, {})
        self.active.clear()
        self.paused = False

    def describe(self) -> list[dict[str, Any]]:
        """The running skills, for ``ctl.skills``."""
        return [
            {"place": a.run.place, "skill": a.skill.kind, "name": a.skill.name, "arm": a.skill.arm_name,
             "started_t": a.skill.started_at or 0.0, "params": a.skill.params.model_dump(mode="json")}
            for a in self.active
        ]

    def _report(self, what: str, run: ActionRun, skill: Skill, data: dict[str, Any]) -> None:
        if self._on_skill is not None:
            self._on_skill(what, run.place, skill, data)
