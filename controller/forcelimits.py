"""Skill force and torque parameters against the cell's safety limits.

A skill that commands more force than the sensors on its arm trip at would only ever end in a
safety fault, so such a parameter is refused: by ``cell validate`` for the values written in
the cell file and the nets, and by the runtime for values computed from tokens
(``f_max: "=token.f"``) when the place starts. ``skills.<name>.allow_over_limit: REASON``
lets one instance exceed them on purpose (then each use is a logged warning).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import skills
from controller.cellfile import CellSpec

#: a skill parameter in newtons (``f_max``, ``hold_n``) or newton-metres (``*_nm``)
FORCE_PARAM = re.compile(r"^f_[a-z0-9_]+$|_n$")
TORQUE_PARAM = re.compile(r"_nm$")


@dataclass(frozen=True)
class OverLimit:
    """One parameter above its limit: ``text`` says which, by how much, and why it matters."""

    key: str
    text: str


def skill_limits(spec: CellSpec, arm: str | None) -> tuple[float, float]:
    """The force (N) and torque (N m) a skill on ``arm`` may command: the lowest limit of the
    sensors that would see it (those on its arm, and the fixture's), else the cell's."""
    arm = arm or spec.arm_names()[0]
    safety = spec.safety
    force, torque = [], []
    for s in spec.hardware.ft_sensors:
        if s.mount in (arm, "fixture"):
            own = safety.sensors.get(s.name)
            force.append(own.force_n if own and own.force_n is not None else safety.force_limit_n)
            torque.append(own.torque_nm if own and own.torque_nm is not None else safety.torque_limit_nm)
    return min(force, default=safety.force_limit_n), min(torque, default=safety.torque_limit_nm)


def over_limit(spec: CellSpec, name: str, params: Mapping[str, Any], defaults: bool = True,
               what: str | None = None) -> list[OverLimit]:
    """The force and torque parameters of skill instance ``name`` (``params``, and with
    ``defaults`` its skill's defaults beneath them) above the limits its arm's sensors trip
    at, or not finite. Parameters that are not numbers are the parameter check's to judge."""
    inst = spec.skills.get(name)
    if inst is None:
        return []
    try:
        fields = skills.get(inst.type).Params.model_fields
    except skills.SkillError:
        return []  # an unknown skill is reported by the parameter check
    values = {k: f.default for k, f in fields.items()} if defaults else {}
    values.update(params)
    f_limit, t_limit = skill_limits(spec, inst.arm)
    found = []
    for key, value in values.items():
        if key not in fields or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if FORCE_PARAM.search(key) and not TORQUE_PARAM.search(key):
            limit, unit, kind = f_limit, "N", "force"
        elif TORQUE_PARAM.search(key):
            limit, unit, kind = t_limit, "N m", "torque"
        else:
            continue
        if not math.isfinite(value) or value > limit:
            found.append(OverLimit(key, f"{what or f'skills.{name}'}: {key} = {value:g} {unit} is above the "
                                        f"cell's {kind} limit {limit:g} {unit} (safety trips there first)"))
    return found
