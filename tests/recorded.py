"""A recorded seed-002 cycle (tests/data/recorded_cycle) played into a runtime in-process.

The recording holds every F/T sample of both sensors, in the bus batches they came in, every
arm state, and the command ids the recording's controller sent. :meth:`RecordedCycle.play`
feeds them to a :class:`~controller.runtime.CellRuntime` in driver-time order, as the bus
adapter would: each batch's F/T, then the arm state, then the clock tick that covers them.

An arm state names the command that set its motion (``cmd_id``). The recorded ids are the
recording controller's; the runtime numbers its own. The player maps the recording's k-th
command on an arm to the runtime's k-th: a state reports a command's motion only once the
runtime has sent that command (until then it names no command the runtime knows).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bus.messages import ArmState
from controller.ports import LocalPorts
from controller.runtime import CellRuntime

DATA = Path(__file__).parent / "data" / "recorded_cycle"
BATCH_S = 0.01  # the sim's batches: 10 samples at 1 kHz


def _pose(p: dict[str, Any]) -> tuple[float, ...]:
    pos, q = p["position"], p["orientation"]
    return (pos["x"], pos["y"], pos["z"], q["x"], q["y"], q["z"], q["w"])


@dataclass
class Step:
    """What arrives for one batch: F/T per sensor, arm states, then the clock at ``t``."""

    t: float
    ft: dict[str, tuple[np.ndarray, np.ndarray]]
    arm: dict[str, dict[str, Any]]


class RecordedCycle:
    """The recorded cycle; see the module doc."""

    def __init__(self, folder: Path = DATA) -> None:
        self.run = json.loads((folder / "run.json").read_text())
        ft = np.load(folder / "ft.npz", allow_pickle=False)
        self.sensors = sorted({k.rsplit("_", 1)[0] for k in ft.files})
        self.arms: dict[str, list[dict[str, Any]]] = json.loads((folder / "arm.json").read_text())
        self.steps = self._steps({s: (ft[f"{s}_t"], ft[f"{s}_w"], ft[f"{s}_batch"]) for s in self.sensors})

    @property
    def cycle_t(self) -> float:
        return float(self.run["cycle_t"])

    def _steps(self, ft: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[Step]:
        by_t: dict[float, Step] = {}
        for sensor, (t, w, batch) in ft.items():
            for b in np.unique(batch):
                sel = batch == b
                end = round(float(t[sel][-1]), 6)
                by_t.setdefault(end, Step(end, {}, {})).ft[sensor] = (t[sel], w[sel])
        ends = sorted(by_t)
        for arm, rows in self.arms.items():
            for row in rows:
                # a state belongs to the first batch that ends at or after it
                i = int(np.searchsorted(ends, round(float(row["t"]), 6) - 1e-9))
                if i < len(ends):
                    step = by_t[ends[i]]
                    step.arm[arm] = row
                    # the sim's clock sums its steps, the sample times are rounded: the clock
                    # tick carries the arm state's time, to the last bit
                    step.t = float(row["t"])
        return [by_t[t] for t in ends]

    def play(
        self,
        rt: CellRuntime,
        ports: LocalPorts,
        *,
        start: float | None = None,
        until: Callable[[], bool] | None = None,
        each: Callable[[Step], None] | None = None,
    ) -> int:
        """Feed the steps from driver time ``start`` on (default: all) until the cycle is over
        or ``until()`` holds; ``each(step)`` runs before each step. Returns the steps fed."""
        recorded = {arm: {cid: k for k, cid in enumerate(ids)} for arm, ids in self.run["commands"].items()}
        n = 0
        for step in self.steps:
            if start is not None and step.t < start - 1e-9:
                continue
            if rt.cycle_over or (until is not None and until()):
                break
            if each is not None:
                each(step)
            for sensor, (t, w) in step.ft.items():
                rt.on_wrench(sensor, t, w)
            for arm, row in step.arm.items():
                rt.on_arm_state(arm, self._state(arm, row, recorded.get(arm, {}), ports))
            rt.on_clock(step.t)
            n += 1
        return n

    @staticmethod
    def _state(arm: str, row: dict[str, Any], recorded: dict[int, int], ports: LocalPorts) -> ArmState:
        cid = int(row["cmd_id"])
        if cid:
            k = recorded.get(cid)
            mine = [c.id for c in ports.commands if c.arm == arm]
            cid = mine[k] if k is not None and k < len(mine) else 2**31  # not sent (yet)
        return ArmState(
            t=float(row["t"]), seq=0, cmd_id=cid, status=row["status"], gripper=row["gripper"],
            pose=_pose(row["pose"]), twist=(0.0,) * 6, target=_pose(row["target"]),
            gripper_width=float(row["gripper_width"]), q=(), dq=(), tau=(),
        )
