"""The run's event log survives a kill -9 of its writer."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from controller.runlog import RunLog, read_events, sha256_of
from waiting import wait_until


def test_records_are_numbered_and_readable(tmp_path: Path) -> None:
    with RunLog.create(tmp_path, "cellA") as log:
        log.write("lifecycle", t=0.0, old="idle", new="starting")
        log.write("firing", t=0.5, transition="t1", value=__import__("numpy").float64(1.5))
        run_dir = log.run_dir
    events = list(read_events(run_dir))
    assert [e["seq"] for e in events] == [0, 1]
    assert events[1]["transition"] == "t1"
    assert events[1]["value"] == 1.5
    assert "cellA" in run_dir.name


def test_write_after_close_raises(tmp_path: Path) -> None:
    log = RunLog(tmp_path / "r")
    log.close()
    with pytest.raises(ValueError, match="closed"):
        log.write("x")


def test_truncated_last_line_is_skipped_other_bad_lines_raise(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    path.write_text('{"seq":0}\n{"seq":1,"ty')
    assert [e["seq"] for e in read_events(path)] == [0]
    path.write_text('{"seq":0}\nnot json\n{"seq":2}\n')
    with pytest.raises(ValueError, match=r"events.jsonl:2:"):
        list(read_events(path))


def test_kill_9_loses_at_most_the_line_being_written(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    script = textwrap.dedent(
        f"""
        import sys, time
        from controller.runlog import RunLog
        log = RunLog({str(run_dir)!r})
        i = 0
        while True:
            log.write("tick", t=i * 0.001, i=i)
            if i == 50:
                print("ready", flush=True)
            i += 1
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        # kill it deep in a stream of writes: once the log has grown by another 64 KiB
        log_file = next(run_dir.glob("*.jsonl"))
        size = log_file.stat().st_size
        wait_until(lambda: log_file.stat().st_size > size + 65536, 30, f"{log_file.name} to grow by 64 KiB")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    events = list(read_events(run_dir))
    assert len(events) > 50
    assert [e["i"] for e in events] == list(range(len(events)))


def test_sha256_of_directory_depends_on_content(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "model.json").write_text("{}")
    first = sha256_of(tmp_path / "m")
    (tmp_path / "m" / "model.json").write_text("{ }")
    assert sha256_of(tmp_path / "m") != first


def test_what_is_written_is_fsynced_within_the_sync_interval(tmp_path: Path) -> None:
    from controller.runlog import SYNC_S

    assert SYNC_S <= 0.1
    with RunLog(tmp_path / "r") as log:
        log.write("firing", t=0.1, transition="t1")
        assert log._dirty  # written to the OS, not yet to the disk
        # the timer syncs it without any further write or lifecycle change
        wait_until(lambda: not log._dirty, 5, "the sync timer to fsync the log")


def test_a_full_disk_is_kept_as_the_logs_error_and_close_still_closes(tmp_path: Path) -> None:
    log = RunLog(tmp_path / "r")
    full = os.open("/dev/full", os.O_WRONLY)  # every write: ENOSPC, as on a full disk
    os.dup2(full, log._file.fileno())
    os.close(full)
    with pytest.raises(OSError, match="No space left"):
        log.write("firing", t=0.1, transition="t1")
    assert log.error is not None and log.error.errno == 28
    log.close()  # no raise: the error is kept
    with pytest.raises(ValueError, match="closed"):
        log.write("x")


def test_kept_json_and_files_are_durable_and_leave_no_temporary(tmp_path: Path) -> None:
    with RunLog(tmp_path / "r") as log:
        log.keep_json("summary.json", {"ended": "completed"})
        log.keep_json("summary.json", {"ended": "error"})
        src = tmp_path / "cell.yaml"
        src.write_text("cell: x\n")
        log.keep_file(src)
        run_dir = log.run_dir
    assert sorted(p.name for p in run_dir.iterdir()) == ["cell.yaml", "events.jsonl", "summary.json"]
    assert '"error"' in (run_dir / "summary.json").read_text()
