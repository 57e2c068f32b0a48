"""Seed 001's loop where seed 002's recovery gives up (issue 16: "it plugs into the PiH cells
where S8 gives up"): the dual-arm cell's ``nets.learning``, ``nets/pih_insert_learn.yaml``, is
the shipped sequence whose S8 hands a failure it cannot center to the learning subnet; against
the simulator, under the ``realistic`` profile (S8 gives up in 2 of its first 10 cycles with the
centering steps cut to 0.01 mm, 2026-12-25).

Cycle 1's failure, the first time: S8 tries its six centering steps and gives up, nothing is
stored, the simulated operator demonstrates the correction across the insertion axis (x and z:
this cell inserts along +y) and the peg goes in. The same failure again: solved from the store.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from bus.testing import free_port
from controller import runner

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _cell(tmp_path: Path) -> Path:
    """The dual-arm cell in ``tmp_path/cells`` (its nets and models beside it, as in the
    repository), its centering steps 0.01 mm: S8 cannot center, it gives up."""
    cells = tmp_path / "cells"
    shutil.copytree(ROOT / "cells" / "nets", cells / "nets")
    shutil.copytree(ROOT / "models" / "pih_dual_arm", tmp_path / "models" / "pih_dual_arm")
    text = (ROOT / "cells" / "pih_dual_arm.yaml").read_text()
    old = 'center_step: {type: center, arm: peg_arm, params: {approach: "+y", step_m: 0.0005,'
    assert old in text
    path = cells / "pih_dual_arm.yaml"
    path.write_text(text.replace(old, old.replace("0.0005", "0.00001")))
    return path


def test_what_s8_gives_up_on_is_demonstrated_once_then_solved_from_the_store(tmp_path: Path) -> None:
    cell = runner.with_learning(runner.with_profile(runner.load(_cell(tmp_path)), "realistic"))
    with runner.CellRun(cell, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs", record=False) as run:
        taught = run.cycle(1, 1, reason="test")
        again = run.cycle(1, 1, reason="test")
    for r in (taught, again):
        kinds = [s["kind"] for s in r.skills]
        assert kinds.count("center") == 6, kinds  # S8 tried its six centering steps and gave up
        assert r.success and r.truth["inserted"], r.reason
    loop = [[s["kind"] for s in r.skills if s["event"] == "done" and s["place"].startswith("l")] for r in (taught, again)]
    assert loop[0] == ["recall_strategy", "demonstration", "insert"], loop
    assert loop[1] == ["recall_strategy", "insert", "strategy_outcome"], loop
    demo = next(s for s in taught.skills if s["kind"] == "demonstration")
    dx, dy, dz = demo["data"]["correction_m"]
    assert dy == pytest.approx(0.0, abs=1e-9) and abs(dx) + abs(dz) > 0.001, demo["data"]  # across +y only
    assert (tmp_path / "cells" / "strategies" / "pih_dual_arm.sqlite").is_file()
