"""Dual-arm insertion judged in the hole part's frame: pushing the compliant hole arm back is no
insertion, for the simulator's ground truth and for the ``insert`` skill with ``relative_to``."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from bus.session import open_session
from controller.cellfile import SkillSpec, load_cell
from controller.controller import Controller
from controller.simproc import sim_config
from sim.arm import Guard
from sim.config import from_dict
from sim.world import CellWorld

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_dual_arm.yaml"
OFF = (0.004, 0.0)  # 4 mm: the peg lands on the part's face, it cannot go in


def test_ground_truth_is_in_the_hole_frame_when_the_hole_arm_is_pushed_back() -> None:
    cell = from_dict(sim_config(load_cell(CELL)))
    w = CellWorld(cell.with_errors(replace(cell.sim.errors, hole_offset_m=OFF)))
    try:
        arm = w.peg_arm
        y0 = arm.reported_pose()[0][1]
        hole0 = np.array(w.hole_frame()[0])
        arm.move_velocity((0.0, 0.02, 0.0, 0.0, 0.0, 0.0), w.time, 1, 6.0, Guard("peg_wrist", fmax=40.0), 0.045)
        while arm.motion.status == "guarded":
            w.step()
        travelled = arm.reported_pose()[0][1] - y0
        pushed = float(np.linalg.norm(np.array(w.hole_frame()[0]) - hole0))
        truth = w.truth()
        # the peg arm went 15 mm past the hole's opening, but only by pushing the part back
        assert travelled > 0.030 + 0.010 and pushed > 0.008
        assert not truth["inserted"] and truth["insertion_depth_m"] < 0.001
        assert truth["contact"] == "chamfer"
    finally:
        w.close()


@pytest.fixture(scope="module")
def dual_endpoint(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    from bus.testing import free_port
    from controller.simproc import SimProcess

    ep = f"tcp/127.0.0.1:{free_port()}"
    sim = SimProcess(CELL, cell_id="pih_dual_arm", endpoint=ep,
                     log_path=tmp_path_factory.mktemp("sim") / "sim.log").start()
    try:
        yield ep
    finally:
        sim.stop()


def _insert(tmp_path: Path, endpoint: str, params: dict) -> dict:
    """Approach with the cell's own skill, then ``insert`` with ``params``; its result."""
    cell = load_cell(CELL)
    approach = cell.spec.skills["approach"]
    cell.spec.skills = {"approach": approach, "insert": SkillSpec(type="insert", arm="peg_arm", params=params)}
    cell.spec.classifiers = {}
    cell.spec.bindings = {}
    net = {"net": "chain", "places": {"p0": {"action": "approach", "tokens": 1}, "p1": {"action": "insert"},
                                      "end": {"final": "success"}, "broken": {"final": "failed"}},
           "transitions": {"t0": {"in": ["p0"], "out": ["p1"], "on": "skill.done"},
                           "t1": {"in": ["p1"], "out": ["end"], "on": "skill.done"},
                           "f0": {"in": ["p0"], "out": ["broken"], "on": "skill.failed"},
                           "f1": {"in": ["p1"], "out": ["broken"], "on": "skill.failed"}}}
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "chain.yaml"
    path.write_text(yaml.safe_dump(net))
    session = open_session({"endpoint": endpoint})
    try:
        with Controller(cell, session, {}, runs_root=tmp_path / "runs", net=path) as ctl:
            assert ctl.wait_for_driver(60)
            ctl.lifecycle.apply("start")
            result = ctl.run_cycle(0, 11, OFF)
    finally:
        session.close()
    assert result.outcome == "success", result
    return next(s for s in result.skills if s["kind"] == "insert" and s["event"] == "done")["data"]


def test_insert_relative_to_the_hole_arm_is_not_fooled_by_pushing_it_back(dual_endpoint: str, tmp_path: Path) -> None:
    base = {"approach": "+y", "depth_m": 0.010, "speed_mps": 0.01, "f_max": 40.0, "timeout_s": 10.0}
    fooled = _insert(tmp_path / "a", dual_endpoint, base)
    assert fooled["inserted"] and fooled["depth_m"] > 0.009  # the peg arm's travel alone: wrong
    judged = _insert(tmp_path / "b", dual_endpoint, {**base, "relative_to": "hole_arm"})
    assert not judged["inserted"] and judged["depth_m"] < 0.002
