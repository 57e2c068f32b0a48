"""The cell controller: a :class:`~controller.runtime.CellRuntime` on the bus, running cycles.

:class:`Controller` puts the three rooms together: the runtime (nets, skills, guards, safety;
no Zenoh), the bus adapter (its inputs and outputs on Zenoh) and, for a simulated cell, the
sim episode (reset, error injection, ground truth). Its own job is sequencing: for each cycle,
prepare the episode, tare, begin, wait for the end, judge.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import zenoh

from bus import keys as bus_keys
from classifiers import GuardModel
from controller.busadapter import BusAdapter, BusOutputs
from controller.cellfile import Cell
from controller.episode import EpisodeError, SimEpisode
from controller.runlog import RunLog, sha256_of
from controller.runtime import CellRuntime, CycleResult, as_dict

__all__ = ["Controller", "CycleResult", "EpisodeError"]

#: how long (wall s) a real driver's first sample may take before a cycle starts anyway
FIRST_SAMPLE_S = 2.0


class Controller:
    """Runs one cell on ``session``. Use as a context manager; :meth:`run` executes the
    cycles."""

    def __init__(
        self,
        cell: Cell,
        session: zenoh.Session,
        models: Mapping[str, GuardModel],
        *,
        runs_root: Path | None = None,
        progress: Callable[[CycleResult, list[CycleResult]], None] | None = None,
        net: Path | None = None,
    ) -> None:
        spec = cell.spec
        self.cell = cell
        self.spec = spec
        self.session = session
        self.simulated = spec.hardware.simulated
        self._progress = progress
        self.log = RunLog.create(runs_root or Path(spec.run.runs_dir), spec.cell)
        self.log.keep_file(cell.path, "cell.yaml")
        self.log.keep_json("models.json", _models_provenance(cell))
        outputs = BusOutputs(session, bus_keys.CellKeys(spec.cell))
        try:
            self.runtime = CellRuntime(cell, models, outputs, self.log, net=net)
        except Exception:
            outputs.close()
            self.log.close()
            raise
        self.episode: SimEpisode | None = None
        self.adapter = BusAdapter(self.runtime, session, outputs, simulated=self.simulated,
                                  on_truth=self._on_truth)
        if self.simulated:
            self.episode = SimEpisode(self.runtime, session, self.adapter)

    def _on_truth(self, msg: Any) -> None:
        if self.episode is not None:
            self.episode.on_truth(msg)
        self.runtime.on_truth(as_dict(msg))

    # -- what callers and tools look at -----------------------------------------------------

    @property
    def lifecycle(self) -> Any:
        return self.runtime.lifecycle

    @property
    def net(self) -> Any:
        return self.runtime.net

    @property
    def guards(self) -> Any:
        return self.runtime.guards

    @property
    def host(self) -> Any:
        return self.runtime.host

    @property
    def t(self) -> float:
        return self.runtime.t

    @property
    def keys(self) -> bus_keys.CellKeys:
        return self.adapter.keys

    def marking_snapshot(self) -> dict[str, list[Any]]:
        """Every place holding tokens, with the tokens' data; subnet places as ``sub.place``."""
        return self.runtime.marking_snapshot()

    def published_seqs(self) -> dict[str, int]:
        """The ``seq`` of the last message published on each ``ctl`` key."""
        return self.runtime.published_seqs()

    def received_seqs(self) -> dict[str, int]:
        """The runtime's :meth:`~controller.runtime.CellRuntime.received_seqs`."""
        return self.runtime.received_seqs()

    def wait_for_driver(self, timeout: float) -> bool:
        """Whether the cell's driver is on the bus, waiting up to ``timeout`` s."""
        return self.adapter.wait_for_driver(timeout)

    def close(self) -> None:
        """Stop every skill, undeclare everything, close the run log (not the session)."""
        self.runtime.close()
        self.adapter.close()
        if self.episode is not None:
            self.episode.close()
        self.log.close()

    def __enter__(self) -> Controller:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # -- cycles -----------------------------------------------------------------------------

    def run(self, cycles: int | None = None, seed: int | None = None) -> list[CycleResult]:
        """Run ``cycles`` assembly cycles (default: the cell file's); return their results."""
        cycles = cycles or self.spec.run.cycles
        seed = self.spec.run.seed if seed is None else seed
        results: list[CycleResult] = []
        self.runtime.start_run(cycles, seed)
        try:
            for i in range(cycles):
                if self.runtime.stop_requested:
                    break
                result = self.run_cycle(i, seed * 100_003 + i)
                results.append(result)
                if self._progress is not None:
                    self._progress(result, results)
                if result.outcome == "estop":
                    break
        finally:
            self.runtime.finish_run()
        return results

    def run_cycle(self, index: int, seed: int, offset: tuple[float, float] | None = None,
                  bad_part: bool | None = None) -> CycleResult:
        """One cycle: reset the sim with a fresh error (``offset`` and ``bad_part``, or drawn
        from the cell's ``run.errors``), run the net to an outcome. Raises
        :class:`EpisodeError` when a simulator cannot be reset."""
        wall0 = time.monotonic()
        injection: dict[str, Any] = {}
        if self.episode is not None:
            injection = self.episode.prepare(index, seed, offset, bad_part)
        self.adapter.tare()
        if not self.simulated:
            # a real driver's clock is its own: start the cycle at its newest sample
            deadline = time.monotonic() + FIRST_SAMPLE_S
            while not self.adapter.epoch.seen and time.monotonic() < deadline:
                time.sleep(0.005)
        try:
            self.runtime.begin_cycle(index, seed, injection)
        finally:
            with self.runtime.lock:
                self.adapter.release_hold()  # held since the reset (SimEpisode.prepare)
        wall_limit = self.spec.run.cycle_timeout_s * 20 + 30
        if not self.runtime.wait_cycle(wall_limit):
            self.runtime.end_cycle("timeout", f"no end after {wall_limit:.0f} s of wall time")
        if self.episode is not None:
            return self.runtime.finish_cycle(wall0, injection, self.episode.truth(), SimEpisode.judge)
        return self.runtime.finish_cycle(wall0, injection)


def _models_provenance(cell: Cell) -> dict[str, Any]:
    """Which models decide this run: enough to explain it later."""
    out: dict[str, Any] = {}
    for name, c in cell.spec.classifiers.items():
        path = cell.resolve(c.model) if c.model else None
        out[name] = {"type": c.type, "model": c.model,
                     "sha256": sha256_of(path) if path is not None and path.exists() else None}
    return out
