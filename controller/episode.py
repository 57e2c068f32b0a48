"""A simulated cell's episode: reset, error injection and the judgement of success.

Only a simulator has these: before each cycle :meth:`SimEpisode.prepare` draws the cycle's
position error from the cell's ``run.errors``, injects it and resets the sim; during the cycle
it keeps the sim's ground truth; :meth:`judge` says whether the peg really went in (the
simulator knows, where a real cell has only its net's outcome).
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Mapping
from typing import Any

import numpy as np
import zenoh

from bus.errors import BusError
from bus.messages import GroundTruth, InjectRequest, ResetDone, ResetRequest
from bus.rpc import CommandClient
from controller.busadapter import BusAdapter
from controller.cellfile import CellSpec
from controller.runtime import CellRuntime, as_dict

log = logging.getLogger(__name__)

#: how long (s) a reset sim may stay silent before it is reset again
LIVE_AFTER_RESET_S = 1.0
RESET_ATTEMPTS = 3


class EpisodeError(RuntimeError):
    """The simulator could not be reset (:attr:`driver_gone`: because it left the bus)."""

    def __init__(self, message: str, *, driver_gone: bool = False) -> None:
        super().__init__(message)
        self.driver_gone = driver_gone


def draw_offset(spec: CellSpec, index: int, seed: int) -> tuple[float, float]:
    """Cycle ``index``'s hole offset (m) from the cell's ``run.errors``: none, a fixed one,
    seed 002's ring (direction ``index mod directions``, radius with seeded jitter), or a
    random direction (drawn from the cycle's seed) at such a radius."""
    err = spec.run.errors
    if err.pattern == "none":
        return (0.0, 0.0)
    if err.pattern == "fixed":
        return (float(err.offset_m[0]), float(err.offset_m[1]))
    rng = np.random.default_rng(seed)
    if err.pattern == "random":
        angle = float(rng.uniform(0.0, 2 * math.pi))
    else:
        angle = 2 * math.pi * (index % err.directions) / err.directions
    r = err.radius_m + (rng.uniform(-err.jitter_m, err.jitter_m) if err.jitter_m else 0.0)
    return (float(r * math.cos(angle)), float(r * math.sin(angle)))


def is_bad_part(spec: CellSpec, index: int) -> bool:
    """Whether cycle ``index`` gets a bad part (``run.errors.bad_part_every``)."""
    n = spec.run.errors.bad_part_every
    return n > 0 and index % n == n - 1


def draw_grasp(spec: CellSpec, index: int, seed: int) -> tuple[float, float, float] | None:
    """Cycle ``index``'s grasp offset (m, TCP frame) for ``run.errors.pattern: grasp_line``:
    ``values_m`` in turn, else uniform in ``range_m`` from the cycle's seed; None otherwise."""
    err = spec.run.errors
    if err.pattern != "grasp_line":
        return None
    if err.values_m:
        v = float(err.values_m[index % len(err.values_m)])
    else:
        v = float(np.random.default_rng(seed).uniform(*err.range_m))
    return (v, 0.0, 0.0) if err.axis == "x" else (0.0, v, 0.0)


class SimEpisode:
    """Reset, injection and ground truth of a simulated cell's cycles."""

    def __init__(self, runtime: CellRuntime, session: zenoh.Session, adapter: BusAdapter) -> None:
        self.runtime = runtime
        self.adapter = adapter
        keys = adapter.keys
        self._reset = CommandClient(session, keys.sim_reset, timeout=30.0)
        self._inject = CommandClient(session, keys.sim_inject, timeout=5.0)
        self._truth: GroundTruth | None = None
        self._lock = threading.Lock()

    def close(self) -> None:
        self._reset.close()
        self._inject.close()

    def on_truth(self, msg: GroundTruth) -> None:
        """The sim's newest ground truth (the adapter calls this)."""
        with self._lock:
            self._truth = msg

    def truth(self) -> dict[str, Any]:
        """The newest ground truth of this cycle, as a dict (``{}`` before any)."""
        with self._lock:
            return as_dict(self._truth)

    def prepare(self, index: int, seed: int, offset: tuple[float, float] | None = None,
                bad_part: bool | None = None) -> dict[str, Any]:
        """Inject cycle ``index``'s error (``offset`` and ``bad_part``, or drawn from
        ``run.errors``) and reset the sim; returns the injection as the sim reports it. Raises
        :class:`EpisodeError`."""
        spec = self.runtime.spec
        drawn = offset is None
        if bad_part is None:
            bad_part = drawn and is_bad_part(spec, index)
        grasp = draw_grasp(spec, index, seed) if drawn and not bad_part else None
        if offset is None:
            offset = (0.0, 0.0) if grasp is not None or bad_part else draw_offset(spec, index, seed)
        rt, adapter = self.runtime, self.adapter
        done: ResetDone | None = None
        for attempt in range(RESET_ATTEMPTS):
            with rt.lock:
                rt.new_epoch(0.0)
                adapter.restart_epoch(0.0)
                # the cycle starts where the held sim waits (Controller.run_cycle releases it)
                adapter.hold_at(0.0)
            with self._lock:
                self._truth = None
            try:
                self._inject.call(InjectRequest(id=0, seed=int(seed), hole_offset_m=offset, grasp_offset_m=grasp,
                                                bad_part=True if bad_part else None))  # None: the sim's own setting
                done = self._reset.call(ResetRequest(id=0, seed=int(seed)))
            except BusError as exc:
                with rt.lock:
                    adapter.begin_epoch(None)  # no reply: times alone tell the epochs apart again
                # a sim that is gone answers nothing at once: say so, not "no reply within 5 s"
                if not adapter.wait_for_driver(timeout=0.0):
                    driver = spec.hardware.driver
                    raise EpisodeError(f"sim reset failed: the driver {driver!r} is not on the bus "
                                       "(its liveliness token went)", driver_gone=True) from None
                raise EpisodeError(f"sim reset failed: {exc}") from None
            with rt.lock:
                rt.t = max(rt.t, float(done.t))
                adapter.begin_epoch(done.step)
                adapter.acknowledge(rt.t)
            # The new epoch must be ticking before the cycle starts; a sim that stays silent
            # (a lock-step handshake lost in the reset) gets the reset again.
            if adapter.epoch.live.wait(timeout=LIVE_AFTER_RESET_S):
                break
            log.warning("no sim clock after reset (attempt %d): resetting again", attempt + 1)
            rt.emit("log", "reset.retry", {"attempt": attempt + 1})
        # The sim runs on to the hold plus its lookahead and waits there: the tare and the
        # cycle's first commands then land at the same sim time in every run of the seed.
        if not adapter.wait_held(LIVE_AFTER_RESET_S):
            log.warning("the sim did not reach the cycle's start in %s s", LIVE_AFTER_RESET_S)
        inj = as_dict(done.injection) if done is not None else {}
        if spec.run.errors.pattern == "ring" and drawn and not bad_part:
            inj["error_class"] = index % spec.run.errors.directions
        return inj

    @staticmethod
    def judge(outcome: str, truth: Mapping[str, Any]) -> bool:
        """Success: the sim says the peg is inserted, or, for a bad part, the net rejected it
        (the net's word when there is no truth)."""
        if not truth:
            return outcome == "success"
        if (truth.get("injection") or {}).get("bad_part"):
            return outcome == "rejected"
        return bool(truth.get("inserted"))
