"""cell replay-driver: a recorded run of the shipped single-arm cell (2 cycles, seed 0) played
back as the live driver; `cell run --driver external` against it goes through the recorded
firings, decisions and times; the probe passes it; it answers commands per the protocol."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from bus.errors import CommandError
from bus.keys import CellKeys
from bus.liveliness import declare_token
from bus.lockstep import HeartbeatSender
from bus.messages import (
    ArmState,
    FtTare,
    GuardedMove,
    InfoRequest,
    Injection,
    InjectRequest,
    ResetRequest,
    SimClock,
)
from bus.probe import run as probe
from bus.pubsub import subscribe
from bus.rpc import CommandClient
from bus.testing import free_port, loopback_pair
from controller.observe.replay_driver import (
    RecordedCommand,
    ReplayDriver,
    ReplayError,
    infer_ids,
    load_run,
)
from tests.waiting import queryable_known, subscriber_known, wait_until

ROOT = Path(__file__).resolve().parent.parent
CELL_FILE = ROOT / "cells" / "pih_single_arm.yaml"
CELL = "pih_single_arm"
KEYS = CellKeys(CELL)


def _cell(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def _run_dir(runs: Path) -> Path:
    (run,) = [p for p in runs.iterdir() if p.is_dir()]
    return run


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recorded `cell run` of the shipped cell: 2 cycles, seed 0, with the simulator."""
    runs = tmp_path_factory.mktemp("recorded")
    p = _cell("run", str(CELL_FILE), "--cycles", "2", "--seed", "0", "--endpoint", f"tcp/127.0.0.1:{free_port()}",
              "--runs", str(runs), "--no-progress")
    assert p.returncode == 0, p.stderr
    return _run_dir(runs)


def _firings(run: Path) -> list[tuple[Any, ...]]:
    out = []
    for line in (run / "events.jsonl").read_text(encoding="utf-8").splitlines():
        r = json.loads(line)
        if r["type"] == "firing":
            out.append((r["cycle"], r["name"], r["t"], json.dumps(r["consumed"], sort_keys=True),
                        json.dumps(r["produced"], sort_keys=True)))
        elif r["type"] == "decision":
            out.append((r["cycle"], "decision " + r["name"], r["t"], r["label"], r["confidence"]))
    return out


def test_the_recording_reads_as_cycles(recorded: Path) -> None:
    rec = load_run(recorded)
    assert (rec.cell_id, rec.driver, rec.kind) == (CELL, "sim", "sim")
    assert rec.arms == ["arm"] and rec.sensors == {"fixture": None, "wrist": "arm"}
    assert (round(rec.ft_rate_hz), rec.batch, round(rec.state_rate_hz)) == (1000, 10, 100)
    assert [c.seed for c in rec.cycles] == [0, 1]
    for c in rec.cycles:
        assert c.batches[0].t == pytest.approx(0.01) and c.commands["arm"]
        # every command id the recorded states show belongs to a recorded command of the cycle
        rids = {x.rid for x in c.commands["arm"]}
        shown = {row["cmd_id"] for b in c.batches for _, row in b.states if row["cmd_id"]}
        assert shown and shown <= rids
        # a log without ids (older runs) gets them from the states; they agree with the logged ones
        cmds = c.commands["arm"]
        bare = [RecordedCommand(x.t, x.arm, x.msg) for x in cmds]
        infer_ids(bare, sorted(shown), "test")
        assert [x.rid for x in bare] == [x.rid for x in cmds]


def test_cell_run_against_the_replay_follows_the_recorded_markings(recorded: Path, tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    driver = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "replay-driver", str(recorded),
                               "--endpoint", ep], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        p = _cell("run", str(CELL_FILE), "--cycles", "2", "--seed", "0", "--endpoint", ep, "--runs", str(tmp_path),
                  "--no-progress", "--no-record", "--driver", "external")
        assert p.returncode == 0, p.stderr
    finally:
        driver.send_signal(signal.SIGTERM)
        _out, err = driver.communicate(timeout=30)
    assert driver.returncode == 0, err
    assert "diverged" not in err and "replay-driver: cycle 1" in err, err
    replayed = _run_dir(tmp_path)
    assert not (replayed / "sim.log").exists()  # no simulator was started
    want = _firings(recorded)
    assert len([f for f in want if not f[1].startswith("decision")]) >= 10
    assert _firings(replayed) == want
    a = json.loads((recorded / "summary.json").read_text())
    b = json.loads((replayed / "summary.json").read_text())
    assert (b["outcomes"], b["mean_steps"], b["success_ratio"]) == (a["outcomes"], a["mean_steps"], a["success_ratio"])


@contextmanager
def serving(recorded: Path, session: Any, **kw: Any) -> Iterator[ReplayDriver]:
    node = ReplayDriver(load_run(recorded), session, **kw)
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        node.stopping.set()
        node.wake()
        thread.join(10)
        node.close()


def test_the_probe_passes_the_replay_driver(recorded: Path) -> None:
    with loopback_pair() as (a, b, _port), serving(recorded, a):
        report, _ = probe(b, CELL, seconds=1.0, wait=5.0)
    assert report["drivers"] == ["sim"]
    # rates are checked against half the advertised figure; a loaded machine may be slower
    assert [p for p in report["problems"] if "/s, advertised" not in p] == []
    assert report["keys"][KEYS.ft("wrist")]["messages"] > 20
    assert report["keys"][KEYS.sim_clock]["time_backwards"] == 0


