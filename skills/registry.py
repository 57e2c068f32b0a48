"""The skill factory: skills register by ``kind``; the controller creates them by name.

:data:`SKILLS` is a :class:`petri.registry.Registry` (the same class, and so the same verbs,
as :data:`classifiers.registry.CLASSIFIERS`). Every built-in skill class registers itself with
``@SKILLS.register``; third-party skills register through the entry-point group
``petricell.skills`` (entry point name = the skill's ``kind``); :func:`schema` generates the
JSON Schema of every skill's parameters from the registered classes::

    skills.names()                                    # ['center', 'gripper', ...]
    skills.create("move_max", "approach", "panda", {"f_max": 10})
"""

from __future__ import annotations

from typing import Any

from petri.registry import Registry
from skills.base import Skill, SkillError, SkillParams


def _describe(cls: type[Skill]) -> dict[str, Any]:
    doc = (cls.__doc__ or "").strip()
    return {"description": doc.splitlines()[0] if doc else "", **cls.Params.model_json_schema()}


#: Every skill type, by ``kind``.
SKILLS: Registry[Skill] = Registry(
    "skill", Skill, group="petricell.skills",
    error=SkillError, unknown=SkillError, duplicate=SkillError, describe=_describe,
)

# The registry's verbs, as the package's functions.
register = SKILLS.register
get = SKILLS.get
names = SKILLS.names
create = SKILLS.create
schema = SKILLS.schema


def check_params(kind: str, params: dict[str, Any]) -> SkillParams:
    """Validate ``params`` for skill ``kind``; raise :class:`SkillError` naming the key."""
    return SKILLS.get(kind).check_params(params)
