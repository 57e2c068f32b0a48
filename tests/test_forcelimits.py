"""A skill's force parameters against the cell's safety limits (controller.forcelimits).

Values written in the cell file and the nets are checked by ``cell validate``
(tests/test_cell_semantics.py); a value computed from a token is known only when its place
starts, so the runtime refuses it there: the action fails with the reason and the arm gets
no command.
"""

from __future__ import annotations

import math
from pathlib import Path

from controller.cellfile import load_cell
from controller.forcelimits import over_limit, skill_limits
from controller.ports import LocalPorts
from controller.runlog import RunLog
from controller.runtime import CellRuntime
from controller.validate import check_loaded
from fastcell import shipped_cell_text

ROOT = Path(__file__).resolve().parents[1]

NET = """\
net: computed_force
uses:
  events: [skill.done, skill.failed]
  actions: [insert]
places:
  press: {tokens: [{f: %s}], action: {name: insert, params: {f_max: "=token.f"}}}
  pressed: {final: pressed}
  refused: {final: refused}
transitions:
  t_done: {in: [press], out: [pressed], on: skill.done}
  t_failed: {in: [press], out: [refused], on: skill.failed}
"""


def cell_with_net(tmp_path: Path, force: float, allow: str | None = None) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    text = shipped_cell_text()
    text = text.replace("nets/pih_insert.yaml", "net.yaml").replace("../models/", f"{ROOT / 'models'}/")
    text = text.replace("roots: [../models]", f"roots: [{ROOT / 'models'}]")
    text = text.replace("bindings: {t1_classified: orientation_dnn, r_classified: centering_dnn}", "")
    if allow is not None:
        text = text.replace("f_max: 25.0}}", f"f_max: 25.0}}, allow_over_limit: '{allow}'}}")
    (tmp_path / "net.yaml").write_text(NET % force)
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def start(path: Path, tmp_path: Path) -> tuple[CellRuntime, LocalPorts, RunLog]:
    cell = load_cell(path)
    models, problems = check_loaded(cell)
    assert problems == [], problems  # a computed value passes validation: only its key is checked
    ports = LocalPorts()
    log = RunLog.create(tmp_path / "runs", cell.spec.cell)
    rt = CellRuntime(cell, models, ports, log)
    rt.start_run(1, 1)
    rt.new_epoch(0.0)
    rt.begin_cycle(0, 0, {})
    return rt, ports, log


def test_limits_are_the_lowest_of_the_sensors_that_see_the_arm() -> None:
    spec = load_cell(ROOT / "cells" / "pih_single_arm.yaml").spec
    assert skill_limits(spec, "arm") == (spec.safety.force_limit_n, spec.safety.torque_limit_nm)
    assert over_limit(spec, "insert", {"f_max": 20.0}) == []
    (over,) = over_limit(spec, "insert", {"f_max": 500.0})
    assert over.key == "f_max" and "500 N is above the cell's force limit 120 N" in over.text
    (nan,) = over_limit(spec, "insert", {"f_max": math.nan})
    assert nan.key == "f_max"
    assert over_limit(spec, "no_such_skill", {"f_max": 500.0}) == []


def test_a_force_computed_from_a_token_above_the_limit_is_refused_when_the_place_starts(tmp_path: Path) -> None:
    rt, ports, log = start(cell_with_net(tmp_path, 500.0), tmp_path)
    try:
        rt.on_clock(0.01)
        (error,) = [e for e in ports.events("error") if e.name == "insert"]
        assert "f_max = 500 N is above the cell's force limit 120 N" in error.data["refused"]
        assert ports.commands == []  # the arm never heard of it
        assert rt.cycle_over  # at the final place "refused"
        assert any(e.name == "t_failed" for e in ports.events("firing"))
    finally:
        rt.close()
        log.close()


def test_a_force_within_the_limit_or_allowed_by_the_cell_starts_the_skill(tmp_path: Path) -> None:
    for force, allow, sub in ((20.0, None, "within"), (500.0, "bench press, arm rated 600 N", "allowed")):
        rt, ports, log = start(cell_with_net(tmp_path / sub, force, allow), tmp_path / sub)
        try:
            rt.on_clock(0.01)
            assert not [e for e in ports.events("error") if e.name == "insert"]
            assert ports.commands, sub  # the insertion began commanding the arm
            assert not any(e.name == "t_failed" for e in ports.events("firing"))
        finally:
            rt.close()
            log.close()
