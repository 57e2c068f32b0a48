"""``cell sim``: starts ``python -m sim``, forwards signals and the exit status, dies with us."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from bus.keys import CellKeys
from bus.liveliness import LivelinessWatcher
from bus.session import loopback, open_session
from bus.testing import free_port
from fastcell import alive
from waiting import eventually

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "pih_single_arm.yaml"


def _cell(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "controller.cli.main", "sim", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def _gone(pid: int, timeout: float = 15.0) -> bool:
    return eventually(lambda: not alive(pid), timeout, every=0.05)  # exited (a zombie counts)


@pytest.mark.parametrize(
    ("content", "expect"),
    [("hardware: [1, 2\n", "expected ','"), ("cell: c\nhardware:\n  arms: []\nnets: {main: n.yaml}\n", "hardware.arms")],
)
def test_bad_cell_file_gives_one_line_and_status_2(tmp_path: Path, content: str, expect: str) -> None:
    bad = tmp_path / "cell.yaml"
    bad.write_text(content, encoding="utf-8")
    p = _cell(str(bad))
    _out, err = p.communicate(timeout=60)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0] and "cell.yaml" in lines[0]


def test_bad_arguments_are_one_line_errors() -> None:
    p = _cell(str(CELL), "--lookahead", "nan")
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1


def _start(tmp_id: str) -> tuple[subprocess.Popen, object, LivelinessWatcher, str]:
    port = free_port()
    p = _cell(str(CELL), "--listen", f"tcp/127.0.0.1:{port}", "--cell-id", tmp_id)
    session = open_session(loopback(port, listen=False))
    key = CellKeys(tmp_id).alive_driver("sim")
    watch = LivelinessWatcher(session, key)
    if not watch.wait(key, timeout=60):
        p.kill()
        session.close()
        raise RuntimeError(p.stderr.read() if p.stderr else "sim did not start")
    return p, session, watch, key


def test_sigterm_is_forwarded_and_the_status_returned() -> None:
    p, session, watch, key = _start("clitest1")
    try:
        kids = _children(p.pid)
        assert kids, "cell sim must run the simulator as a child process"
        p.send_signal(signal.SIGTERM)
        assert p.wait(20) == 0
        assert watch.wait(key, alive=False, timeout=10)
        assert all(_gone(k) for k in kids)
    finally:
        if p.poll() is None:
            p.kill()
        watch.close()
        session.close()


def test_the_sim_dies_with_its_parent() -> None:
    p, session, watch, key = _start("clitest2")
    kids = _children(p.pid)
    try:
        assert kids, "cell sim must run the simulator as a child process"
        p.kill()  # SIGKILL: no chance to forward anything
        p.wait(10)
        assert watch.wait(key, alive=False, timeout=15)
        assert all(_gone(k) for k in kids)
    finally:
        for k in kids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(k, signal.SIGKILL)
        watch.close()
        session.close()


def test_gui_without_a_display_is_a_one_line_error() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([sys.executable, "-m", "controller.cli.main", "sim", str(CELL), "--gui"], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == ["sim: error: --gui needs a display (DISPLAY is not set)"]
