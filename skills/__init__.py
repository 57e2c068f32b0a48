"""Motion primitives and learned strategies; they reach arms only through the bus.

Every skill registers with :data:`skills.registry.SKILLS`; importing this package registers
the built-in ones::

    import skills
    skill = skills.create("move_max", name="approach", arm="panda", params={"f_max": 10})
"""

from skills import camera, contact, motion  # noqa: F401  (registers the built-in skills)
from skills.arm import ArmLink
from skills.base import DONE, FAILED, Outcome, Phase, Skill, SkillContext, SkillError, SkillParams
from skills.learning import execute, loop  # noqa: F401  (registers dmp_strategy and the learning loop's skills)
from skills.readings import Readings
from skills.registry import SKILLS, check_params, create, get, names, register, schema

__all__ = [
    "DONE",
    "FAILED",
    "SKILLS",
    "ArmLink",
    "Outcome",
    "Phase",
    "Readings",
    "Skill",
    "SkillContext",
    "SkillError",
    "SkillParams",
    "check_params",
    "create",
    "get",
    "names",
    "register",
    "schema",
]
