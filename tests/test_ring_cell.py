"""Seed 000's ring cell (issue 15), against the real simulator and its camera.

``cells/ring_insertion.yaml``: down to 10 N, ``observe``, then the shipped ``pct`` forest (the
ring's hierarchy: none / bad_part / x, y -> ...) names the outcome; an offset is corrected, a
bent ring (the sim's bad part: a lug twisted out of line) goes to the bin, and the cycle of a
bad part succeeds only when the net rejects it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bus.testing import free_port
from classifiers import load
from controller.runner import CellRun

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "ring_insertion.yaml"

pytestmark = pytest.mark.slow


def test_the_ring_cell_corrects_an_offset_and_rejects_a_bent_ring(tmp_path: Path) -> None:
    with CellRun(CELL, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs", record=False) as run:
        shifted = run.cycle(0, 0, (0.0, 0.003), reason="test")
        bent = run.cycle(1, 1, (0.0, 0.0), bad_part=True, reason="test")
        run_dir = run.run_dir
    evs = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    decisions = {e["cycle"]: e["label"] for e in reversed([e for e in evs if e["type"] == "decision"])}
    # the slot 3 mm toward +y: named (the size within a millimetre), corrected, in
    assert decisions[0].startswith("y/y+/"), decisions
    assert shifted.success and shifted.truth["inserted"] and shifted.outcome == "success", shifted.reason
    # the bent ring: named bad_part, lifted, over the bin, let go; that is the cycle's success
    assert decisions[1] == "bad_part", decisions
    assert bent.outcome == "rejected" and bent.success and not bent.truth["inserted"], bent.reason
    released = next(s for s in bent.skills if s["name"] == "release")
    assert released["event"] == "done"
    moved = next(s for s in bent.skills if s["name"] == "to_bin")
    assert moved["event"] == "done"


def test_the_shipped_ring_forests_know_the_bad_part() -> None:
    for name in ("pct_context", "pct_context_ft"):
        model = load(ROOT / "models" / "ring_insertion" / name)
        assert {"none", "bad_part", "x/x+/10", "y/y-/1"} <= set(model.hierarchy)


def _copy_of_the_cell(tmp_path: Path) -> Path:
    """The ring cell in ``tmp_path`` (its learning store is made beside it), every path it
    names made absolute."""
    text = CELL.read_text()
    for rel in ("nets/ring_context.yaml", "nets/ring_learn.yaml"):
        text = text.replace(rel, str(ROOT / "cells" / rel))
    text = text.replace("../models/", str(ROOT / "models") + "/")
    text = text.replace("roots: [../models]", f"roots: [{ROOT / 'models'}, {ROOT / 'cells' / 'nets'}]")
    path = tmp_path / "ring_insertion.yaml"
    path.write_text(text)
    return path


def test_the_ring_learns_where_it_jams_and_still_rejects_a_bent_ring(tmp_path: Path) -> None:
    """``cell run --learning`` (nets/ring_learn.yaml): the slot 3 mm off jams the insertion;
    the first time the simulated operator demonstrates, the second time the stored strategy
    solves it; a bent ring goes to the bin without a demonstration."""
    from controller import runner

    cell = runner.with_learning(runner.load(_copy_of_the_cell(tmp_path)))
    with CellRun(cell, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs", record=False) as run:
        taught = run.cycle(0, 0, (0.003, 0.0), reason="test")
        reused = run.cycle(1, 1, (0.003, 0.0), reason="test")
        bent = run.cycle(2, 2, (0.0, 0.0), bad_part=True, reason="test")
    kinds = [[s["kind"] for s in r.skills if s["event"] == "done"] for r in (taught, reused, bent)]
    assert taught.success and "demonstration" in kinds[0], (taught.reason, kinds[0])
    assert reused.success and "demonstration" not in kinds[1] and "strategy_outcome" in kinds[1], kinds[1]
    recall = next(s for s in reused.skills if s["kind"] == "recall_strategy")
    assert recall["data"]["found"], recall
    assert bent.outcome == "rejected" and bent.success and "recall_strategy" not in kinds[2], kinds[2]
    assert (tmp_path / "strategies" / "ring_insertion.sqlite").is_file()
