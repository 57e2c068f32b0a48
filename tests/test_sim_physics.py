"""The simulated cell's physics, with real pybullet: presses, insertions, errors, determinism."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from controller.cellfile import load_cell as load_cell_file
from controller.simproc import sim_config
from sim.arm import Guard
from sim.config import CellConfig, from_dict
from sim.rotations import qrotate
from sim.world import CellWorld

CELLS = Path(__file__).resolve().parent.parent / "cells"


def load_cell(path: Path) -> CellConfig:
    """The sim's cell as ``cell run`` hands it over: validated by the cell schema, as a dict."""
    return from_dict(sim_config(load_cell_file(path)))


def _cell(name: str = "pih_single_arm", **errors: object) -> CellConfig:
    cell = load_cell(CELLS / f"{name}.yaml")
    return cell.with_errors(replace(cell.sim.errors, **errors)) if errors else cell


@pytest.fixture
def world_factory():
    made: list[CellWorld] = []

    def make(cell: CellConfig) -> CellWorld:
        w = CellWorld(cell)
        made.append(w)
        return w

    yield make
    for w in made:
        w.close()


def _down(w: CellWorld) -> tuple[float, float, float]:
    """The insertion direction (into the hole)."""
    z = qrotate(w.nominal_hole[1], (0.0, 0.0, 1.0))
    return (-z[0], -z[1], -z[2])


def _descend(w: CellWorld, speed: float, fmax: float, seconds: float, sensor: str | None = None) -> str:
    """Guarded move into the hole until ``fmax`` on the peg arm's wrist sensor (or timeout)."""
    arm = w.peg_arm
    d = _down(w)
    name = sensor or next(s.name for s in w.cell.sensors if s.arm == arm.name)
    arm.move_velocity((d[0] * speed, d[1] * speed, d[2] * speed, 0.0, 0.0, 0.0), w.time, 1, seconds, Guard(name, fmax=fmax))
    while arm.motion.status == "guarded":
        w.step()
    return arm.motion.status


def _mean_wrench(w: CellWorld, seconds: float) -> dict[str, np.ndarray]:
    """Average of the published (noisy) samples of every sensor over ``seconds``."""
    w.ft_out.clear()
    w.run(seconds)
    out: dict[str, list[np.ndarray]] = {}
    for name, _, samples in w.ft_out:
        out.setdefault(name, []).append(samples)
    return {k: np.vstack(v).mean(axis=0) for k, v in out.items()}


def test_press_10n_reads_10n_on_both_sensors(world_factory) -> None:
    # 35 mm off target: the whole peg face rests on the flat plate beside the hole
    w = world_factory(_cell(hole_offset_m=(0.035, 0.0)))
    assert _descend(w, 0.02, 2.0, 4.0) == "guard_hit"
    arm = w.peg_arm
    p, q = arm.reported_pose()
    k = 1000.0
    arm.set_gains((2000.0, 2000.0, k, 60.0, 60.0, 60.0), None)
    arm.move_to((p[0], p[1], p[2] - 10.0 / k), q, w.time, 2, duration=0.3)
    w.run(0.8)
    mean = _mean_wrench(w, 0.1)
    # the environment pushes the tool up (-z of the TCP) and the plate down (-z of world)
    assert mean["wrist"][2] == pytest.approx(-10.0, abs=0.5)
    assert mean["fixture"][2] == pytest.approx(-10.0, abs=0.5)
    assert abs(mean["wrist"][0]) < 0.5 and abs(mean["fixture"][1]) < 0.5


def test_zero_offset_inserts_to_full_depth(world_factory) -> None:
    w = world_factory(_cell())
    _descend(w, 0.02, 10.0, 4.0)
    truth = w.truth()
    assert truth["inserted"] and truth["contact"] == "full_insertion"
    assert truth["insertion_depth_m"] == pytest.approx(w.hole_geo.depth, abs=0.001)


def test_4mm_offset_stops_on_the_plate_above_10n(world_factory) -> None:
    w = world_factory(_cell(hole_offset_m=(0.004, 0.0)))
    assert _descend(w, 0.02, 10.0, 4.0) == "guard_hit"
    truth = w.truth()
    assert not truth["inserted"] and truth["insertion_depth_m"] < 0.001
    assert truth["contact"] == "chamfer"
    f = np.linalg.norm(w.sensors["fixture"].clean_now()[:3])
    assert f > 10.0 * 0.8  # the guard tripped on the noisy wrist reading at 10 N
    # the hole is 4 mm off in +x: the peg, aimed at the nominal hole, lands at -4 mm from it
    assert truth["tip_in_hole"][0] == pytest.approx(-0.004, abs=0.0015)


def test_error_position_of_seed_002_moves_the_peg_in_the_hole_plane(world_factory) -> None:
    w = world_factory(_cell(error_position=2, error_radius_m=0.004))  # 90 degrees: peg at +y
    tip = w.truth()["tip_in_hole"]
    assert tip[0] == pytest.approx(0.0, abs=1e-4) and tip[1] == pytest.approx(0.004, abs=1e-4)
    assert w.errors.hole_offset_m == pytest.approx((0.0, -0.004), abs=1e-12)


