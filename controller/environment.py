"""What a cell's nets may use: the controller's event types, functions, variables, actions.

One function builds it for both the running controller and ``cell validate``, so a net that
validates is a net the controller can run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import petri
from controller.cellfile import CellSpec

#: event types the controller posts to its nets
EVENTS = {
    "skill.done": "a place's skill finished; data: its result",
    "skill.failed": "a place's skill failed; data: reason",
    "fault": "safety tripped (force/torque limit, stale sensor, driver lost); data: reason",
    "operator.resume": "the operator resumed a paused cell",
}


def _refuse(*_: Any) -> Any:
    raise RuntimeError("this environment only declares names (cell validate)")


def build_environment(
    spec: CellSpec,
    *,
    classify: Callable[..., Any] = _refuse,
    context: Callable[..., Any] = _refuse,
    state: Callable[[str], Any] = _refuse,
    sensor: Callable[[str], Callable[[], Any]] | None = None,
    cycle: Callable[[], int] = lambda: 0,
    start: Callable[[petri.ActionRun], None] | None = None,
    cancel: Callable[[petri.ActionRun], None] | None = None,
) -> petri.Environment:
    """The environment of ``spec``'s nets: events :data:`EVENTS`, the functions ``classify`` and
    ``context`` (a hierarchical classifier's failure context, controller/guards.py), ``state``
    (a streamed sequence model's current state, controller/streams.py),
    one variable per F/T sensor (``wrist.force.norm``) plus ``cycle``, one action per skill
    instance of the cell file."""
    env = petri.Environment()
    for name, doc in EVENTS.items():
        env.event(name, doc)
    env.function("classify", classify, context=True)
    env.function("context", context, context=True)
    # a streamed sequence model's current state (controller/streams.py): the same answer for
    # every transition of a step, so not contextual
    env.function("state", state)
    for s in spec.sensor_names():
        env.variable(s, sensor(s) if sensor is not None else _refuse)
    env.variable("cycle", cycle)
    for name, skill in spec.skills.items():
        env.action(name, start=start, cancel=cancel, doc=f"{skill.type} skill")
    return env
