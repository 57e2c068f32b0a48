"""The cell file's shape checks: every problem located as FILE:LINE:COL."""

from __future__ import annotations

from pathlib import Path

import pytest

from controller.cellfile import CellError, is_cell_file, load_cell
from controller.yamlpos import YamlError, loads_located

GOOD = """\
cell: c1
hardware:
  arms:
    - name: arm
  ft_sensors:
    - {name: wrist, mount: arm}
skills:
  approach: {type: move_max, params: {f_max: 10}}
nets:
  main: net.yaml
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def test_good_cell_loads(tmp_path: Path) -> None:
    cell = load_cell(write(tmp_path, GOOD))
    assert cell.spec.cell == "c1"
    assert cell.spec.wrist_sensor("arm") == "wrist"
    assert cell.spec.run.cycles == 1
    assert cell.where("skills", "approach", "params", "f_max").endswith(":8:46")
    assert is_cell_file(cell.path)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (GOOD.replace("main: net.yaml", "main: net.yaml\n  extra: 1"), 11, "nets.extra: unknown key"),
        (GOOD.replace("cell: c1", "cell: c1\nrun: {cycles: zero}"), 2, "run.cycles"),
        (GOOD.replace("nets:\n  main: net.yaml\n", ""), 1, "nets: required key is missing"),
        (GOOD.replace("cell: c1", "cell: 'bad name'"), 1, "cell:"),
        (GOOD.replace("  arms:\n    - name: arm\n", "  arms: []\n"), 3, "hardware.arms"),
    ],
)
def test_shape_problems_are_located(tmp_path: Path, text: str, line: int, words: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(CellError) as err:
        load_cell(path)
    first = err.value.problems[0]
    assert first.startswith(f"{path}:{line}:"), first
    assert words in first


def test_duplicate_keys_and_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(CellError, match=r":2:1: duplicate key 'cell'"):
        load_cell(write(tmp_path, "cell: a\ncell: b\n"))
    with pytest.raises(CellError, match=r"cell.yaml:\d+:\d+:"):
        load_cell(write(tmp_path, "cell: [unclosed\n"))
    with pytest.raises(CellError, match="cannot read"):
        load_cell(tmp_path / "missing.yaml")


def test_yaml_keys_stay_strings() -> None:
    located = loads_located("on: 1\nyes: 2\n")
    assert located.data == {"on": 1, "yes": 2}


def test_unsafe_tags_are_refused() -> None:
    with pytest.raises(YamlError, match="1:"):
        loads_located("x: !!python/object/apply:os.system ['true']\n")
