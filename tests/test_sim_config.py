"""The cell file's hardware: block: both cells load, bad values are located one-line errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim.config import load_cell
from sim.yamlload import SimConfigError

CELLS = Path(__file__).resolve().parent.parent / "cells"


def test_both_cells_load() -> None:
    single = load_cell(CELLS / "pih_single_arm.yaml")
    dual = load_cell(CELLS / "pih_dual_arm.yaml")
    assert [a.name for a in single.arms] == ["arm"] and {s.name for s in single.sensors} == {"wrist", "fixture"}
    assert [a.holds for a in dual.arms] == ["peg", "hole_part"] and all(s.arm for s in dual.sensors)
    assert single.sim.timestep == 0.001 and single.sim.noise.force_std == pytest.approx(0.4)


def _write(tmp_path: Path, old: str, new: str) -> Path:
    text = (CELLS / "pih_single_arm.yaml").read_text(encoding="utf-8")
    assert old in text
    p = tmp_path / "cell.yaml"
    p.write_text(text.replace(old, new), encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("size: 0.030, length", "size: 0.5, length", "hardware.sim.peg.size"),
        ("clearance: 0.0004", "clearance: -1", "hardware.sim.hole.clearance"),
        ("timestep: 0.001 ", "timestep: fast ", "hardware.sim.timestep"),
        ("bad_part: none ", "bad_part: broken ", "hardware.sim.errors.bad_part"),
        ("hole_offset_m: [0.0, 0.0]", "hole_offset_m: [0.0]", "hardware.sim.errors.hole_offset_m"),
        ("    seed: 0\n", "    seed: 0\n    sede: 1\n", "hardware.sim.sede: unknown key"),
        ("z_axis: [0, 0, -1]", "z_axis: [0, 0, -2]", "hardware.arms[0].home.z_axis"),
    ],
)
def test_bad_values_name_file_line_and_key(tmp_path: Path, old: str, new: str, where: str) -> None:
    path = _write(tmp_path, old, new)
    with pytest.raises(SimConfigError) as err:
        load_cell(path)
    msg = str(err.value)
    assert "\n" not in msg and where in msg and msg.startswith(f"{path}:")
    line = int(msg.split(":")[1])
    key = where.split(":")[0].split(".")[-1]
    assert f"{key}:" in path.read_text().splitlines()[line - 1]


def test_grasp_angle_is_read_in_degrees(tmp_path: Path) -> None:
    path = _write(tmp_path, "grasp_angle_offset_deg: [0.0, 0.0, 0.0]", "grasp_angle_offset_deg: [3.0, 0.0, 0.0]")
    assert load_cell(path).sim.errors.grasp_angle_offset_rad[0] == pytest.approx(math.radians(3.0))


def test_not_yaml_and_missing_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.yaml"
    bad.write_text("hardware: [\n", encoding="utf-8")
    with pytest.raises(SimConfigError, match="invalid YAML"):
        load_cell(bad)
    with pytest.raises(SimConfigError, match="cannot read"):
        load_cell(tmp_path / "missing.yaml")
    dup = tmp_path / "d.yaml"
    dup.write_text("hardware: {}\nhardware: {}\n", encoding="utf-8")
    with pytest.raises(SimConfigError, match="duplicate key"):
        load_cell(dup)