def test_commands_and_sim_keys_are_answered_per_the_protocol(recorded: Path) -> None:
    with loopback_pair() as (a, b, _port), serving(recorded, a) as node:
        # the driver's queryables reach b's session a moment after it serves them; the timeouts
        # below only bound a failure (a loaded machine answers slower)
        queryable_known(b, KEYS.hw_info("sim"))
        queryable_known(b, KEYS.sim_inject)
        info = CommandClient(b, KEYS.hw_info("sim"), timeout=10.0).call(InfoRequest(id=0))
        assert info.kind == "sim" and [s.name for s in info.sensors] == ["fixture", "wrist"]
        arm = CommandClient(b, KEYS.arm_cmd("arm"), timeout=10.0)
        reply = next(iter(b.get(KEYS.arm_cmd("arm"), payload=b'{"msg":"arm.stop","v":1,"id":"x"}', timeout=10.0)))
        assert reply.err is not None and b'"malformed"' in reply.err.payload.to_bytes()
        with pytest.raises(CommandError) as err:
            arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0), guard="max", f_limit=8.0, sensor="nope"))
        assert err.value.code == "rejected" and err.value.reason.startswith("sensor:")
        inject = CommandClient(b, KEYS.sim_inject, timeout=10.0)
        with pytest.raises(CommandError) as err:
            inject.call(InjectRequest(id=0, seed=7))
        assert err.value.code == "rejected" and "the run recorded seeds 0, 1; 0 played" in err.value.reason
        with pytest.raises(CommandError) as err:
            inject.call(InjectRequest(id=0, seed=0, hole_offset_m=(0.0, 0.0)))
        assert err.value.code == "rejected" and err.value.reason.startswith("hole_offset_m:")
        want = node.rec.cycles[0].injection
        assert inject.call(InjectRequest(id=0, seed=0)) == Injection.from_dict(want)
        # a reset starts recorded cycle 0 at sim time 0; its first motion carries our command id
        states: list[ArmState] = []
        clocks: list[SimClock] = []
        subs = [subscribe(b, KEYS.arm_state("arm"), ArmState, lambda _k, m: states.append(m)),
                subscribe(b, KEYS.sim_clock, SimClock, lambda _k, m: clocks.append(m))]
        subscriber_known(a, KEYS.arm_state("arm"))
        subscriber_known(a, KEYS.sim_clock)
        # heartbeats keep the driver's watchdog fed, as a controller's do: without them the
        # replay holds 0.1 s of driver time after our command, before the recorded states that
        # show it when the recorded controller sent it later in its cycle (seen under load)
        heart = HeartbeatSender(b, KEYS).start()
        done = CommandClient(b, KEYS.sim_reset, timeout=5.0).call(ResetRequest(id=0, seed=None))
        assert (done.t, done.cycle) == (0.0, 1) and done.injection == Injection.from_dict(want)
        first = node.rec.cycles[0].commands["arm"][0]
        assert first.msg == "arm.guarded_move"
        ack = arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.02, 0.0, 0.0, 0.0), guard="max", f_limit=8.0))
        CommandClient(b, KEYS.ft_cmd("wrist"), timeout=10.0).call(FtTare(id=0))
        mine = wait_until(lambda: next((s for s in states if s.cmd_id == ack.id), None), 10.0,
                          "a replayed state carrying the live command id")
        assert mine.status == "guarded" and mine.t < 0.5
        assert all(s.cmd_id in (0, ack.id) for s in states)  # never a recorded id
        assert clocks and min(c.t for c in clocks if c.t <= mine.t) == pytest.approx(0.01)
        heart.close()
        for s in subs:
            s.close()
        reset = CommandClient(b, KEYS.sim_reset, timeout=5.0)
        assert reset.call(ResetRequest(id=0, seed=None)).cycle == 2
        with pytest.raises(CommandError) as err:
            reset.call(ResetRequest(id=0, seed=None))
        assert err.value.code == "rejected" and "all 2 recorded cycles" in err.value.reason
        # a new controller replays the recording from its first cycle
        token = declare_token(b, KEYS.alive_controller)
        try:
            wait_until(lambda: node.gate.active, 5.0, "the replay to see the controller")
            assert reset.call(ResetRequest(id=0, seed=None)).cycle == 1
        finally:
            token.undeclare()


def test_a_run_without_a_recording_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match=r"run\.mcap: no recording"):
        load_run(tmp_path)
    p = _cell("replay-driver", str(tmp_path), timeout=60)
    assert p.returncode != 0
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("cell: error: ") and "run.mcap" in p.stderr, p.stderr


def test_the_command_gate_holds_the_replay_until_the_recorded_command_comes(recorded: Path) -> None:
    """No batch after the time the run log says the first command was sent goes out before
    that command; a controller that never sends it is reported as diverged."""
    import time

    with loopback_pair() as (a, b, _port), serving(recorded, a, gate_timeout_s=0.5) as node:
        first = node.rec.cycles[0].commands["arm"][0]
        clocks: list[tuple[float, float]] = []
        sub = subscribe(b, KEYS.sim_clock, SimClock, lambda _k, m: clocks.append((time.monotonic(), m.t)))
        subscriber_known(a, KEYS.sim_clock)
        CommandClient(b, KEYS.sim_reset, timeout=5.0).call(ResetRequest(id=0, seed=0))
        wait_until(lambda: node.diverged, 10.0, "the gate to time out")
        # (the clocks before the reset are those of the run's first epoch, many seconds on)
        wait_until(lambda: any(first.t + 0.05 < t < 1.0 for _w, t in clocks), 10.0, "the replay to go on")
        sub.close()
    after_reset = [(w, t) for w, t in clocks if t < 1.0]
    held = next(w for w, t in after_reset if t == pytest.approx(first.t))
    released = next(w for w, t in after_reset if t > first.t + 1e-9)
    assert released - held >= 0.4  # the gate's 0.5 s, less the wall pacing's batch
    assert "diverged from the recording" in node.diverged[0]
