"""The generated hole parts in real pybullet: no flat at the chamfer's foot, round and square."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pybullet as pb
import pytest

from controller.cellfile import load_cell
from controller.simproc import sim_config
from sim.arm import Guard
from sim.config import CellConfig, from_dict
from sim.rotations import qrotate
from sim.world import CellWorld

CELLS = Path(__file__).resolve().parent.parent / "cells"


def _cell(name: str, offset: tuple[float, float], **peg: object) -> CellConfig:
    cell = from_dict(sim_config(load_cell(CELLS / f"{name}.yaml")))
    if peg:
        cell = replace(cell, sim=replace(cell.sim, peg=replace(cell.sim.peg, **peg)))
    return cell.with_errors(replace(cell.sim.errors, hole_offset_m=offset))


def _descend(w: CellWorld, fmax: float = 10.0) -> str:
    z = qrotate(w.nominal_hole[1], (0.0, 0.0, 1.0))
    v = 0.02
    arm = w.peg_arm
    wrist = next(s.name for s in w.cell.sensors if s.arm == arm.name)
    arm.move_velocity((-z[0] * v, -z[1] * v, -z[2] * v, 0.0, 0.0, 0.0), w.time, 1, 4.0, Guard(wrist, fmax=fmax))
    while arm.motion.status == "guarded":
        w.step()
    w.run(0.3)
    return arm.motion.status


@pytest.mark.parametrize(("name", "offset"), [
    ("pih_single_arm", (0.0005, 0.0)),
    ("pih_single_arm", (0.00035, -0.00035)),  # 0.5 mm off along the diagonal
    ("pih_dual_arm", (0.0, 0.0005)),
])
def test_a_peg_half_a_millimetre_off_centre_slides_over_the_chamfer_foot_and_in(name: str, offset: tuple[float, float]) -> None:
    w = CellWorld(_cell(name, offset))
    try:
        _descend(w)
        truth = w.truth()
        assert truth["inserted"], (truth["contact"], truth["insertion_depth_m"])
    finally:
        w.close()


def test_the_chamfer_surface_is_where_it_is_drawn() -> None:
    """Probe the part with a small sphere down the chamfer to the wall: every probe touches the
    surface it should (within 0.15 mm), so no flat and no step anywhere along the foot."""
    w = CellWorld(_cell("pih_single_arm", (0.0, 0.0)))
    try:
        c = w.c
        g = w.hole_geo
        top = w.cell.sim.hole_part.position[2] + g.thickness
        a, ch = g.half_opening, g.chamfer
        r = 0.0002
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, physicsClientId=c)
        probe = pb.createMultiBody(0, shape, basePosition=(0, 0, 1), physicsClientId=c)
        # the ideal surface along x at y = 0: the slope from (a + ch, top) to (a, top - ch), then the wall
        for depth in [i * 0.0001 for i in range(0, 31)]:
            z = top - depth
            x_surface = a + max(0.0, ch - depth)
            # a probe centred r away from the ideal surface along its normal just touches it
            if depth < ch:
                px, pz = x_surface - r * 0.7071, z + r * 0.7071
            else:
                px, pz = a - r, z
            pb.resetBasePositionAndOrientation(probe, (px, 0.0, pz), (0, 0, 0, 1), physicsClientId=c)
            pts = pb.getClosestPoints(probe, w.part_body, 0.002, linkIndexB=w.part_link, physicsClientId=c)
            gap = min(p[8] for p in pts) if pts else 1.0
            assert abs(gap) < 0.00015, (depth, gap)
    finally:
        w.close()


@pytest.mark.parametrize("shape", ["square", "round"])
@pytest.mark.parametrize("clearance", [0.00011, 0.00017])  # seed 004's tight and loose pegs
def test_square_and_round_pegs_insert_at_seed_004s_tight_and_loose_clearances(shape: str, clearance: float) -> None:
    cell = _cell("pih_single_arm", (0.0003, 0.0), shape=shape)
    cell = replace(cell, sim=replace(cell.sim, hole=replace(cell.sim.hole, clearance=clearance)))
    w = CellWorld(cell)
    try:
        assert w.hole_geo.half_opening == pytest.approx((0.03 + clearance) / 2)
        _descend(w)
        assert w.truth()["inserted"]
    finally:
        w.close()


def _ring(offset: tuple[float, float], bad_part: str = "none") -> CellWorld:
    cell = from_dict(sim_config(load_cell(CELLS / "ring_insertion.yaml")))
    return CellWorld(cell.with_errors(replace(cell.sim.errors, hole_offset_m=offset, bad_part=bad_part)))


@pytest.mark.parametrize(("offset", "bad_part", "depth_mm"), [
    ((0.0, 0.0), "none", 20.0),     # body in the slot, both lugs in their notches: seated
    ((0.0, 0.0), "bent", 12.5),     # one lug twisted out of line: on the rim, the notch depth proud
    ((0.002, 0.0), "none", None),   # off target: the body on the chamfer, not in
])
def test_the_ring_seats_only_with_both_lugs_in_their_notches(offset: tuple[float, float], bad_part: str,
                                                              depth_mm: float | None) -> None:
    w = _ring(offset, bad_part)
    try:
        assert 2000 * w.hole_geo.half_opening == pytest.approx(30.4)
        _descend(w)
        t = w.truth()
        assert t["inserted"] == (depth_mm == 20.0), t
        if depth_mm is not None:
            assert 1000 * t["insertion_depth_m"] == pytest.approx(depth_mm, abs=0.3)
        else:
            assert 1000 * t["insertion_depth_m"] < 10.0
    finally:
        w.close()


def test_a_ring_turned_a_quarter_lands_its_lugs_on_the_rim(tmp_path: Path) -> None:
    """The notches, not the body, stop a ring whose lugs are out of line: built parts dropped
    into the slot under gravity, the ring turned 90 degrees about its axis or not."""
    from sim.config import HoleConfig, HolePartConfig
    from sim.parts import build_hole_part, build_peg, notched_sectors

    cell = from_dict(sim_config(load_cell(CELLS / "ring_insertion.yaml")))
    peg, hole = cell.sim.peg, cell.sim.hole
    assert isinstance(hole, HoleConfig) and peg.lugs is not None
    assert notched_sectors(32, 0.0152, peg.lugs) == {7, 8, 9, 23, 24, 25}  # 3 sectors at +y and at -y
    part = HolePartConfig(mount="fixture", size=(0.16, 0.16), thickness=0.03, mass=2.0, position=(0, 0, -0.03), standoff=0.0)
    g = build_hole_part(tmp_path, part, hole, "ring", peg.size, hole.clearance, True, peg.lugs)
    r = build_peg(tmp_path, peg, "none", 0.0)
    depths = {}
    for yaw in (90.0, 0.0):
        c = pb.connect(pb.DIRECT)
        try:
            pb.setGravity(0, 0, -9.81, physicsClientId=c)
            pb.loadURDF(str(g.urdf), (0, 0, -0.03), useFixedBase=True, physicsClientId=c)
            q = pb.getQuaternionFromEuler((0, 0, yaw * 3.141592653589793 / 180))
            body = pb.loadURDF(str(r.urdf), (0, 0, 0.03), q, flags=pb.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=c)
            for _ in range(2000):
                pb.stepSimulation(physicsClientId=c)
            z = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0][2] - peg.length / 2
            depths[yaw] = -1000 * z
        finally:
            pb.disconnect(c)
    assert depths[90.0] == pytest.approx(20.0, abs=0.2) and depths[0.0] == pytest.approx(12.5, abs=0.2), depths
