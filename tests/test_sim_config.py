"""The simulated cell's configuration: the cell schema checks ``hardware.sim`` (located errors),
the controller hands the sim the validated block as JSON, and the sim builds its dataclasses
from that dict (one-line errors naming the key)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from bus.testing import free_port
from controller.cellfile import CellError, load_cell
from controller.simproc import CONFIG_FORMAT, sim_config
from sim.config import FORMAT, SimConfigError, from_dict, load_config

ROOT = Path(__file__).resolve().parent.parent
CELLS = ROOT / "cells"


def _config(name: str = "pih_single_arm") -> dict:
    return sim_config(load_cell(CELLS / f"{name}.yaml"))


def test_both_cells_build_from_the_validated_block() -> None:
    single, dual = from_dict(_config()), from_dict(_config("pih_dual_arm"))
    assert single.name == "pih_single_arm" and single.path == CELLS / "pih_single_arm.yaml"
    assert [a.name for a in single.arms] == ["arm"] and {s.name for s in single.sensors} == {"wrist", "fixture"}
    assert [a.holds for a in dual.arms] == ["peg", "hole_part"] and all(s.arm for s in dual.sensors)
    assert single.sim.timestep == 0.001 and single.sim.noise.force_std == pytest.approx(0.4)
    # defaults the file leaves out come from the schema, not from the sim
    assert single.sim.hole_part.standoff == 0.01 and single.sim.gravity == 9.81
    assert CONFIG_FORMAT == FORMAT


def test_the_config_is_plain_json_and_loads_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "sim.json"
    path.write_text(json.dumps(_config()))
    assert load_config(path) == from_dict(_config())


def _write(tmp_path: Path, old: str, new: str) -> Path:
    text = (CELLS / "pih_single_arm.yaml").read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "cell.yaml"
    p.write_text(text.replace(old, new), encoding="utf-8")
    return p


def _located(path: Path, where: str) -> tuple[str, str]:
    """Load the broken cell ``path``: the first problem naming ``where`` and its line number."""
    with pytest.raises(CellError) as err:
        load_cell(path)
    hits = [p for p in err.value.problems if where in p]
    assert hits, err.value.problems
    file, line, col, _ = hits[0].split(":", 3)
    assert file == str(path) and line.isdigit() and col.isdigit()
    return hits[0], line


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("size: 0.030, length", "size: 0.5, length", "hardware.sim.peg.size: Input should be less than or equal to 0.08"),
        ("clearance: 0.0004", "clearance: -1", "hardware.sim.hole.clearance"),
        ("timestep: 0.001 ", "timestep: fast ", "hardware.sim.timestep: Input should be a valid number"),
        ("timestep: 0.001 ", "timestep: 0 ", "hardware.sim.timestep: Input should be greater than or equal to 0.0001"),
        ("timestep: 0.001 ", "timestep: .nan ", "hardware.sim.timestep"),
        ("solver_iterations: 10 ", "solver_iterations: true ", "hardware.sim.solver_iterations"),
        ("bad_part: none ", "bad_part: broken ", "hardware.sim.errors.bad_part"),
        ("hole_offset_m: [0.0, 0.0]", "hole_offset_m: [0.0]", "hardware.sim.errors.hole_offset_m"),
        ("    seed: 0\n", "    seed: 0\n    sede: 1\n", "hardware.sim.sede: unknown key"),
        ("z_axis: [0, 0, -1]", "z_axis: [0, 0, -2]", "hardware.arms[0].home.z_axis[2]: Input should be greater than or equal to -1"),
        ("z_axis: [0, 0, -1]", "z_axis: [0, 0, -0.5]", "hardware.arms[0].home.z_axis: Value error, must be a unit vector"),
        ("randomize: {}", "randomize: {friction: [0.4, 0.2]}", "range must be [low, high]"),
        ("grasp_from_top: 0.015", "grasp_from_top: 0.07", "hardware.sim.peg.grasp_from_top: must be less than the peg length"),
        ("depth: 0.020", "depth: 0.029", "hardware.sim.hole.depth: must leave a 2 mm floor"),
        ("hole_part: {mount: fixture", "hole_part: {mount: arm2", "hardware.sim.hole_part.mount: must be 'fixture' or an arm name"),
        ("holds: peg", "holds: hole_part", "hardware.arms: exactly one arm must hold the peg"),
        ("x_axis: [1, 0, 0]", "x_axis: [0, 0, 1]", "hardware.arms[0].home.x_axis: must be orthogonal to z_axis"),
        ("base_yaw_deg: 0", "base_yaw: 0", "hardware.arms[0].base_yaw: unknown key"),
        ("    eye: [0.30, 0.25, 0.29]\n", "", "hardware.camera.eye: required key is missing"),
    ],
)
def test_bad_sim_blocks_fail_in_the_schema_with_positions(tmp_path: Path, old: str, new: str, where: str) -> None:
    path = _write(tmp_path, old, new)
    hit, line = _located(path, where)
    key = where.split(":")[0].split(".")[-1].split("]")[-1].lstrip(".")
    written = path.read_text().splitlines()[int(line) - 1]
    assert f"{key}:" in written or new.strip() == "", (hit, written)


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("shape: ring", "shape: round", "hardware.sim.peg: Value error, lugs: only a ring has lugs"),
        ("      lugs: {width: 0.006, reach: 0.003, height: 0.005, from_tip: 0.0125}\n", "",
         "hardware.sim.peg: Value error, a ring needs its lugs"),
        ("notch_depth: 0.008", "notch_depth: 0.0", "hardware.sim.hole.notch_depth: a ring's notches"),
        ("from_tip: 0.0125", "from_tip: 0.011", "hardware.sim.peg.lugs.from_tip: must be above the notches' floor"),
        ("height: 0.005", "height: 0.025", "hardware.sim.peg.lugs.height: the lugs must end below the grasp"),
    ],
)
def test_a_bad_ring_fails_in_the_schema_with_positions(tmp_path: Path, old: str, new: str, where: str) -> None:
    text = (CELLS / "ring_insertion.yaml").read_text()
    assert old in text
    path = tmp_path / "ring_insertion.yaml"
    path.write_text(text.replace(old, new))
    _located(path, where)


def test_grasp_angle_is_handed_over_in_degrees_and_built_in_radians(tmp_path: Path) -> None:
    path = _write(tmp_path, "grasp_angle_offset_deg: [0.0, 0.0, 0.0]", "grasp_angle_offset_deg: [3.0, 0.0, 0.0]")
    config = sim_config(load_cell(path))
    assert config["hardware"]["sim"]["errors"]["grasp_angle_offset_deg"] == [3.0, 0.0, 0.0]
    assert from_dict(config).sim.errors.grasp_angle_offset_rad[0] == pytest.approx(math.radians(3.0))


def test_an_explicit_listen_endpoint_replaces_only_listen() -> None:
    config = sim_config(load_cell(CELLS / "pih_single_arm.yaml"), cell_id="c9", listen="tcp/127.0.0.1:9")
    assert config["bus"] == {"endpoint": "tcp/127.0.0.1:7447", "listen": ["tcp/127.0.0.1:9"]}
    assert config["cell_id"] == "c9"


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda c: c["hardware"]["sim"]["peg"].pop("size"), "hardware.sim.peg.size: missing"),
        (lambda c: c["hardware"]["sim"].update(timestep="fast"), "hardware.sim.timestep: must be a finite number"),
        (lambda c: c["hardware"]["sim"].update(timestep=-0.001), "hardware.sim.timestep: must be positive"),
        (lambda c: c["hardware"]["arms"][0].update(holds="cup"), "hardware.arms[0].holds: must be one of peg, hole_part"),
        (lambda c: c["hardware"]["ft_sensors"][0].update(mount="arm7"), "hardware.ft_sensors[0].mount"),
        (lambda c: c.update(format="petricell.sim/0"), "format: must be 'petricell.sim/1'"),
    ],
)
def test_the_sim_checks_its_dict_lightly(edit, words: str) -> None:
    config = _config()
    edit(config)
    with pytest.raises(SimConfigError) as err:
        from_dict(config, "cfg.json")
    assert str(err.value).startswith("cfg.json: ") and words in str(err.value)


def _sim(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sim", *args], cwd=ROOT, input=stdin,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", "invalid JSON at line 1"),
        ('{"format": "petricell.sim/1", "cell": "x"}', "hardware: missing"),
        ("[1, 2]", "(top level): must be a mapping"),
    ],
)
def test_a_bad_json_config_is_one_line_and_status_2(tmp_path: Path, content: str, words: str) -> None:
    path = tmp_path / "sim.json"
    path.write_text(content)
    p = _sim("--config", str(path))
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [p.stderr.strip()]
    assert p.stderr.startswith(f"sim: error: {path}: ") and words in p.stderr, p.stderr


def test_a_missing_config_and_a_cell_file_are_one_line_errors(tmp_path: Path) -> None:
    p = _sim("--config", str(tmp_path / "none.json"))
    assert p.returncode == 2 and "cannot read" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = _sim(str(CELLS / "pih_single_arm.yaml"))  # the sim reads no YAML: cell sim does
    assert p.returncode == 2 and p.stderr.startswith("sim: error: ") and len(p.stderr.strip().splitlines()) == 1


def test_listen_keeps_the_rest_of_the_bus_block() -> None:
    # the sim used to drop bus: whenever --listen was given; a Zenoh setting it must apply
    # (here one Zenoh refuses) shows the block is still there
    config = _config()
    config["bus"]["zenoh"] = {"no_such_section/key": 1}
    p = _sim("--config", "-", "--listen", f"tcp/127.0.0.1:{free_port()}", stdin=json.dumps(config))
    assert p.returncode == 2
    assert "bus.zenoh.no_such_section/key" in p.stderr, p.stderr