def test_grasp_errors_show_in_ground_truth(world_factory) -> None:
    w = world_factory(_cell(grasp_offset_m=(0.0, 0.003, 0.0), grasp_angle_offset_rad=(0.05, 0.0, 0.0)))
    peg = w.truth()["peg_pose"]
    arm = w.peg_arm
    # the peg's top-to-tip axis is tilted by 0.05 rad against the TCP z axis
    peg_z = qrotate(peg[3:], (0.0, 0.0, -1.0))
    tcp_z = qrotate(arm.orn, (0.0, 0.0, 1.0))
    assert np.degrees(np.arccos(np.dot(peg_z, tcp_z))) == pytest.approx(np.degrees(0.05), abs=0.2)
    inj = w.errors.injection_fields()
    assert inj["grasp_offset_m"] == (0.0, 0.003, 0.0)


def test_oversize_peg_does_not_go_in(world_factory) -> None:
    w = world_factory(_cell(bad_part="oversize"))
    assert _descend(w, 0.02, 10.0, 4.0) == "guard_hit"
    assert not w.truth()["inserted"]
    assert w.errors.injection_fields()["bad_part"] is True


def test_round_peg_variant_inserts(world_factory) -> None:
    cell = _cell()
    cell = replace(cell, sim=replace(cell.sim, peg=replace(cell.sim.peg, shape="round")))
    w = world_factory(cell)
    _descend(w, 0.02, 10.0, 4.0)
    assert w.truth()["inserted"]


def test_dual_arm_inserts_and_both_wrists_feel_the_bottom(world_factory) -> None:
    w = world_factory(_cell("pih_dual_arm"))
    assert _descend(w, 0.02, 10.0, 4.0) == "guard_hit"
    truth = w.truth()
    assert truth["inserted"]
    mean = _mean_wrench(w, 0.1)
    # both tools are pushed back along their own z: equal and opposite in the world
    assert mean["peg_wrist"][2] < -1.0
    assert mean["hole_wrist"][2] == pytest.approx(mean["peg_wrist"][2], abs=0.5)


def test_same_seed_same_trajectory_other_seed_differs(world_factory) -> None:
    cell = _cell(randomize=replace(load_cell(CELLS / "pih_single_arm.yaml").sim.errors.randomize,
                                   friction=(0.2, 0.4), clearance_m=(0.0002, 0.0005), sensor_bias_force_std=0.3))

    def run(seed: int) -> tuple[np.ndarray, dict]:
        w = world_factory(cell)
        w.reset(seed)
        _descend(w, 0.02, 10.0, 2.5)
        samples = np.vstack([s for name, _, s in w.ft_out if name == "wrist"])
        return samples, w.errors.injection_fields()

    a, ea = run(7)
    b, eb = run(7)
    c, ec = run(8)
    assert ea == eb and ea != ec
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_reset_in_the_same_process_restores_the_start(world_factory) -> None:
    w = world_factory(_cell())
    start = w.peg_arm.reported_pose()
    _descend(w, 0.02, 10.0, 1.0)
    w.reset(3)
    assert w.time == 0.0
    assert np.allclose(w.peg_arm.reported_pose()[0], start[0], atol=1e-4)
    assert w.truth()["contact"] == "none"


def test_gripper_open_releases_the_peg_and_close_grasps_it_again(world_factory) -> None:
    w = world_factory(_cell())
    assert w.gripper("arm", close=False) == "opened"
    assert not w.holding("arm")
    w.run(0.05)
    assert w.gripper("arm", close=True) == "grasped"
    assert w.holding("arm")


def test_guarded_move_whose_condition_already_holds_does_not_move(world_factory) -> None:
    w = world_factory(_cell(hole_offset_m=(0.035, 0.0)))
    assert _descend(w, 0.02, 8.0, 4.0) == "guard_hit"  # pressing ~8 N on the plate
    arm = w.peg_arm
    before = arm.sp_pos
    arm.move_velocity((0.0, 0.0, -0.01, 0.0, 0.0, 0.0), w.time, 9, 1.0, Guard("wrist", fmax=2.0),
                      force_now=w.sensors["wrist"].last_force_norm())
    assert arm.motion.status == "guard_hit" and arm.motion.command_id == 9
    w.run(0.1)
    assert arm.sp_pos == before


def test_runtime_overrides_replace_drawn_values_without_shifting_the_stream() -> None:
    from sim.injection import resolve

    cell = _cell(randomize=replace(load_cell(CELLS / "pih_single_arm.yaml").sim.errors.randomize, friction=(0.1, 0.9)))
    drawn = resolve(cell, cell.sim.errors, 5)
    over = resolve(cell, cell.sim.errors, 5, {"bad_part": True, "hole_offset_m": (0.002, -0.001)})
    assert over.bad_part == "oversize" and over.hole_offset_m == (0.002, -0.001)
    assert over.friction == drawn.friction  # the draws did not move
    with pytest.raises(ValueError, match=r"sensor_bias\.nope"):
        resolve(cell, cell.sim.errors, 5, {"sensor_bias": {"nope": (0.0,) * 6}})
