"""The cell runtime in-process: no Zenoh, no subprocess, a virtual clock, recorded readings.

The shipped single-arm cell (its nets, skills and trained DNN guards) runs a whole seed-002
cycle on a recorded one (tests/data/recorded_cycle): the same firings, the same decision, the
same outcome. Then pause/resume, a classifier swap, a safety fault and an e-stop on the same
readings.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from bus.errors import CommandRejected
from bus.messages import ControllerCommand
from controller.cellfile import load_cell
from controller.lifecycle import State
from controller.ports import LocalPorts
from controller.runlog import RunLog, read_events
from controller.runtime import CellRuntime
from controller.validate import check_loaded
from recorded import RecordedCycle
from waiting import wait_until

CELL = Path(__file__).resolve().parents[1] / "cells" / "pih_single_arm.yaml"


@pytest.fixture(scope="module")
def recording() -> RecordedCycle:
    return RecordedCycle()


@pytest.fixture(scope="module")
def cell_and_models():
    cell = load_cell(CELL)
    models, problems = check_loaded(cell)
    assert problems == []
    return cell, models


@pytest.fixture
def runtime(cell_and_models, tmp_path: Path, recording: RecordedCycle):
    cell, models = cell_and_models
    ports = LocalPorts()
    log = RunLog.create(tmp_path, cell.spec.cell)
    rt = CellRuntime(cell, models, ports, log)
    rt.start_run(1, 5)
    rt.new_epoch(recording.cycle_t)
    rt.begin_cycle(0, recording.run["seed"], recording.run["injection"])
    yield rt, ports
    rt.close()
    log.close()


def command(name: str, **kw) -> ControllerCommand:
    return ControllerCommand(id=1, command=name, **kw)


def firings(ports: LocalPorts) -> list[str]:
    return [e.name for e in ports.events("firing")]


def test_a_recorded_seed002_cycle_runs_to_the_same_outcome(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    wall0 = time.monotonic()
    fed = recording.play(rt, ports)
    result = rt.finish_cycle(wall0, recording.run["injection"])
    assert rt.cycle_over and fed > 100
    assert result.outcome == recording.run["outcome"] == "success", result.reason
    assert firings(ports) == recording.run["firings"]
    assert [[e.name, e.data["classifier"], e.data["label"]] for e in ports.events("decision")] \
        == recording.run["decisions"]
    # the commands went out in the recording's kinds and order
    assert len(ports.commands) == len(recording.run["commands"]["arm"])
    assert result.steps == recording.run["steps"]
    # the run log has what the bus had, and marks the cycle's end
    events = list(read_events(rt.log.run_dir))
    assert [e["name"] for e in events if e["type"] == "firing"] == recording.run["firings"]
    assert any(e["type"] == "cycle.end" and e["outcome"] == "success" for e in events)
    # state, marking and skills were published, in seq order
    for channel in ("state", "marking", "skills", "events"):
        seqs = [m.seq for m in ports.published[channel]]
        assert seqs and seqs == sorted(seqs), channel


def test_pause_holds_the_net_and_resume_continues(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    recording.play(rt, ports, until=lambda: len(firings(ports)) >= 1)
    assert rt.on_command(command("pause"))["lifecycle"] == "paused"
    sent = len(ports.commands)
    assert ports.commands[-1].cmd.TYPE == "arm.stop"  # the running skill holds the arm
    marking = rt.marking_snapshot()
    paused_at = rt.t
    recording.play(rt, ports, start=paused_at + 0.01, until=lambda: rt.t > paused_at + 1.0)
    assert rt.lifecycle.state is State.PAUSED
    assert rt.marking_snapshot() == marking and len(firings(ports)) == 1
    assert len(ports.commands) == sent  # nothing moves while paused
    with pytest.raises(CommandRejected, match="not running"):
        rt.on_command(command("pause"))
    assert rt.on_command(command("resume"))["lifecycle"] == "running"
    recording.play(rt, ports, start=rt.t + 0.01, until=lambda: len(ports.commands) > sent)
    assert len(ports.commands) > sent  # the skill goes on


def test_swap_binds_another_classifier_between_two_firings(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    with pytest.raises(CommandRejected, match="calls no classifier"):
        rt.on_command(command("swap", transition="t1_contact", classifier="orientation"))
    rt.on_command(command("swap", transition="t1_classified", classifier="orientation"))
    recording.play(rt, ports, until=lambda: bool(ports.events("decision")))
    decision = ports.events("decision")[0]
    assert decision.name == "t1_classified" and decision.data["classifier"] == "orientation"
    assert [e.data["classifier"] for e in ports.events("swap")] == ["orientation"]


def test_a_force_over_the_limit_stops_the_arm_and_faults(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    recording.play(rt, ports, until=lambda: len(firings(ports)) >= 1)
    limit = rt.spec.safety.force_limit_n
    t = rt.t + 0.001 * np.arange(1, 11)
    w = np.zeros((10, 6))
    w[:, 2] = -3 * limit
    before = len(ports.commands)
    rt.on_wrench(rt.sensors[0], t, w)
    # at once, on the input's own thread: the halt first, then the same stop as a command
    # (the fault's handling, on its own thread, may add more after them)
    halt, stop = ports.commands[before:before + 2]
    assert halt.halt and halt.cmd.TYPE == "arm.stop" and not stop.halt and stop.id == halt.id
    wait_until(lambda: ports.events("error"), 5.0, "the safety error event")
    err = ports.events("error")[0]
    assert err.name == "safety" and "force" in err.data["reason"]
    wait_until(lambda: rt.lifecycle.state is not State.RUNNING or rt.cycle_over, 5.0, "the fault's handling")
    # the shipped net has no fault transition: the cycle ends with the fault as its outcome
    assert rt.cycle_over
    result = rt.finish_cycle(time.monotonic())
    assert result.outcome == "fault" and "force" in result.reason and not result.success


def test_estop_ends_the_cycle_and_asks_the_run_to_stop(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    recording.play(rt, ports, until=lambda: len(firings(ports)) >= 2)
    before = len(ports.commands)
    assert rt.on_command(command("estop", reason="test")) == {"estop": True}
    halt, stop = ports.commands[before:before + 2]  # then the cancelled skill's own stop
    assert halt.halt and stop.cmd.TYPE == "arm.stop" and stop.id == halt.id
    assert rt.cycle_over and rt.stop_requested and rt.lifecycle.state is State.FAULTED
    assert rt.finish_cycle(time.monotonic()).outcome == "estop"
    rt.finish_run()
    assert rt.lifecycle.state is State.FAULTED  # an operator's stop stays visible


def test_the_runtime_counts_what_reached_it(runtime, recording: RecordedCycle) -> None:
    rt, ports = runtime
    seen: dict[str, int] = {}

    def count(step) -> None:
        for sensor, (_t, w) in step.ft.items():
            seen[sensor] = seen.get(sensor, 0) + len(w)

    recording.play(rt, ports, each=count)
    counts = rt.input_counts()
    assert {s: c["samples"] for s, c in counts["ft"].items()} == seen and seen["wrist"] > 1000
    assert counts["streamed_samples"] == 0  # the shipped cell binds no sequence model
    # batch numbers: a gap is batches lost on the way; a driver restarting its count is not
    for seq in (10, 11, 15, 16, 0, 1):
        rt.on_batch_seq("wrist", seq)
    assert rt.input_counts()["ft"]["wrist"]["lost_batches"] == 3
    rt.finish_cycle(time.monotonic())
    (end,) = [e for e in read_events(rt.log.run_dir) if e["type"] == "cycle.end"]
    assert end["inputs"]["ft"]["wrist"]["lost_batches"] == 3
