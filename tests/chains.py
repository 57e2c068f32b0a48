"""A chain net: skill instances run one after another by the real controller against a sim.

Each instance (name, skill type, params) runs on the previous one's ``skill.done``; any
``skill.failed`` ends the cycle as ``failed``. Shared by the skill tests (test_skills,
test_dmp_strategy); a test reads every skill's result from the returned cycle.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import yaml

from controller.cellfile import SkillSpec, load_cell
from controller.controller import Controller

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"


def chain_net(steps: list[tuple[str, str, dict]]) -> dict:
    """The net that runs ``steps`` in order (places ``p0``.., finals ``end`` and ``broken``)."""
    places: dict = {f"p{i}": {"action": name} for i, (name, _k, _p) in enumerate(steps)}
    places["p0"]["tokens"] = 1
    places["end"], places["broken"] = {"final": "success"}, {"final": "failed"}
    transitions = {}
    for i in range(len(steps)):
        nxt = f"p{i + 1}" if i + 1 < len(steps) else "end"
        transitions[f"t{i}"] = {"in": [f"p{i}"], "out": [nxt], "on": "skill.done"}
        transitions[f"f{i}"] = {"in": [f"p{i}"], "out": ["broken"], "on": "skill.failed"}
    return {"net": "chain", "places": places, "transitions": transitions}


def run_chain(tmp_path: Path, session: object, steps: list[tuple[str, str, dict]], offset=(0.0, 0.0),
              during: Callable[[Controller], None] | None = None):  # -> controller.runtime.CycleResult
    """Run ``steps`` through the controller from the cell's home pose, the hole ``offset`` (m)
    from where the arm believes it is; ``during(ctl)`` is called on this thread while the
    cycle runs on another. Returns the cycle's result."""
    cell = load_cell(CELL)
    cell.spec.skills = {name: SkillSpec(type=kind, params=params) for name, kind, params in steps}
    cell.spec.classifiers = {}
    # a loaded machine can stall the lock-stepped sim for seconds of wall time (a stale-sensor
    # fault at the shipped cell's 2 s): not what these tests are about
    cell.spec.safety.stale_sensor_s = 30.0
    net = tmp_path / "chain.yaml"
    net.write_text(yaml.safe_dump(chain_net(steps)))
    with Controller(cell, session, {}, runs_root=tmp_path / "runs", net=net) as ctl:
        assert ctl.wait_for_driver(30)
        ctl.lifecycle.apply("start")
        if during is None:
            return ctl.run_cycle(0, 11, offset)
        out: list = []
        th = threading.Thread(target=lambda: out.append(ctl.run_cycle(0, 11, offset)), daemon=True)
        th.start()
        try:
            during(ctl)
        finally:
            th.join(timeout=120)
        assert out, "the cycle did not end"
        return out[0]


def pause_when(ctl: Controller, ready: Callable[[], bool], what: str, paused_s: float = 0.2) -> None:
    """A ``during`` body: once ``ready()`` holds (checked under the runtime's lock every 1 ms),
    pause the cell as an operator would, let ``paused_s`` of driver time pass, and resume."""
    from bus.messages import ControllerCommand
    from waiting import wait_until

    def locked() -> bool:
        with ctl.runtime.lock:
            return ready()

    wait_until(locked, 60, what, every=0.001)
    assert ctl.runtime.on_command(ControllerCommand(id=1, command="pause"))["lifecycle"] == "paused"
    t = ctl.runtime.t
    wait_until(lambda: ctl.runtime.t >= t + paused_s, 30, f"{paused_s} s of driver time paused")
    ctl.runtime.on_command(ControllerCommand(id=2, command="resume"))
