"""Starting the simulator as its own process (the controller never imports ``sim``).

``cell run`` on a cell with a ``hardware.sim`` block starts ``python -m sim --config -``, waits
for the sim's liveliness token, and stops the process when the run ends (also when the run
fails or is interrupted). The sim does not read the cell file: :func:`sim_config` makes, from
the cell validated by the one cell schema (:mod:`controller.cellfile`), the JSON the sim
builds its cell from (its ``hardware:`` block with every default filled in, the cell id and
the ``bus:`` settings), which is written to the sim's standard input. The sim's output goes
to ``sim.log`` in the run directory, and its temporary files (the per-cycle part models)
to a directory of our own (its ``TMPDIR``), removed when the process is stopped: a simulator
killed with SIGKILL cannot remove them itself.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bus.liveliness import LivelinessWatcher
from controller.cellfile import Cell, CellError, load_cell
from controller.cellschema.hardware import sim_block

#: the version of the JSON the sim takes (``sim.config.FORMAT``)
CONFIG_FORMAT = "petricell.sim/1"


def sim_config(cell: Cell, *, cell_id: str | None = None, listen: str | None = None) -> dict[str, Any]:
    """The JSON-ready configuration ``python -m sim --config`` runs ``cell`` from.

    ``listen`` replaces the ``bus.listen`` endpoints only; the rest of the cell's ``bus:``
    block (mode, ``zenoh:`` settings, ...) stays.
    """
    if not cell.spec.hardware.simulated:
        raise CellError([f"{cell.where('hardware')}: hardware: has no sim: block (no simulated cell to run)"])
    bus = cell.spec.bus.settings()
    if listen:
        bus["listen"] = [listen]
    return {"format": CONFIG_FORMAT, "cell": cell.spec.cell, "cell_id": cell_id or cell.spec.cell,
            "source": str(cell.path), "bus": bus, "hardware": sim_block(cell.spec.hardware)}


def with_profile(cell: Cell, name: str | None) -> Cell:
    """``cell`` running randomisation profile ``name`` (``hardware.sim.profiles``; ``nominal``
    or None: none drawn, the cell as it is). An unknown name is a :class:`CellError` naming
    the cell's profiles."""
    sim = cell.spec.hardware.sim
    if sim is None or name is None or name == sim.profile:
        return cell
    if name != "nominal" and name not in sim.profiles:
        known = ", ".join(["nominal", *sorted(k for k in sim.profiles if k != "nominal")])
        where = cell.where("hardware", "sim", "profiles") if sim.profiles else cell.where("hardware", "sim")
        raise CellError([f"{where}: --profile {name}: no such profile in hardware.sim.profiles (have {known})"])
    hw = cell.spec.hardware
    spec = cell.spec.model_copy(update={"hardware": hw.model_copy(update={"sim": sim.model_copy(update={"profile": name})})})
    return Cell(cell.path, spec, cell.located)


def wait_or_kill(proc: subprocess.Popen[bytes], timeout: float) -> int:
    """Wait ``timeout`` s for a child told to stop; SIGKILL it if it hangs. Its exit status."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        return proc.wait(timeout=timeout)


def write_config(proc: subprocess.Popen[bytes], config: dict[str, Any]) -> None:
    """Hand a ``python -m sim --config -`` child (binary pipes) its configuration, then close
    its stdin."""
    assert proc.stdin is not None
    try:
        proc.stdin.write(json.dumps(config).encode())
        proc.stdin.close()
    except BrokenPipeError:  # the child died at once: its status and log say why
        pass


class SimProcessError(RuntimeError):
    """The simulator did not start, or died."""


class SimProcess:
    """A ``python -m sim`` child process."""

    def __init__(
        self,
        cell: Cell | Path,
        *,
        cell_id: str | None = None,
        endpoint: str | None = None,
        realtime: bool = False,
        gui: bool = False,
        log_path: Path | None = None,
        tmp_dir: Path | None = None,
    ) -> None:
        """``cell``: a loaded cell, or the path of a cell file (loaded here: a bad one raises
        :class:`~controller.cellfile.CellError`). ``endpoint``: the sim listens there instead
        of on the cell's ``bus.listen``/``bus.endpoint``. ``tmp_dir``: the directory (created,
        and removed by :meth:`stop`) the sim keeps its temporary files in; default a new one
        in the system's temporary directory."""
        self.cell = cell if isinstance(cell, Cell) else load_cell(cell)
        self.cell_path = self.cell.path
        self.config = sim_config(self.cell, cell_id=cell_id, listen=endpoint)
        self.args = [sys.executable, "-m", "sim", "--config", "-"]
        if realtime:
            self.args.append("--realtime")
        if gui:
            self.args.append("--gui")
        self.log_path = log_path
        self.tmp_root = tmp_dir
        self.tmp_dir: Path | None = None  #: the sim's TMPDIR while it runs
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> SimProcess:
        if self.tmp_root is not None:
            self.tmp_root.mkdir(parents=True, exist_ok=False)
            self.tmp_dir = self.tmp_root
        else:
            self.tmp_dir = Path(tempfile.mkdtemp(prefix="petricell-simproc-"))
        # PETRICELL_PARENT_PID: the sim dies with this process even if it dies before the sim
        # has asked the kernel to tell it (sim/__main__.py)
        env = {**os.environ, "TMPDIR": str(self.tmp_dir), "PETRICELL_PARENT_PID": str(os.getpid())}
        out = open(self.log_path, "ab") if self.log_path else subprocess.DEVNULL  # noqa: SIM115
        try:
            # its own session: a terminal's Ctrl-C reaches the controller alone, which then
            # stops the sim in order (the sim still dies with its parent: PR_SET_PDEATHSIG)
            self.proc = subprocess.Popen(self.args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.PIPE,
                                         env=env, start_new_session=True)
        except BaseException:
            self._remove_tmp()
            raise
        finally:
            if self.log_path:
                out.close()  # type: ignore[union-attr]
        write_config(self.proc, self.config)
        return self

    def _remove_tmp(self) -> None:
        tmp, self.tmp_dir = self.tmp_dir, None
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)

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
        """Terminate the process (SIGTERM, then SIGKILL) and remove its temporary directory;
        return its exit status."""
        if self.proc is None:
            self._remove_tmp()
            return None
        try:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGTERM)
                wait_or_kill(self.proc, timeout)
        finally:
            self._remove_tmp()
        return self.proc.returncode

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()
