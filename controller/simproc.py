"""Starting the simulator as its own process (the controller never imports ``sim``).

``cell run`` on a cell with a ``hardware.sim`` block starts ``python -m sim CELL.yaml``, waits
for the sim's liveliness token, and stops the process when the run ends (also when the run
fails or is interrupted). The sim's output goes to ``sim.log`` in the run directory.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bus.liveliness import LivelinessWatcher


def wait_or_kill(proc: subprocess.Popen[bytes], timeout: float) -> int:
    """Wait ``timeout`` s for a child told to stop; SIGKILL it if it hangs. Its exit status."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        return proc.wait(timeout=timeout)


class SimProcessError(RuntimeError):
    """The simulator did not start, or died."""


class SimProcess:
    """A ``python -m sim`` child process."""

    def __init__(
        self,
        cell_path: Path,
        *,
        cell_id: str | None = None,
        endpoint: str | None = None,
        realtime: bool = False,
        gui: bool = False,
        log_path: Path | None = None,
    ) -> None:
        self.cell_path = Path(cell_path)
        self.args = [sys.executable, "-m", "sim", str(self.cell_path)]
        if cell_id:
            self.args += ["--cell-id", cell_id]
        if endpoint:
            self.args += ["--listen", endpoint]
        if realtime:
            self.args.append("--realtime")
        if gui:
            self.args.append("--gui")
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> SimProcess:
        out = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL  # noqa: SIM115
        try:
            self.proc = subprocess.Popen(self.args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        finally:
            if self.log_path:
                out.close()  # type: ignore[union-attr]
        return self

    def wait_alive(self, watcher: LivelinessWatcher, key: str, timeout: float = 60.0) -> None:
        """Wait for the sim's token ``key``; raise :class:`SimProcessError` if it died."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if watcher.wait(key, alive=True, timeout=0.2):
                return
            if self.proc is not None and self.proc.poll() is not None:
                raise SimProcessError(f"the simulator exited with status {self.proc.returncode}"
                                      + self._tail())
        raise SimProcessError(f"the simulator did not come up within {timeout:g} s" + self._tail())

    def _tail(self) -> str:
        if not self.log_path or not self.log_path.exists():
            return ""
        lines = [ln for ln in self.log_path.read_text(errors="replace").splitlines() if ln.strip()]
        return f": {lines[-1][:300]}" if lines else ""

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """Terminate the process (SIGTERM, then SIGKILL); return its exit status."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            wait_or_kill(self.proc, timeout)
        return self.proc.returncode

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()
