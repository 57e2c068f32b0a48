"""The monitor's state model and renderer, fed with real bus messages (no terminal, no bus)."""

from __future__ import annotations

import json

import numpy as np

from bus.messages import ActiveSkills, ControllerState, Event, Marking, SkillInfo
from controller.observe.monitor import MonitorModel
from controller.observe.monitor.view import render_text, sparkline


def _fed() -> MonitorModel:
    model = MonitorModel()
    cell = model.cell("c1")
    cell.on_alive("controller", "controller", True)
    cell.on_alive("driver", "sim", True)
    cell.on_state(ControllerState(t=1.0, seq=1, lifecycle="running", net="pih", cycle=2))
    cell.on_marking(Marking(t=1.0, seq=1, places={"s3_lateral": ({"try": 0},), "r.r0": ({},)}))
    cell.on_skills(ActiveSkills(t=1.0, seq=1, skills=(SkillInfo(place="s3_lateral", skill="lateral", started_t=0.5, arm="arm"),)))
    cell.on_event(Event(t=0.9, seq=1, kind="firing", name="t2_oriented", data={"event": "skill.done"}))
    cell.on_event(Event(t=0.95, seq=2, kind="decision", name="t1_classified",
                        data={"classifier": "orientation", "label": 7, "confidence": 0.53}))
    w = np.zeros((10, 6))
    w[:, 2] = 3.0
    cell.on_wrench("wrist", np.linspace(1.0, 1.5, 10), w)
    return model


def test_snapshot_has_the_latest_state_and_elapsed_skill_time() -> None:
    snap = _fed().cell("c1").snapshot()
    assert snap["lifecycle"] == "running" and snap["cycle"] == 2
    assert snap["marking"] == {"s3_lateral": [{"try": 0}], "r.r0": [{}]}
    (sk,) = snap["active_skills"]
    assert sk["skill"] == "lateral" and sk["elapsed_s"] == 1.0  # clock 1.5 from the F/T batch
    assert [e["name"] for e in snap["last_events"]] == ["t2_oriented", "t1_classified"]
    assert snap["decisions"] == [{"t": 0.95, "transition": "t1_classified", "classifier": "orientation",
                                  "label": 7, "confidence": 0.53}]
    assert snap["ft"] == {"wrist": 3.0}
    json.dumps(snap)  # JSON-ready


def test_repeated_event_from_history_overlap_is_kept_once() -> None:
    model = _fed()
    cell = model.cell("c1")
    cell.on_event(Event(t=0.95, seq=2, kind="decision", name="t1_classified",
                        data={"classifier": "orientation", "label": 7, "confidence": 0.53}))
    assert len(cell.snapshot()["last_events"]) == 2
    assert len(cell.snapshot()["decisions"]) == 1


def test_gone_and_back() -> None:
    model = _fed()
    cell = model.cell("c1")
    cell.on_alive("controller", "controller", False)
    assert cell.gone and "GONE" in render_text(model)
    cell.on_alive("controller", "controller", True)
    assert not cell.gone and cell.comebacks == 1
    assert "GONE" not in render_text(model)


def test_view_shows_every_part() -> None:
    text = render_text(_fed(), width=110)
    for part in ("cell c1", "running", "s3_lateral", '{"try":0}', "lateral", "orientation",
                 "fired t2_oriented", "wrist", "0.53"):
        assert part in text, part


def test_waiting_view_and_sparkline() -> None:
    assert "waiting for cell 'x'" in render_text(MonitorModel(), waiting_for="x")
    assert sparkline([0.0, 1.0, 2.0]) == "▁▅█"
    assert sparkline([0.0, 0.0]) == "▁▁"
    assert sparkline([]) == ""
    assert len(sparkline([1.0] * 500, width=60)) == 60
    spike = [0.0] * 400
    spike[201] = 5.0
    assert sparkline(spike, width=40).count("█") == 1  # a one-sample spike survives the buckets


def test_clock_follows_a_restart_but_not_a_slightly_late_message() -> None:
    model = _fed()
    cell = model.cell("c1")
    assert cell.t == 1.5
    cell.on_event(Event(t=1.4, seq=3, kind="log", name="late"))
    assert cell.t == 1.5
    cell.on_state(ControllerState(t=0.02, seq=2, lifecycle="running", net="pih", cycle=3))
    assert cell.t == 0.02  # the next cycle's epoch
