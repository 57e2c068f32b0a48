"""The cell controller against the real simulator, over real Zenoh on loopback.

One sim process serves the module; each test builds its own controller (the sim resets per
cycle and follows whichever controller is connected).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bus.errors import CommandError
from bus.keys import CellKeys
from bus.messages import ArmState, ControllerCommand, Marking
from bus.pubsub import subscribe, subscribe_state
from bus.rpc import CommandClient
from bus.session import open_session
from bus.testing import free_port
from controller.cellfile import load_cell
from controller.controller import Controller
from controller.lifecycle import State
from controller.runlog import read_events
from controller.simproc import SimProcess
from controller.validate import check_loaded
from waiting import eventually

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"
KEYS = CellKeys("pih_single_arm")

pytestmark = pytest.mark.slow


def make_controller(session, tmp_path: Path, over_limit: bool = False, **overrides) -> Controller:
    cell = load_cell(CELL)
    if over_limit:  # a limit below the skills' own forces, on purpose: the fault is the test
        for skill in cell.spec.skills.values():
            skill.allow_over_limit = "test: the cell's limit is lowered to trip it"
    for path, value in overrides.items():
        obj = cell.spec
        *parents, last = path.split(".")
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, last, value)
    models, problems = check_loaded(cell)
    assert problems == []
    ctl = Controller(cell, session, models, runs_root=tmp_path)
    assert ctl.wait_for_driver(30)
    return ctl


def run_in_thread(ctl: Controller, **kw) -> tuple[threading.Thread, list]:
    out: list = []
    th = threading.Thread(target=lambda: out.extend(ctl.run(**kw)), daemon=True)
    th.start()
    return th, out


def wait_for(pred, timeout: float = 30.0, every: float = 0.01) -> bool:
    return eventually(pred, timeout, every=every)


def active(ctl: Controller) -> list[str]:
    with ctl.runtime.lock:
        return [a.skill.name for a in ctl.host.active]


def test_full_cycle_reaches_an_outcome_and_logs_everything(session, tmp_path: Path) -> None:
    markings: list[Marking] = []
    sub = subscribe_state(session, KEYS.ctl_marking, Marking, lambda _k, m: markings.append(m))
    with make_controller(session, tmp_path) as ctl:
        results = ctl.run(cycles=1, seed=3)
        run_dir = ctl.log.run_dir
    sub.close()
    (r,) = results
    # the shipped cell and its DNNs insert seed 3's 4 mm error (lock-step: the same every run)
    assert r.outcome == "success" and r.success, r.reason
    assert r.steps >= 5  # contact, classified, oriented, lateral, ... at least
    assert r.truth["cycle"] >= 0 and "inserted" in r.truth
    events = list(read_events(run_dir))
    kinds = {e["type"] for e in events}
    assert {"lifecycle", "cycle", "firing", "decision", "skill", "command", "cycle.end"} <= kinds
    fired = [e["name"] for e in events if e["type"] == "firing"]
    assert fired[:2] == ["t1_contact", "t1_classified"]
    assert any(m.places for m in markings)
    assert (run_dir / "cell.yaml").exists()
    models = json.loads((run_dir / "models.json").read_text())
    assert len(models["orientation"]["sha256"]) == 64
    assert [e["new"] for e in events if e["type"] == "lifecycle"][-1] == "done"


def test_pause_holds_the_marking_and_resume_continues_the_skill(session, tmp_path: Path) -> None:
    states: list[ArmState] = []
    sub = subscribe(session, KEYS.arm_state("arm"), ArmState, lambda _k, m: states.append(m))
    client = CommandClient(session, KEYS.ctl_cmd, timeout=5)
    with make_controller(session, tmp_path) as ctl:
        th, results = run_in_thread(ctl, cycles=1, seed=5)
        assert wait_for(lambda: active(ctl) == ["approach"] and ctl.t > 0.5)
        client.call(ControllerCommand(id=0, command="pause"))
        assert ctl.lifecycle.state is State.PAUSED
        with ctl.runtime.lock:
            skill = ctl.host.active[0].skill
            marking = ctl.marking_snapshot()
        t_pause = ctl.t
        assert wait_for(lambda: states and states[-1].status == "stopped")
        assert wait_for(lambda: ctl.t > t_pause + 0.3)  # let the stop settle
        z_stopped = states[-1].pose[2]
        assert wait_for(lambda: ctl.t > t_pause + 0.8)  # the sim keeps running, the arm holds
        assert abs(states[-1].pose[2] - z_stopped) < 3e-4
        assert ctl.marking_snapshot() == marking
        with pytest.raises(CommandError, match="not running"):
            client.call(ControllerCommand(id=0, command="pause"))
        client.call(ControllerCommand(id=0, command="resume"))
        assert ctl.lifecycle.state is State.RUNNING
        with ctl.runtime.lock:
            assert ctl.host.active and ctl.host.active[0].skill is skill  # the same skill continues
        th.join(timeout=120)
        # a paused and resumed approach goes on to the same insertion
        assert results and results[0].outcome == "success", results[0].reason if results else None
        travelled = next(s for s in results[0].skills if s["name"] == "approach")["data"]["travelled_m"]
        assert 0.035 < travelled < 0.05  # one approach, not restarted from scratch
    sub.close()
    client.close()


def test_step_fires_one_transition_while_paused(session, tmp_path: Path) -> None:
    client = CommandClient(session, KEYS.ctl_cmd, timeout=5)
    with make_controller(session, tmp_path) as ctl:
        th, _ = run_in_thread(ctl, cycles=1, seed=6)
        with pytest.raises(CommandError, match="paused"):
            assert wait_for(lambda: ctl.lifecycle.state is State.RUNNING)
            client.call(ControllerCommand(id=0, command="step"))
        assert wait_for(lambda: active(ctl) == ["settle"])
        client.call(ControllerCommand(id=0, command="pause"))
        with ctl.runtime.lock:
            ctl.host.active[0].run.finish("skill.done", {"wrench": {"wrist": [0.0] * 6, "fixture": [0.0] * 6}})
        ack = client.call(ControllerCommand(id=0, command="step"))
        assert ack.detail["fired"] == "t1_classified"
        ack = client.call(ControllerCommand(id=0, command="step"))
        assert ack.detail["fired"] is None  # s2_orient's skill is paused: nothing else can fire
        client.call(ControllerCommand(id=0, command="abort"))
        th.join(timeout=30)
    client.close()


def test_abort_cancels_skills_and_stops_the_arm(session, tmp_path: Path) -> None:
    states: list[ArmState] = []
    sub = subscribe(session, KEYS.arm_state("arm"), ArmState, lambda _k, m: states.append(m))
    client = CommandClient(session, KEYS.ctl_cmd, timeout=5)
    with make_controller(session, tmp_path) as ctl:
        th, results = run_in_thread(ctl, cycles=3, seed=7)
        assert wait_for(lambda: active(ctl) == ["approach"] and ctl.t > 0.3)
        client.call(ControllerCommand(id=0, command="abort", reason="test"))
        th.join(timeout=30)
        assert [r.outcome for r in results] == ["aborted"]  # no further cycles
        assert active(ctl) == []
        assert wait_for(lambda: states and states[-1].status == "stopped")
        assert ctl.lifecycle.state is State.DONE
    sub.close()
    client.close()


def test_swap_accepted_refused_and_invalid_commands(session, tmp_path: Path) -> None:
    client = CommandClient(session, KEYS.ctl_cmd, timeout=5)
    with make_controller(session, tmp_path) as ctl:
        ack = client.call(ControllerCommand(id=0, command="swap", transition="t1_classified", classifier="orientation_dnn"))
        assert ack.detail == {"transition": "t1_classified", "classifier": "orientation_dnn"}
        assert ctl.guards.bound("t1_classified", "orientation") == "orientation_dnn"
        ack = client.call(ControllerCommand(id=0, command="swap", transition="t1_classified", classifier="orientation"))
        # the centering classifier answers moves (+x, ...), not the classes 0..7 the net expects
        with pytest.raises(CommandError, match="rejected: swap: classifier 'centering' can answer"):
            client.call(ControllerCommand(id=0, command="swap", transition="t1_classified", classifier="centering"))
        with pytest.raises(CommandError, match="does not define"):
            client.call(ControllerCommand(id=0, command="swap", transition="t1_classified", classifier="nope"))
        with pytest.raises(CommandError, match="calls no classifier"):
            client.call(ControllerCommand(id=0, command="swap", transition="t2_oriented", classifier="orientation"))
        assert ctl.guards.bound("t1_classified", "orientation") == "orientation"
        # a command that does not validate is refused before anything looks at it
        replies = list(session.get(KEYS.ctl_cmd, payload=b'{"msg": "ctl.command", "v": 1, "id": 9, "command": "fly"}'))
        assert replies and replies[0].err is not None
        assert b"malformed" in replies[0].err.payload.to_bytes()
        with pytest.raises(CommandError, match="resume: not paused"):
            client.call(ControllerCommand(id=0, command="resume"))
        assert ctl.lifecycle.state is State.IDLE
        events = list(read_events(ctl.log.run_dir))
        assert any(e["type"] == "swap" for e in events)
    client.close()


def test_force_limit_fault_stops_and_fails_the_cycle(session, tmp_path: Path) -> None:
    states: list[ArmState] = []
    sub = subscribe(session, KEYS.arm_state("arm"), ArmState, lambda _k, m: states.append(m))
    with make_controller(session, tmp_path, **{"safety.force_limit_n": 6.0}, over_limit=True) as ctl:
        (r,) = ctl.run(cycles=1, seed=8)
        assert r.outcome == "fault" and "force" in r.reason and "above 6 N" in r.reason
        assert wait_for(lambda: states and states[-1].status == "stopped")
        events = list(read_events(ctl.log.run_dir))
        fault = next(i for i, e in enumerate(events) if e["type"] == "error" and e["name"] == "safety")
        # the stop went out before anything else was done about the fault
        assert events[fault - 1]["type"] == "command" and events[fault - 1]["msg"] == "arm.stop"
        stopped = next(m for m in states if m.status == "stopped")
        assert stopped.t - events[fault]["t"] <= 0.05  # applied within the lock-step lookahead
        assert any(e["type"] == "lifecycle" and e["new"] == "faulted" for e in events)
    sub.close()


def test_kill_9_keeps_the_event_log(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    # a port of its own: on the module's sim endpoint the run would refuse to start (another
    # driver of the cell is there), as it should
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.cli.main", "run", str(CELL), "--cycles", "20", "--endpoint",
         endpoint, "--runs", str(runs), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        assert wait_for(lambda: any(runs.glob("*/events.jsonl")) and
                        sum(1 for _ in next(runs.glob("*/events.jsonl")).open()) > 30, timeout=60)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    # the sim it started notices its parent died and exits; the log is intact up to the kill
    (log,) = runs.glob("*/events.jsonl")
    events = list(read_events(log))
    assert len(events) > 30
    assert [e["seq"] for e in events] == list(range(len(events)))


def test_stale_sensor_stops_and_faults_within_the_timeout(tmp_path: Path) -> None:
    """A driver that goes silent (here: the sim process frozen with SIGSTOP) trips the stale
    sensor watchdog: stop sent, cycle failed, within the timeout."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    sim = SimProcess(CELL, cell_id="pih_single_arm", endpoint=ep, log_path=tmp_path / "sim.log").start()
    s = open_session({"endpoint": ep})
    try:
        # 1 s, not less: on a loaded 2-core machine the lock-stepped sim itself can pause for
        # a few hundred ms, and the watchdog must trip on the freeze, not before it
        with make_controller(s, tmp_path, **{"safety.stale_sensor_s": 1.0}) as ctl:
            th, results = run_in_thread(ctl, cycles=1, seed=9)
            assert wait_for(lambda: active(ctl) == ["approach"] and ctl.t > 0.3)
            frozen = time.monotonic()
            os.kill(sim.proc.pid, signal.SIGSTOP)
            try:
                th.join(timeout=10)
                took = time.monotonic() - frozen
            finally:
                os.kill(sim.proc.pid, signal.SIGCONT)
            (r,) = results
            assert r.outcome == "fault" and "no sample" in r.reason
            assert 1.0 <= took < 2.5
            events = list(read_events(ctl.log.run_dir))
            fault = next(i for i, e in enumerate(events) if e["type"] == "error" and e["name"] == "safety")
            assert events[fault - 1]["type"] == "command" and events[fault - 1]["msg"] == "arm.stop"
    finally:
        s.close()
        sim.stop()


def test_estop_stops_everything_and_ends_the_run_faulted(session, tmp_path: Path) -> None:
    states: list[ArmState] = []
    sub = subscribe(session, KEYS.arm_state("arm"), ArmState, lambda _k, m: states.append(m))
    client = CommandClient(session, KEYS.ctl_cmd, timeout=5)
    with make_controller(session, tmp_path) as ctl:
        th, results = run_in_thread(ctl, cycles=3, seed=10)
        assert wait_for(lambda: active(ctl) == ["approach"] and ctl.t > 0.3)
        client.call(ControllerCommand(id=0, command="estop", reason="test"))
        th.join(timeout=30)
        assert [r.outcome for r in results] == ["estop"]
        assert ctl.lifecycle.state is State.FAULTED and "estop" in ctl.lifecycle.reason
        assert wait_for(lambda: states and states[-1].status == "stopped")
    sub.close()
    client.close()
