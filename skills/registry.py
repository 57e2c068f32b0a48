"""The skill factory: skills register by ``kind``; the controller builds them by name.

In the spirit of BehaviorTree.CPP's factory: every skill class registers itself with
:func:`register`, third-party skills register through the entry-point group
``petricell.skills``, and :func:`schema` generates the JSON Schema of every skill's
parameters from the registered classes.
"""

from __future__ import annotations

import difflib
from importlib.metadata import entry_points
from typing import Any

from pydantic import ValidationError

from skills.base import Skill

_REGISTRY: dict[str, type[Skill]] = {}
_ENTRY_POINTS_LOADED = False


class SkillError(ValueError):
    """A skill that does not exist, or parameters it refuses; ``key`` names the parameter."""

    def __init__(self, message: str, key: tuple[str | int, ...] = (), kind: str = "") -> None:
        super().__init__(message)
        self.key = key
        self.kind = kind  #: pydantic's error type (``missing``, ``extra_forbidden``, ...)

    @property
    def incomplete(self) -> bool:
        """Only a required value is missing (a net may still supply it)."""
        return self.kind == "missing" or (self.kind == "value_error" and not self.key)


def register(cls: type[Skill]) -> type[Skill]:
    """Class decorator: make ``cls`` buildable as ``cls.kind``."""
    if cls.kind in _REGISTRY and _REGISTRY[cls.kind] is not cls:
        raise ValueError(f"skill kind {cls.kind!r} is registered twice")
    _REGISTRY[cls.kind] = cls
    return cls


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    for ep in entry_points(group="petricell.skills"):
        register(ep.load())


def kinds() -> list[str]:
    """Every registered skill kind, sorted."""
    _load_entry_points()
    return sorted(_REGISTRY)


def skill_class(kind: str) -> type[Skill]:
    """The class registered as ``kind``."""
    _load_entry_points()
    try:
        return _REGISTRY[kind]
    except KeyError:
        close = difflib.get_close_matches(kind, _REGISTRY, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(kinds())})"
        raise SkillError(f"unknown skill type {kind!r}{hint}") from None


def check_params(kind: str, params: dict[str, Any]) -> Any:
    """Validate ``params`` for skill ``kind``; raise :class:`SkillError` naming the key."""
    cls = skill_class(kind)
    try:
        return cls.Params.model_validate(params)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(err.get("loc", ()))
        where = ".".join(str(p) for p in loc) or "params"
        raise SkillError(f"{kind}: {where}: {err['msg']}", loc, err.get("type", "")) from None


def build(kind: str, name: str, arm: str, params: dict[str, Any]) -> Skill:
    """Build a skill instance with validated parameters."""
    return skill_class(kind)(name, arm, check_params(kind, params))


def schema() -> dict[str, Any]:
    """JSON Schema of every skill's parameters, keyed by kind."""
    return {
        kind: {"description": (skill_class(kind).__doc__ or "").strip().splitlines()[0],
               **skill_class(kind).Params.model_json_schema()}
        for kind in kinds()
    }
