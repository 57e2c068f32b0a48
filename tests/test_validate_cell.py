"""``cell validate`` on whole cells: the shipped ones are clean, broken ones are located."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import petri
from controller.validate import check_cell
from fastcell import shipped_cell_text

ROOT = Path(__file__).resolve().parents[1]
CELLS = sorted(p.name for p in (ROOT / "cells").glob("*.yaml"))  # every shipped cell
NETS = sorted(p.name for p in (ROOT / "cells" / "nets").glob("*.yaml"))


@pytest.mark.parametrize("name", CELLS)
def test_shipped_cells_validate(name: str) -> None:
    assert check_cell(ROOT / "cells" / name) == []


@pytest.mark.parametrize("name", NETS)
def test_shipped_nets_are_bounded_and_sound(name: str) -> None:
    r = petri.reachability(petri.load(ROOT / "cells" / "nets" / name))
    assert r.bounded and r.sound and r.num_deadlocks == 0


def broken_copy(tmp_path: Path, old: str, new: str) -> Path:
    text = shipped_cell_text()
    assert old in text
    text = text.replace(old, new).replace("nets/pih_insert.yaml", str(ROOT / "cells/nets/pih_insert.yaml"))
    text = text.replace("../models/", str(ROOT / "models") + "/").replace("roots: [../models]", f"roots: [{ROOT}]")
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("type: move_max", "type: move_maxx", "unknown skill type 'move_maxx' (did you mean 'move_max'?"),
        ("f_max: 8.0", "f_max: -8.0", "f_max: Input should be greater than 0"),
        ("type: threshold, model: ../models/pih_single_arm/threshold_orientation",
         "type: threshold, model: ../models/nowhere", "not a model directory"),
        ("orientation: {type: threshold", "orientation: {type: thresh", "classifiers.orientation.type"),
        ("orientation: {type: threshold", "orientation: {plugin: threshold", "classifiers.orientation.plugin: was renamed type:"),
        ("timestep: 0.001 ", "timestep: -0.001 ", "hardware.sim.timestep: Input should be greater than or equal to 0.0001"),
        ("    seed: 0\n", "    seed: 0\n    sead: 1\n", "hardware.sim.sead: unknown key"),
        ("  endpoint: tcp/127.0.0.1:7447", "  mode: mesh\n  endpoint: tcp/127.0.0.1:7447",
         "bus.mode: Input should be 'peer', 'client' or 'router'"),
        ("  endpoint: tcp/127.0.0.1:7447", "  endpoint: tcp/127.0.0.1:port", "bus.endpoint: Value error, 'tcp/127.0.0.1:port': port"),
        ("  endpoint: tcp/127.0.0.1:7447", "  endpoint: tcp/127.0.0.1:7447\n  zenoh: {no_such_section: {key: 1}}",
         "bus.zenoh.no_such_section/key: unknown Zenoh config key"),
        ("- {name: fixture, mount: fixture}", "- {name: fixture, mount: table}", "mount 'table'"),
        # the learning block: the store is written to, so it stays inside the cell's directories
        ("  store: strategies/pih_single_arm.sqlite", "  store: /tmp/elsewhere/s.sqlite",
         "learning.store: '/tmp/elsewhere/s.sqlite' is outside the cell's directories"),
        ("  task: insert\n", "  task: insert\n  sensors: [wrist, elbow]\n", "learning.sensors: no F/T sensor 'elbow'"),
        ("  h: 0.8 ", "  h: -0.8 ", "learning.h: Input should be greater than 0"),
        ("  demonstrator: sim ", "  demonstrator: robot ", "learning.demonstrator: Input should be 'sim'"),
        ("  errors: {pattern: ring,", "  errors: {pattern: grasp_line, range_m: [0.01, -0.01],",
         "run.errors.range_m: Value error, [0.01, -0.01]: needs -0.02 <= low <= high"),
        ("  recall: {type: recall_strategy, params: {f_max: 40.0}}",
         "  recall: {type: recall_strategy, params: {f_max: 40.0, wrench: {wrist: [1, 2]}}}",
         "skills.recall: recall_strategy: wrench.wrist: List should have at least 6 items"),
    ],
)
def test_problems_are_located(tmp_path: Path, old: str, new: str, words: str) -> None:
    path = broken_copy(tmp_path, old, new)
    problems = check_cell(path)
    assert problems, "expected a problem"
    hit = [p for p in problems if words in p]
    assert hit, problems
    assert hit[0].startswith(f"{path}:") and hit[0].split(":")[1].isdigit() and hit[0].split(":")[2].isdigit()
    # the line is the one edited (or, for a key spread over lines, the one it starts on)
    line = path.read_text().splitlines()[int(hit[0].split(":")[1]) - 1]
    edited = new.replace("../models/", str(ROOT / "models") + "/")
    assert any(part.strip() and part.strip() in line for part in edited.splitlines()), (hit[0], line)


def test_cli_prints_every_problem_and_exits_2(tmp_path: Path) -> None:
    path = broken_copy(tmp_path, "f_max: 8.0", "f_max: -8.0, bogus: 1")
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "validate", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stdout.strip().splitlines()
    approach = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if "bogus: 1" in ln)
    assert lines[0].startswith(f"{path}:{approach}:")  # the skill instance in the cell file...
    assert any("pih_insert.yaml:" in line and "s1_approach" in line for line in lines)  # ...and the place
    assert all(line.split(":")[1].isdigit() for line in lines)
    assert "Traceback" not in proc.stderr


def test_guard_label_the_classifier_cannot_give_is_reported(tmp_path: Path) -> None:
    net = (ROOT / "cells/nets/pih_insert.yaml").read_text().replace(
        'guard: "event.contact"}', 'guard: "event.contact and classify(\'orientation\', event.ft) == 9"}', 1)
    # subnet files lie in the main net's directory: the recovery subnet goes beside the copy
    (tmp_path / "pih_recovery.yaml").write_text((ROOT / "cells/nets/pih_recovery.yaml").read_text())
    (tmp_path / "net.yaml").write_text(net)
    path = broken_copy(tmp_path, "main: nets/pih_insert.yaml", f"main: {tmp_path / 'net.yaml'}")
    problems = check_cell(path)
    assert any("t1_contact" in p and "9" in p and "labels" in p for p in problems), problems


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("timestep: 0.001 ", "timestep: 0 ", "hardware.sim.timestep"),
        ("    seed: 0\n", "    seed: 0\n    sead: 1\n", "hardware.sim.sead: unknown key"),
        ("  endpoint: tcp/127.0.0.1:7447", "  mode: mesh", "bus.mode"),
        ("  endpoint: tcp/127.0.0.1:7447", "  endpoint: 127.0.0.1:7447", "bus.endpoint"),
    ],
)
def test_cli_rejects_bad_sim_and_bus_blocks_with_positions(tmp_path: Path, old: str, new: str, words: str) -> None:
    path = broken_copy(tmp_path, old, new)
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "validate", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout
    (line,) = [ln for ln in proc.stdout.splitlines() if words in ln]
    file, row, col, _ = line.split(":", 3)
    assert file == str(path) and row.isdigit() and col.isdigit()
    written = path.read_text().splitlines()[int(row) - 1]
    assert any(part.strip() and part.strip() in written for part in new.splitlines()), (line, written)


def test_learning_skills_need_the_learning_block(tmp_path: Path) -> None:
    text = broken_copy(tmp_path, "learning:", "unlearning:").read_text()
    start = text.index("unlearning:")
    end = text.index("\n", text.index("demonstrator:", start))
    path = tmp_path / "cell.yaml"
    path.write_text(text[:start] + text[end + 1:])
    problems = check_cell(path)
    for name, kind in (("recall", "recall_strategy"), ("demonstrate", "demonstration"), ("count", "strategy_outcome")):
        assert any(f"skills.{name}: a {kind} skill needs the cell file's learning: block" in p for p in problems), problems


def test_cell_run_learning_needs_a_learning_net(tmp_path: Path) -> None:
    path = broken_copy(tmp_path, "learning:", "learning:")  # its copy has no nets.learning line
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "run", str(path), "--learning", "--cycles", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "--learning needs nets.learning in the cell file" in proc.stderr and "Traceback" not in proc.stderr


def test_a_store_that_is_no_store_is_a_located_problem(tmp_path: Path) -> None:
    path = broken_copy(tmp_path, "learning:", "learning:")
    (tmp_path / "strategies").mkdir()
    (tmp_path / "strategies" / "pih_single_arm.sqlite").write_text("not a database\n")
    (problem,) = [p for p in check_cell(path) if "learning.store" in p]
    assert problem.startswith(f"{path}:") and "not an SQLite database" in problem and "not a database" not in problem
