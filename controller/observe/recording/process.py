"""The recorder as a child process of ``cell run`` (``python -m controller.observe.recording``).

It is started once the driver is up and before the first cycle, and waited for until it has
subscribed (it prints ``ready``), so the recording holds the whole run; at the end it is
told to stop (a ``stop`` line on its standard input, with the seq of the controller's last
messages), waits for those, drains what is still on the way and closes the file. Its standard
input is a pipe from us: if ``cell run`` is killed, the pipe closes and the recorder still
closes its file.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

from controller.simproc import wait_or_kill

#: the recorder's CPU priority below the controller's: on a busy machine the control loop
#: gets the cores first, and the recording catches up from Zenoh's queue
NICE = 10


class RecorderError(RuntimeError):
    """The recorder did not start, or did not close its file."""


class RecorderProcess:
    """Records cell ``cell_id`` reached at ``endpoint`` into ``out`` while it runs."""

    def __init__(self, endpoint: str, cell_id: str, out: Path, *, log_path: Path | None = None,
                 metadata: dict[str, str] | None = None, keys: str | None = None) -> None:
        self.out = Path(out)
        self.args = [sys.executable, "-m", "controller.observe.recording", "--connect", endpoint,
                     "--cell-id", cell_id, "--out", str(self.out), "--stdin-control", "--nice", str(NICE)]
        if keys is not None:  # a secure cell: the recorder joins as its own identity
            self.args += ["--keys", str(keys)]
        for k, v in (metadata or {}).items():
            self.args += ["--meta", f"{k}={v}"]
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 30.0) -> RecorderProcess:
        """Start it and wait until it is subscribed; :class:`RecorderError` if it is not."""
        err = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL  # noqa: SIM115
        try:
            self.proc = subprocess.Popen(self.args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err)
        finally:
            if self.log_path:
                err.close()  # type: ignore[union-attr]
        line: list[bytes] = []
        reader = threading.Thread(target=lambda: line.append(self.proc.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        reader.start()
        reader.join(timeout)
        if not line or line[0].strip() != b"ready":
            self.stop()
            raise RecorderError(f"the recorder did not start within {timeout:g} s" + self._tail())
        return self

    def _tail(self) -> str:
        if not self.log_path or not self.log_path.exists():
            return ""
        lines = [ln for ln in self.log_path.read_text(errors="replace").splitlines() if ln.strip()]
        return f": {lines[-1][:300]}" if lines else ""

    def stop(self, expect: dict[str, int] | None = None, timeout: float = 15.0) -> int | None:
        """Ask it to finish once it has the controller's last messages (``expect``: seq per
        ctl key, :meth:`Controller.published_seqs`), wait; SIGKILL if it hangs. Its exit status."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b"stop " + json.dumps(expect or {}).encode() + b"\n")  # type: ignore[union-attr]
                self.proc.stdin.flush()  # type: ignore[union-attr]
            except OSError:
                self.proc.send_signal(signal.SIGTERM)
            wait_or_kill(self.proc, timeout)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()
        return self.proc.returncode

    def __enter__(self) -> RecorderProcess:
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()
