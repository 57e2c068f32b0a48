"""The controller lifecycle state machine."""

from __future__ import annotations

import pytest

from controller.lifecycle import Lifecycle, LifecycleError, State


def test_happy_path_reports_every_change() -> None:
    seen: list[tuple[State, State, str]] = []
    lc = Lifecycle(on_change=lambda old, new, why: seen.append((old, new, why)))
    for trigger in ("start", "started", "pause", "resume", "stop", "finished"):
        lc.apply(trigger, reason=trigger)
    assert lc.state is State.DONE
    assert [new for _, new, _ in seen] == [
        State.STARTING, State.RUNNING, State.PAUSED, State.RUNNING, State.STOPPING, State.DONE,
    ]
    assert seen[2] == (State.RUNNING, State.PAUSED, "pause")


@pytest.mark.parametrize("path", [[], ["start"], ["start", "started"], ["start", "started", "pause"]])
def test_fault_from_anywhere(path: list[str]) -> None:
    lc = Lifecycle()
    for trigger in path:
        lc.apply(trigger)
    lc.apply("fault", reason="force limit")
    assert lc.state is State.FAULTED
    assert lc.reason == "force limit"


def test_refused_trigger_keeps_state() -> None:
    lc = Lifecycle()
    with pytest.raises(LifecycleError, match="cannot resume while idle"):
        lc.apply("resume")
    assert lc.state is State.IDLE
    assert not lc.allows("resume")
    assert lc.allows("start")


def test_unknown_trigger_is_refused() -> None:
    with pytest.raises(LifecycleError, match="unknown"):
        Lifecycle().apply("explode")


def test_fault_then_recover_or_restart() -> None:
    lc = Lifecycle()
    lc.apply("start")
    lc.apply("started")
    lc.apply("fault")
    lc.apply("recover")
    assert lc.state is State.RUNNING
    lc.apply("fault")
    lc.apply("restart")
    assert lc.state is State.STARTING


def test_repeated_fault_reports_once() -> None:
    seen: list[State] = []
    lc = Lifecycle(on_change=lambda old, new, why: seen.append(new))
    lc.apply("fault")
    lc.apply("fault")
    assert seen == [State.FAULTED]
