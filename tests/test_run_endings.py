"""Every way a run ends gives a summary with ``ended``, a ``summary.json``, readable records, no
child process or temporary directory left, and ``cell run``'s exit status for that ending.

Real ``cell run`` processes against the real simulator over real Zenoh on loopback (a copy of
the shipped single-arm cell with its threshold classifiers only: tests/fastcell.py).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from controller import runner
from controller.observe.recording import reader
from controller.runlog import read_events
from controller.runtime import CycleResult
from fastcell import alive, children, cmdline, fast_cell
from waiting import wait_until

ROOT = Path(__file__).resolve().parents[1]


# -- the summary (no process) ----------------------------------------------------------------------


def _result(cycle: int, outcome: str, success: bool, error_class: int) -> CycleResult:
    return CycleResult(cycle, outcome, success, 5, 1.0, 1.0, "", {"error_class": error_class})


def test_stops_are_outcomes_of_their_own_never_error_classes() -> None:
    results = [_result(0, "success", True, 0), _result(1, "failed", False, 1), _result(2, "timeout", False, 2),
               _result(3, "fault", False, 3), _result(4, "estop", False, 4)]
    summary = runner.summarise(results, 3.0, Path("/r"), ended="estop", reason="operator e-stop")
    assert summary.failures == {"class 1": 1, "class 2": 1}  # only cycles the cell ran to an end
    assert summary.stopped == 2 and summary.outcomes["estop"] == 1 and summary.outcomes["fault"] == 1
    d = summary.to_dict()
    assert d["ended"] == "estop" and d["reason"] == "operator e-stop" and d["stopped"] == 2
    assert summary.exit_status == 1
    assert runner.summarise([], 0.0, Path("/r")).exit_status == 0
    assert runner.summarise([], 0.0, Path("/r"), ended="error").exit_status == 3


def test_a_summary_that_cannot_be_kept_says_error(tmp_path: Path) -> None:
    summary = runner.summarise([], 0.0, tmp_path / "gone")  # no such directory: the write fails
    kept = runner.write_summary(tmp_path / "gone", summary)
    assert kept.ended == "error" and "summary.json" in kept.reason and kept.exit_status == 3


# -- real runs ---------------------------------------------------------------------------------------


def _start(cell: Path, runs: Path, *args: str) -> subprocess.Popen[str]:
    # a session of its own: a Ctrl-C is a SIGINT to its whole process group, as in a terminal
    return subprocess.Popen([sys.executable, "-m", "controller.cli.main", "run", str(cell), "--runs", str(runs),
                             "--no-progress", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=cell.parent, start_new_session=True)


def _run_dir(runs: Path) -> Path:
    wait_until(lambda: runs.is_dir() and any(runs.iterdir()), 60, "the run directory", every=0.05)
    (run_dir,) = runs.iterdir()
    return run_dir


def _in_cycle(run_dir: Path) -> None:
    """Wait until the first cycle has begun (its ``cycle`` record is in the log)."""
    def started() -> bool:
        log = run_dir / "events.jsonl"
        return log.exists() and any(e["type"] == "cycle" for e in read_events(log))
    wait_until(started, 90, "the first cycle to begin", every=0.1)


def _sim_pid(proc: subprocess.Popen[str]) -> int:
    def found() -> int | None:
        return next((p for p in children(proc.pid) if " -m sim " in cmdline(p) + " "), None)
    return wait_until(found, 60, "the simulator's process")


def _finish(proc: subprocess.Popen[str], run_dir: Path, ended: str, status: int) -> dict:
    """The run's end: exit ``status``, the printed summary (= summary.json) says ``ended``,
    records readable, no child or temporary directory left."""
    kids = children(proc.pid)
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == status, (proc.returncode, err[-3000:])
    assert "Traceback" not in err, err[-3000:]
    summary = json.loads(out)
    assert summary["ended"] == ended, summary
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    if ended != "completed":
        assert summary["reason"] and "\n" not in summary["reason"]
        assert f"cell: run {ended}: " in err
    events = list(read_events(run_dir))
    assert [e["seq"] for e in events] == list(range(len(events)))
    if (run_dir / "run.mcap").exists():
        assert list(reader.read_messages(run_dir / "run.mcap"))  # the recorder closed its file
    assert not (run_dir / ".sim-tmp").exists()
    assert not [p.name for p in run_dir.iterdir() if p.name.startswith(".tmp-")]
    wait_until(lambda: not any(alive(k) for k in kids), 15, "the run's child processes to end")
    return summary


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_run_interrupted_with_its_summary(tmp_path: Path, sig: signal.Signals) -> None:
    cell, _ = fast_cell(tmp_path, cycles=3)
    proc = _start(cell, tmp_path / "runs")
    run_dir = _run_dir(tmp_path / "runs")
    _in_cycle(run_dir)
    if sig is signal.SIGINT:  # Ctrl-C: the terminal signals the foreground process group
        os.killpg(proc.pid, sig)
    else:  # kill, systemd, docker stop: the process alone
        proc.send_signal(sig)
    summary = _finish(proc, run_dir, "interrupted", 1)
    assert sig.name in summary["reason"]
    assert summary["cycles"] < 3
    assert (run_dir / "run.mcap").exists()


@pytest.mark.slow
def test_kill_9_of_the_simulator_is_driver_lost_not_a_timeout(tmp_path: Path) -> None:
    cell, _ = fast_cell(tmp_path, cycles=3)
    proc = _start(cell, tmp_path / "runs", "--no-record")
    run_dir = _run_dir(tmp_path / "runs")
    sim = _sim_pid(proc)
    _in_cycle(run_dir)
    os.kill(sim, signal.SIGKILL)
    summary = _finish(proc, run_dir, "driver_lost", 1)
    assert "left the bus" in summary["reason"] and "SIGKILL" in summary["reason"], summary
    assert "no reply within" not in summary["reason"]
    assert summary["failures"] == {}  # the lost driver is no injected error's failure


@pytest.mark.slow
def test_an_operator_estop_is_an_outcome_not_an_error_class(tmp_path: Path) -> None:
    cell, endpoint = fast_cell(tmp_path, cycles=3)
    proc = _start(cell, tmp_path / "runs", "--no-record")
    run_dir = _run_dir(tmp_path / "runs")
    _in_cycle(run_dir)
    ctl = subprocess.run([sys.executable, "-m", "controller.cli.main", "ctl", "pih_single_arm", "estop",
                          "--connect", endpoint, "--reason", "test"], capture_output=True, text=True, timeout=60)
    assert ctl.returncode == 0, ctl.stderr
    summary = _finish(proc, run_dir, "estop", 1)
    assert summary["outcomes"] == {"estop": 1} and summary["stopped"] == 1
    assert summary["failures"] == {}
    assert "test" in summary["reason"]


@pytest.mark.slow
def test_a_cycle_timeout_is_a_failed_cycle_of_a_completed_run(tmp_path: Path) -> None:
    # a loaded machine can stall the lock-stepped sim for seconds of wall time (a stale-sensor
    # fault at the 2 s the shipped cell allows): not what this test is about
    cell, _ = fast_cell(tmp_path, cycle_timeout_s=0.3, stale_sensor_s=30.0)
    proc = _start(cell, tmp_path / "runs", "--no-record")
    summary = _finish(proc, _run_dir(tmp_path / "runs"), "completed", 0)
    assert summary["outcomes"] == {"timeout": 1} and summary["stopped"] == 0, summary
    assert sum(summary["failures"].values()) == 1  # under the cycle's injected error


@pytest.mark.slow
def test_a_log_that_cannot_be_written_ends_the_run_error(tmp_path: Path) -> None:
    # A full disk, for real: the open run log's descriptor is pointed at /dev/full, whose every
    # write fails with ENOSPC (a full file system cannot be made here: no mount in the sandbox,
    # and root ignores a read-only directory).
    cell, endpoint = fast_cell(tmp_path, cycles=2)
    with runner.CellRun(cell, endpoint=endpoint, runs_root=tmp_path / "runs", record=False) as run:
        log = run.controller.log
        full = os.open("/dev/full", os.O_WRONLY)
        os.dup2(full, log._file.fileno())
        os.close(full)
        summary = run.run()
    assert summary.ended == "error" and summary.exit_status == 3
    assert "events.jsonl" in summary.reason and "No space left on device" in summary.reason, summary.reason
    assert summary.cycles <= 1
    assert json.loads((summary.run_dir / "summary.json").read_text())["ended"] == "error"
