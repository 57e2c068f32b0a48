"""``cell replay --publish --keys K``: a recorded run re-published into a secure network, as
the controller identity over mutual TLS (real sessions, a real replay process)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from bus.session import open_session
from bus.testing import free_port
from controller.security.keys import KeyDir
from test_monitor_replay import NET, _log

KEYS_PREFIX = "petricell/v1/run-replay/ctl"


def test_replay_publishes_into_a_secure_cell_only_with_keys(tmp_path: Path) -> None:
    keydir = tmp_path / "K"
    KeyDir(keydir).init(None)
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _log()))
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    seen: list[str] = []
    with open_session({"security": {"keys": str(keydir)}, "listen": [ep], "connect": []},
                      identity="viewer") as viewer:
        viewer.declare_subscriber(f"{KEYS_PREFIX}/**", lambda s: seen.append(str(s.key_expr)))
        cmd = [sys.executable, "-m", "controller.cli.main", "replay", str(run), "--net", str(NET),
               "--speed", "0", "--publish", "--connect", ep, "--linger", "0.5", "--quiet"]
        plain = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert plain.returncode == 0, plain.stderr  # it published, to nobody: no TLS link
        assert seen == []
        secure = subprocess.run([*cmd, "--keys", str(keydir)], capture_output=True, text=True, timeout=120)
        assert secure.returncode == 0, secure.stderr
    assert f"{KEYS_PREFIX}/marking" in seen and f"{KEYS_PREFIX}/state" in seen
