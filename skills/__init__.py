"""Motion primitives and learned strategies; they reach arms only through the bus.

Every skill registers with :mod:`skills.registry`; importing this package registers the
built-in ones::

    import skills
    skill = skills.build("move_max", name="approach", arm="panda", params={"f_max": 10})
"""

from skills import contact, motion  # noqa: F401  (registers the built-in skills)
from skills.arm import ArmLink
from skills.base import DONE, FAILED, Outcome, Phase, Skill, SkillContext, SkillParams
from skills.readings import Readings
from skills.registry import SkillError, build, check_params, kinds, register, schema, skill_class

__all__ = [
    "DONE",
    "FAILED",
    "ArmLink",
    "Outcome",
    "Phase",
    "Readings",
    "Skill",
    "SkillContext",
    "SkillError",
    "SkillParams",
    "build",
    "check_params",
    "kinds",
    "register",
    "schema",
    "skill_class",
]
