"""A secure cell for real: ``cell keys init K``, ``cell run ... --keys K``, and the issue's
done-when checks against it while it runs (real processes, the real simulator, mutual TLS).

- ``cell ctl`` without keys cannot reach the controller: a one-line error, the run goes on;
- a viewer's ``pause`` is refused with a reason;
- the operator's ``pause`` then ``resume`` work and are in events.jsonl with its identity;
- the operator's ``swap`` sent on its own key is refused by the controller (checked again);
- a forged 500 N F/T batch from a valid identity that is not the driver never reaches the
  controller: no safety trip, every cycle ends, the run completes.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from bus.acl import command_key
from bus.keys import CellKeys
from bus.messages import ControllerCommand, WrenchBatch
from bus.session import open_session
from bus.testing import free_port
from waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "pih_single_arm.yaml"
KEYS = CellKeys("pih_single_arm")


def cell(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args],
                          capture_output=True, text=True, timeout=timeout)


def _events(run_dir: Path) -> list[dict]:
    path = run_dir / "events.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(ValueError):  # the last line may be half-written
            out.append(json.loads(line))
    return out


def _in_cycle(run_dir: Path) -> bool:
    return any(e.get("type") == "lifecycle" and e.get("new") == "running" for e in _events(run_dir))


@pytest.mark.slow
def test_a_secure_cell_runs_and_only_its_identities_command_it(tmp_path: Path) -> None:
    keydir = tmp_path / "K"
    made = cell("keys", "init", str(keydir))
    assert made.returncode == 0, made.stderr
    ep = f"tcp/127.0.0.1:{free_port()}"
    runs = tmp_path / "runs"
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.cli.main", "run", str(CELL), "--keys", str(keydir),
         "--cycles", "2", "--seed", "1", "--endpoint", ep, "--runs", str(runs), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    forger = None
    stop_forging = threading.Event()
    try:
        def started() -> bool:
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            return runs.is_dir() and any(runs.iterdir())

        wait_until(started, 120, "the run directory", every=0.05)
        (run_dir,) = runs.iterdir()
        wait_until(lambda: _in_cycle(run_dir), 120, "the first cycle to run", every=0.1)

        # a valid identity that is not the driver forges 500 N on the wrist sensor, all along
        forger = open_session({"security": {"keys": str(keydir)}, "connect": [ep]}, identity="operator")
        pub = forger.declare_publisher(KEYS.ft("wrist"))

        def forge() -> None:
            seq = 1_000_000
            while not stop_forging.wait(0.01):
                seq += 1
                batch = WrenchBatch(seq=seq, t=np.array([1e6]), wrench=np.array([[0.0, 0.0, 500.0, 0, 0, 0]]))
                pub.put(batch.encode())

        threading.Thread(target=forge, daemon=True).start()

        def operator(command: str) -> subprocess.CompletedProcess[str]:
            return cell("ctl", "pih_single_arm", command, "--connect", ep, "--keys", str(keydir),
                        "--role", "operator", "--timeout", "10", "--reason", f"test {command}")

        # the operator pauses first: the cell then holds in its cycle for as long as the rest
        # takes (on a quiet machine the cycles would otherwise be over before the last check)
        paused = operator("pause")
        assert paused.returncode == 0, paused.stderr
        assert json.loads(paused.stdout)["lifecycle"] == "paused"

        anon = cell("ctl", "pih_single_arm", "estop", "--connect", ep, "--timeout", "2")
        assert anon.returncode == 2
        err = anon.stderr.strip().splitlines()
        assert len(err) == 1 and "no controller of cell 'pih_single_arm' answers" in err[0], anon.stderr

        viewer = cell("ctl", "pih_single_arm", "pause", "--connect", ep, "--keys", str(keydir),
                      "--role", "viewer", "--timeout", "10")
        assert viewer.returncode == 2
        assert viewer.stderr.strip() == ("cell: error: ctl pause: refused: viewer (role viewer) may "
                                         "not send pause (it may send: no command)")

        # the operator's swap on its own key reaches the controller, which refuses it
        replies = list(forger.get(command_key(KEYS, "operator", "operator"), timeout=10.0,
                                  payload=ControllerCommand(id=7, command="swap", transition="t",
                                                            classifier="c").encode()))
        assert len(replies) == 1 and replies[0].err is not None
        assert "operator (role operator) may not send swap" in bytes(replies[0].err.payload.to_bytes()).decode()

        # a viewer's monitor (the default identity with --keys) sees who did what
        seen = cell("monitor", "pih_single_arm", "--once", "--json", "--events", "200", "--connect", ep,
                    "--keys", str(keydir), "--timeout", "10")
        assert seen.returncode == 0, seen.stderr
        assert '"sender": "operator"' in seen.stdout and '"role": "operator"' in seen.stdout

        resumed = operator("resume")
        assert resumed.returncode == 0, resumed.stderr
        assert json.loads(resumed.stdout)["lifecycle"] == "running"
        out, err_text = proc.communicate(timeout=400)
    finally:
        stop_forging.set()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        if forger is not None:
            forger.close()
    assert proc.returncode == 0, err_text[-3000:]
    summary = json.loads(out)
    assert summary["ended"] == "completed" and summary["cycles"] == 2, summary
    events = _events(run_dir)
    safety = [e for e in events if e.get("name") == "safety"]
    assert safety == [], safety[:3]
    # operator commands (arm commands are logged as "command" too, with their message type)
    commands = [e for e in events if e.get("type") == "command" and "msg" not in e]
    by_name = {e["name"]: e for e in commands}
    assert by_name["pause"]["sender"] == "operator" and by_name["pause"]["role"] == "operator"
    assert by_name["resume"]["sender"] == "operator"
    assert by_name["swap"]["refused"] == "operator (role operator) may not send swap"
    # nobody else's command reached the controller (the anonymous estop never did)
    assert {e["name"] for e in commands} == {"pause", "resume", "swap"}
    assert (run_dir / "run.mcap").stat().st_size > 0  # the recorder joined on mTLS too
