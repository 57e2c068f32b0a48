"""Seed 001's learning loop in the shipped single-arm cell (``cell run --learning``), against
the simulator: a failure is demonstrated once and solved from the store afterwards; a stored
strategy that does not solve it is counted as failed, rolled back and demonstrated again."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from controller import runner
from fastcell import fast_cell
from skills.learning.store import SqliteStore, Strategy

pytestmark = pytest.mark.slow


def _learning_cell(tmp_path: Path, cycles: int) -> tuple[Path, str, Path]:
    """The fast copy of the shipped cell, every cycle's hole 4 mm off along +x."""
    path, endpoint = fast_cell(tmp_path, cycles=cycles)
    text = path.read_text()
    text, n = re.subn(r"(?m)^  errors: \{pattern: ring.*$", "  errors: {pattern: fixed, offset_m: [0.004, 0.0]}", text)
    assert n == 1
    path.write_text(text)
    return path, endpoint, path.parent / "strategies" / "pih_single_arm.sqlite"


def _run(path: Path, endpoint: str, runs: Path) -> runner.RunSummary:
    cell = runner.with_learning(runner.load(path))
    with runner.CellRun(cell, endpoint=endpoint, runs_root=runs, record=False) as run:
        return run.run()


def _kinds(result: runner.CycleResult) -> list[str]:
    return [f"{s['kind']}:{s['event']}" for s in result.skills if s["place"].startswith("l")]


def test_a_failure_is_demonstrated_once_then_solved_from_the_store(tmp_path: Path) -> None:
    path, endpoint, store = _learning_cell(tmp_path, cycles=3)
    summary = _run(path, endpoint, tmp_path / "runs")
    assert summary.ended == "completed" and summary.success_ratio == 1.0, summary.to_dict()
    first, *later = summary.results
    # the first failure: nothing stored, so the simulated operator demonstrates it
    assert _kinds(first) == ["recall_strategy:done", "demonstration:done", "insert:done"]
    for r in later:  # the same failure again: generalised from the store, no demonstration
        assert _kinds(r) == ["recall_strategy:done", "insert:done", "strategy_outcome:done"], _kinds(r)
        recall = next(s for s in r.skills if s["kind"] == "recall_strategy")
        assert recall["data"]["found"] and len(recall["data"]["strategies"]) == 1
    assert summary.to_dict()["demonstrations"] == 1 and summary.to_dict()["strategies_used"] == 2
    assert summary.to_dict()["autonomy"] == pytest.approx(2 / 3, abs=1e-4)
    assert summary.to_dict()["learning_episodes"] == 3 and summary.to_dict()["failures"] == {}
    with SqliteStore(store, create=False) as s:
        (info,) = s.list()
        assert (info.cell, info.task, info.successes, info.failures) == ("pih_single_arm", "insert", 2, 0)
        assert info.context.shape == (12,)  # wrist and fixture, in the cell's order
        strategy = s.get(info.id)
        # recorded from the arm state at 100 Hz: it lifts, moves the 4 mm across, comes down
        assert strategy.demo is not None and np.allclose(np.diff(strategy.demo.times), 0.01)
        moved = strategy.demo.positions[-1] - strategy.demo.positions[0]
        assert abs(moved[0] - 0.004) < 0.001 and abs(moved[1]) < 0.001, moved


def test_a_strategy_that_fails_is_counted_rolled_back_and_demonstrated_again(tmp_path: Path) -> None:
    path, endpoint, store = _learning_cell(tmp_path, cycles=1)
    _run(path, endpoint, tmp_path / "runs")
    # put a wrong strategy (the -x correction) at the context the +x failure was taught with
    with SqliteStore(store, create=False) as s:
        (good,) = s.export()
        wrong_demo = type(good.demo)(times=good.demo.times, positions=good.demo.positions * [-1.0, 1.0, 1.0],
                                     quaternions=good.demo.quaternions)
        wrong = Strategy.new(cell=good.cell, task=good.task, context=good.context, labels=[], dmp=good.dmp,
                             demo=wrong_demo)
        s.delete(good.id)
        s.add(wrong)
    (r,) = _run(path, endpoint, tmp_path / "runs2").results
    assert r.success, r.reason
    assert _kinds(r) == ["recall_strategy:done", "insert:done", "strategy_outcome:done", "retract:done",
                         "move_to:done", "move_max:done", "demonstration:done", "insert:done"], _kinds(r)
    with SqliteStore(store, create=False) as s:
        counts = {i.id: (i.successes, i.failures) for i in s.list()}
    assert counts.pop(wrong.id) == (0, 1) and list(counts.values()) == [(0, 0)]  # and the new demonstration
