"""bus.liveliness: tokens appear and disappear, including when the holder is SIGKILLed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bus.keys import ALL_CELLS_ALIVE, CellKeys
from bus.liveliness import LivelinessWatcher, declare_token
from bus.testing import loopback_pair

KEYS = CellKeys("live")

HOLDER = """
import sys, time
from bus.liveliness import declare_token
from bus.session import open_session
s = open_session({"connect": [sys.argv[1]]})
tok = declare_token(s, sys.argv[2])
print("ready", flush=True)
time.sleep(60)  # holds the token until the test SIGKILLs it (60 s: it never outlives a lost test)
"""


def test_appear_and_disappear_with_history() -> None:
    with loopback_pair() as (a, b, _port):
        early = declare_token(a, KEYS.alive_driver("sim"))
        changes: list[tuple[str, bool]] = []
        with LivelinessWatcher(
            b, ALL_CELLS_ALIVE, lambda k, alive: changes.append((k, alive))
        ) as w:
            assert w.wait(KEYS.alive_driver("sim"), True, 2.0)  # present before the watcher
            ctl = declare_token(a, KEYS.alive_controller)
            assert w.wait(KEYS.alive_controller, True, 2.0)
            assert w.alive == {KEYS.alive_driver("sim"), KEYS.alive_controller}
            ctl.undeclare()
            assert w.wait(KEYS.alive_controller, False, 2.0)
            early.undeclare()
            assert w.wait(KEYS.alive_driver("sim"), False, 2.0)
            assert not w.is_alive(KEYS.alive_driver("sim"))
        assert changes == [
            (KEYS.alive_driver("sim"), True),
            (KEYS.alive_controller, True),
            (KEYS.alive_controller, False),
            (KEYS.alive_driver("sim"), False),
        ]


def test_token_deleted_when_holder_is_killed(repo_root: Path) -> None:
    with loopback_pair() as (_a, b, port):
        key = KEYS.alive_driver("killed")
        with LivelinessWatcher(b, KEYS.alive_drivers) as w:
            env = {**os.environ, "PYTHONPATH": str(repo_root)}
            proc = subprocess.Popen(
                [sys.executable, "-c", HOLDER, f"tcp/127.0.0.1:{port}", key],
                stdout=subprocess.PIPE,
                env=env,
            )
            try:
                assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
                assert w.wait(key, True, 5.0)
                t0 = time.monotonic()
                proc.send_signal(signal.SIGKILL)
                assert w.wait(key, False, 5.0)
                assert time.monotonic() - t0 < 2.0  # the link drop, not the 10 s lease
            finally:
                if proc.poll() is None:
                    proc.kill()
                proc.wait(5)
                proc.stdout.close()  # type: ignore[union-attr]
