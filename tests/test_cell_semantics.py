"""Cell semantics (issue 12, finding 5): limits finite and positive, skill forces within the
safety limits (or an explicit, logged override), ``runs_dir`` writable and not a system
directory, ``hardware.sim`` and ``bus`` typed. Each problem is located ``FILE:LINE:COL`` by
``cell validate`` (exit 2), and ``cell run`` refuses the same cell before it starts anything."""

from __future__ import annotations

import logging
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from controller.validate import check_cell

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the repository's cells/ and models/ (the shipped cell's relative paths hold)."""
    shutil.copytree(ROOT / "cells", tmp_path / "cells")
    shutil.copytree(ROOT / "models", tmp_path / "models")
    return tmp_path


def edited(tree: Path, old: str, new: str) -> Path:
    path = tree / "cells" / "pih_single_arm.yaml"
    text = path.read_text()
    assert text.count(old) == 1, old
    path.write_text(text.replace(old, new))
    return path


def located(path: Path, problems: list[str], words: str, written: str | None = None) -> str:
    """The problem with ``words``: it starts FILE:LINE:COL, on the line holding ``written``."""
    hit = [p for p in problems if words in p]
    assert hit, problems
    file, row, col, _ = hit[0].split(":", 3)
    assert file == str(path) and row.isdigit() and col.isdigit(), hit[0]
    if written is not None:
        assert written in path.read_text().splitlines()[int(row) - 1], hit[0]
    return hit[0]


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("force_limit_n: 120.0", "force_limit_n: .inf", "safety.force_limit_n"),
        ("force_limit_n: 120.0", "force_limit_n: .nan", "safety.force_limit_n"),
        ("force_limit_n: 120.0", "force_limit_n: 0", "safety.force_limit_n"),
        ("torque_limit_nm: 12.0", "torque_limit_nm: .inf", "safety.torque_limit_nm"),
        ("torque_limit_nm: 12.0", "torque_limit_nm: -1", "safety.torque_limit_nm"),
        ("stale_sensor_s: 2.0 ", "stale_sensor_s: .nan ", "safety.stale_sensor_s"),
        ("stale_sensor_s: 2.0 ", "stale_sensor_s: .inf ", "safety.stale_sensor_s"),
        ("stale_sensor_s: 2.0 ", "stale_sensor_s: 2.0\n  sensors: {wrist: {force_n: .inf}}", "safety.sensors.wrist.force_n"),
        ("stale_sensor_s: 2.0 ", "stale_sensor_s: 2.0\n  sensors: {wrist: {torque_nm: .nan}}", "safety.sensors.wrist.torque_nm"),
        ("stale_sensor_s: 2.0 ", "stale_sensor_s: 2.0\n  sensors: {wrist: {stale_s: .inf}}", "safety.sensors.wrist.stale_s"),
        ("cycle_timeout_s: 60.0", "cycle_timeout_s: .inf", "run.cycle_timeout_s"),
        ("cycle_timeout_s: 60.0", "cycle_timeout_s: 1e300", "run.cycle_timeout_s"),
        ("cycle_timeout_s: 60.0", "cycle_timeout_s: .nan", "run.cycle_timeout_s"),
        ("timestep: 0.001 ", "timestep: .nan ", "hardware.sim.timestep"),
        ("timestep: 0.001 ", "timestep: .inf ", "hardware.sim.timestep"),
        ("timestep: 0.001 ", "timestep: -0.001 ", "hardware.sim.timestep"),
    ],
)
def test_limits_and_timeouts_are_finite_and_positive(tree: Path, old: str, new: str, words: str) -> None:
    path = edited(tree, old, new)
    located(path, check_cell(path), words, new.split("\n")[-1].strip().split(":")[-1].strip(" }"))


# finding 5's bus item, one case each: the mode from the list, endpoints parsed
@pytest.mark.parametrize(
    ("new", "words"),
    [
        ("  mode: mesh", "bus.mode"),
        ("  endpoint: 127.0.0.1:7447", "bus.endpoint"),
        ("  endpoint: tcpx/127.0.0.1:7447", "unknown protocol 'tcpx'"),
        ("  endpoint: tcp/127.0.0.1:99999", "port '99999'"),
        ("  endpoint: tcp/127.0.0.1", "needs HOST:PORT"),
        ("  endpoint: tcp/bad host:1", "is not a host name"),
        ("  endpoint: 7447", "bus.endpoint"),
        ("  listen: [tcp/127.0.0.1:7447, udp/x]", "bus.listen"),
        ("  connect: unixsock-stream/", "needs an address"),
        ("  multicast_scouting: 'yes'", "bus.multicast_scouting"),
    ],
)
def test_bus_block_is_typed(tree: Path, new: str, words: str) -> None:
    path = edited(tree, "  endpoint: tcp/127.0.0.1:7447", new)
    located(path, check_cell(path), words)


def test_a_skill_force_above_the_safety_limit_is_refused_at_its_key(tree: Path) -> None:
    path = edited(tree, "f_max: 25.0", "f_max: 5000")
    line = located(path, check_cell(path), "skills.insert: f_max = 5000 N is above the cell's force limit 120 N",
                   "f_max: 5000")
    assert "allow_over_limit" in line


def test_a_sensor_override_lowers_the_limit_of_skills_on_its_arm(tree: Path) -> None:
    path = edited(tree, "stale_sensor_s: 2.0 ", "stale_sensor_s: 2.0\n  sensors: {wrist: {force_n: 20.0}}")
    located(path, check_cell(path), "skills.insert: f_max = 25 N is above the cell's force limit 20 N", "f_max: 25.0")


def test_a_default_force_above_the_limit_is_refused_at_the_skill(tree: Path) -> None:
    # approach sets f_max 8 and hold_n 10; insert writes f_max 25: a 9 N cell refuses insert and
    # approach's hold_n; the skill's own defaults count too (lateral_search presses 5 N, f_lateral 8)
    path = edited(tree, "force_limit_n: 120.0", "force_limit_n: 9.0")
    problems = check_cell(path)
    located(path, problems, "skills.insert: f_max = 25 N", "f_max: 25.0")
    located(path, problems, "skills.approach: hold_n = 10 N", "hold_n: 10.0")


def test_an_explicit_override_is_accepted_and_logged(tree: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = edited(tree, "f_max: 25.0}}", "f_max: 200.0}, allow_over_limit: 'bench fixture, arm rated 250 N'}")
    with caplog.at_level(logging.WARNING, logger="controller.validate"):
        assert check_cell(path) == []
    (record,) = [r for r in caplog.records if "allow_over_limit" in r.getMessage()]
    assert "f_max = 200 N" in record.getMessage() and "bench fixture, arm rated 250 N" in record.getMessage()
    assert record.getMessage().startswith(f"{path}:")


def test_an_empty_override_reason_is_refused(tree: Path) -> None:
    path = edited(tree, "f_max: 25.0}}", "f_max: 200.0}, allow_over_limit: ''}")
    located(path, check_cell(path), "skills.insert.allow_over_limit")


def test_a_force_a_place_sets_in_the_net_is_checked_too(tree: Path) -> None:
    net = tree / "cells" / "nets" / "pih_insert.yaml"
    text = net.read_text()
    old = "action: insert"
    assert old in text
    net.write_text(text.replace(old, "action: {name: insert, params: {f_max: 900.0}}", 1))
    path = tree / "cells" / "pih_single_arm.yaml"
    problems = check_cell(path)
    hit = [p for p in problems if "action insert: f_max = 900 N is above" in p]
    assert hit and hit[0].startswith(f"{net}:"), problems


@pytest.mark.parametrize("runs_dir", ["/etc", "/", "/usr/lib/petricell-runs", "/proc/self", "/sys", "/dev/shm/x",
                                      "/boot", "/var/lib/runs"])
def test_runs_dir_is_not_a_system_directory(tree: Path, runs_dir: str) -> None:
    path = edited(tree, "cycle_timeout_s: 60.0", f"cycle_timeout_s: 60.0\n  runs_dir: {runs_dir}")
    located(path, check_cell(path), "run.runs_dir: ", f"runs_dir: {runs_dir}")


def test_runs_dir_must_be_a_directory_one_can_write(tree: Path) -> None:
    (tree / "afile").write_text("x")
    path = edited(tree, "cycle_timeout_s: 60.0", f"cycle_timeout_s: 60.0\n  runs_dir: {tree / 'afile' / 'runs'}")
    located(path, check_cell(path), "is not a directory", "runs_dir:")
    path.write_text(path.read_text().replace(f"runs_dir: {tree / 'afile' / 'runs'}", f"runs_dir: {tree / 'new' / 'runs'}"))
    assert check_cell(path) == []  # one that does not exist yet is made by the run


def test_the_shipped_cells_are_within_their_limits() -> None:
    for name in ("pih_single_arm.yaml", "pih_dual_arm.yaml"):
        assert check_cell(ROOT / "cells" / name) == []


@pytest.mark.parametrize(("old", "new"), [("cycle_timeout_s: 60.0", "cycle_timeout_s: .inf"),
                                          ("f_max: 25.0", "f_max: 5000")])
def test_cell_validate_exits_2_and_cell_run_refuses_before_starting(tree: Path, old: str, new: str) -> None:
    path = edited(tree, old, new)
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "validate", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout.startswith(f"{path}:"), proc.stdout
    runs = tree / "runs"
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "run", str(path), "--runs", str(runs),
                           "--no-progress", "--cycles", "1"],
                          capture_output=True, text=True, timeout=120, cwd=tree)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert f"{path}:" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not runs.exists() or not any(runs.iterdir())  # no run began


def test_cell_run_refuses_a_system_directory_given_as_runs(tree: Path) -> None:
    path = tree / "cells" / "pih_single_arm.yaml"
    proc = subprocess.run([sys.executable, "-m", "controller.cli.main", "run", str(path), "--runs", "/etc",
                           "--no-progress", "--cycles", "1"], capture_output=True, text=True, timeout=120, cwd=tree)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "--runs: '/etc' is a system directory" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
