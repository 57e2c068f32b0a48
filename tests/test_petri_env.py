"""The host environment registry."""

from __future__ import annotations

import pytest

from petri import Environment


def test_registers_events_functions_variables_actions() -> None:
    env = Environment().event("skill.done", "a skill finished").variable("wrist", lambda: 1)

    @env.function("classify")
    def classify(model: str) -> str:
        return model

    env.action("move_max")
    assert env.names("events") == {"skill.done"}
    assert env.names("functions") == {"classify"}
    assert env.names("variables") == {"wrist"}
    assert env.names("actions") == {"move_max"}
    assert env.functions["classify"] is classify


@pytest.mark.parametrize("name", ["token", "event", "abs", "_private", "not-a-name"])
def test_reserved_or_invalid_names_are_refused(name: str) -> None:
    with pytest.raises(ValueError):
        Environment().variable(name, 1)


def test_unknown_kind() -> None:
    with pytest.raises(ValueError):
        Environment().names("places")
