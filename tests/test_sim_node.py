"""The sim as a bus driver: a real ``python -m sim`` process, real Zenoh on loopback."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from bus.codec import spoken
from bus.driver import needed_messages
from bus.errors import CommandError
from bus.keys import PROTOCOL_VERSION, CellKeys
from bus.liveliness import LivelinessWatcher, declare_token
from bus.lockstep import HeartbeatSender
from bus.messages import (
    ArmState,
    CameraRequest,
    FtTare,
    Gripper,
    GroundTruth,
    GuardedMove,
    Heartbeat,
    ImpedanceTarget,
    InfoRequest,
    InjectRequest,
    ResetRequest,
    SimClock,
    Stop,
    WrenchBatch,
)
from bus.pubsub import Publisher, subscribe
from bus.rpc import CommandClient
from bus.session import loopback, open_session
from bus.testing import free_port
from controller.cellfile import load_cell
from controller.simproc import sim_config, write_config
from waiting import eventually

ROOT = Path(__file__).resolve().parent.parent
CELL_ID = "simtest"
KEYS = CellKeys(CELL_ID)


class Sim:
    """A running sim process and a client session connected to it."""

    def __init__(self, cell: str, *extra: str) -> None:
        self.port = free_port()
        # the sim reads no cell file: it gets the validated hardware block as JSON on stdin
        config = sim_config(load_cell(ROOT / "cells" / cell))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sim", "--config", "-", "--listen", f"tcp/127.0.0.1:{self.port}",
             "--cell-id", CELL_ID, *extra],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        write_config(self.proc, config)
        self.session = open_session(loopback(self.port, listen=False))
        self.watch = LivelinessWatcher(self.session, KEYS.alive_driver("sim"))
        if not self.watch.wait(KEYS.alive_driver("sim"), timeout=60):
            self.close()
            raise RuntimeError("the sim did not come up")
        self.latest: dict[str, object] = {}
        self.lock = threading.Lock()
        self.subs = [
            subscribe(self.session, KEYS.sim_clock, SimClock, self._keep),
            subscribe(self.session, KEYS.all_arm_states, ArmState, self._keep),
            subscribe(self.session, KEYS.sim_truth, GroundTruth, self._keep),
        ]

    def _keep(self, key: str, msg: object) -> None:
        with self.lock:
            self.latest[key] = msg

    def get(self, key: str, timeout: float = 10.0) -> object:
        def latest() -> object:
            with self.lock:
                return self.latest.get(key)

        if not eventually(lambda: latest() is not None, timeout):
            raise TimeoutError(key)
        return latest()

    def client(self, key: str, timeout: float = 5.0) -> CommandClient:
        return CommandClient(self.session, key, timeout=timeout)

    def reset(self, seed: int) -> object:
        return self.client(KEYS.sim_reset, 30).call(ResetRequest(id=0, seed=seed))

    def close(self) -> None:
        for s in getattr(self, "subs", []):
            s.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.session.close()


@pytest.fixture(scope="module")
def sim() -> Iterator[Sim]:
    s = Sim("pih_single_arm.yaml")
    try:
        yield s
    finally:
        s.close()


def _wait_for(pred, timeout: float = 10.0) -> bool:
    return eventually(pred, timeout, every=0.005)


def test_streams_and_info(sim: Sim) -> None:
    info = sim.client(KEYS.hw_info("sim")).call(InfoRequest(id=0))
    assert info.kind == "sim" and [a.name for a in info.arms] == ["arm"]
    # versions from the codec (bus.driver), not typed by hand
    assert info.protocol == PROTOCOL_VERSION
    assert info.messages == {m: spoken()[m] for m in needed_messages("sim", cameras=True)}
    assert {s.name: s.frame for s in info.sensors} == {"wrist": "tcp", "fixture": "world"}
    batches: list[WrenchBatch] = []
    sub = subscribe(sim.session, KEYS.ft("fixture"), WrenchBatch, lambda _k, m: batches.append(m))
    try:
        assert _wait_for(lambda: len(batches) >= 5)
    finally:
        sub.close()
    b = batches[-1]
    assert len(b.t) == 10 and np.allclose(np.diff(b.t), 0.001)
    # free air, tared: only noise (seed 002's sensor, ~0.4 N per axis)
    assert np.abs(np.vstack([x.wrench for x in batches])[:, :3]).max() < 3.0
    state = sim.get(KEYS.arm_state("arm"))
    assert state.status in ("holding", "watchdog") and state.pose[2] == pytest.approx(0.085, abs=1e-3)
    assert len(state.q) == 7


def test_malformed_and_rejected_commands_change_nothing(sim: Sim) -> None:
    sim.reset(1)
    arm = sim.client(KEYS.arm_cmd("arm"))
    before = sim.get(KEYS.arm_state("arm")).cmd_id
    raw = sim.session.get(KEYS.arm_cmd("arm"), payload=b'{"msg": "arm.stop", "v": 1}', timeout=5)
    reply = next(iter(raw))
    assert reply.err is not None and b"id" in reply.err.payload.to_bytes()
    with pytest.raises(CommandError) as err:
        arm.call(ImpedanceTarget(id=0, pose=(0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0), stiffness=(1000.0,) * 6, damping=(10.0,) * 6))
    assert err.value.code == "rejected" and "reach" in err.value.reason
    with pytest.raises(CommandError) as err:
        arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.5, 0.0, 0.0, 0.0), guard="max", f_limit=10.0))
    assert err.value.code == "rejected" and "twist" in err.value.reason
    with pytest.raises(CommandError) as err:
        arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0), guard="max", f_limit=10.0, sensor="nope"))
    assert "sensor" in err.value.reason
    # the arm states published 0.1 s of sim time after the refusals still show no command
    refused_at = sim.get(KEYS.arm_state("arm")).t
    assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).t > refused_at + 0.1)
    assert sim.get(KEYS.arm_state("arm")).cmd_id == before


def test_lockstep_never_runs_past_the_acknowledged_time(sim: Sim) -> None:
    sim.reset(2)
    token = declare_token(sim.session, KEYS.alive_controller)
    try:
        time.sleep(0.3)
        t1 = sim.get(KEYS.sim_clock).t
        time.sleep(0.3)
        t2 = sim.get(KEYS.sim_clock).t
        assert t2 == t1  # no heartbeat: frozen at t_ack + lookahead
        assert sim.get(KEYS.sim_clock).lockstep
        hb = Publisher(sim.session, KEYS.ctl_heartbeat, Heartbeat)
        hb.put(Heartbeat(seq=1, t_ack=t2, wall=time.time()))  # acknowledge what was published
        assert _wait_for(lambda: sim.get(KEYS.sim_clock).t > t2)
        time.sleep(0.2)
        t3 = sim.get(KEYS.sim_clock).t
        assert t3 <= t2 + 0.02 + 1e-9  # one lookahead further, then it waits again
        hb.close()
    finally:
        token.undeclare()
    assert _wait_for(lambda: sim.get(KEYS.sim_clock).t > t3 + 0.5)  # free again


def test_guarded_move_in_lockstep_then_watchdog_holds_when_the_controller_goes(sim: Sim) -> None:
    sim.reset(3)
    beats = HeartbeatSender(sim.session, KEYS).start()
    follow = subscribe(sim.session, KEYS.sim_clock, SimClock, lambda _k, m: beats.processed(m.t))
    # a clock tick of the previous cycle can arrive after the reset reply; once they are all
    # in, acknowledge from scratch (a controller does the same: drop the previous epoch)
    time.sleep(0.3)
    beats.restart(0.0)
    token = declare_token(sim.session, KEYS.alive_controller)
    try:
        arm = sim.client(KEYS.arm_cmd("arm"))
        arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0), guard="max", f_limit=10.0, timeout_s=20.0, primitive="insertion"))
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).status == "guarded")
        z0 = sim.get(KEYS.arm_state("arm")).pose[2]
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).pose[2] < z0 - 0.005, 20)
        assert sim.get(KEYS.arm_state("arm")).status == "guarded"  # heartbeats keep it going
        assert sim.get(KEYS.sim_truth).primitive == "insertion"
    finally:
        follow.close()
        beats.close()
        token.undeclare()
    # no controller, no heartbeat: 100 ms of sim time later the arm holds
    assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).status == "watchdog")
    t_hold = sim.get(KEYS.sim_clock).t
    assert _wait_for(lambda: sim.get(KEYS.sim_clock).t > t_hold + 0.2)  # let it settle
    z1 = sim.get(KEYS.arm_state("arm")).pose[2]
    t1 = sim.get(KEYS.sim_clock).t
    assert _wait_for(lambda: sim.get(KEYS.sim_clock).t > t1 + 1.0)
    # held (the guarded move would have gone 10 mm further in that second)
    assert sim.get(KEYS.arm_state("arm")).pose[2] == pytest.approx(z1, abs=5e-4)


def test_injection_shows_in_truth_and_moves_the_peg_in_the_image(sim: Sim) -> None:
    cam = sim.client(KEYS.camera("camera"), timeout=20)
    sim.reset(4)
    nominal = cam.call(CameraRequest(id=0))
    names = {p.name for p in nominal.parts}
    assert {"peg", "plate"} <= names
    peg0, plate0 = nominal.part_mask("peg"), nominal.part_mask("plate")
    assert peg0.sum() > 100 and plate0.sum() > 100
    inj = sim.client(KEYS.sim_inject).call(InjectRequest(id=0, seed=11, hole_offset_m=(0.01, 0.0)))
    assert inj.hole_offset_m == (0.01, 0.0) and inj.seed == 11
    done = sim.reset(11)
    assert done.injection == inj
    assert _wait_for(lambda: sim.get(KEYS.sim_truth).cycle == done.cycle)
    truth = sim.get(KEYS.sim_truth)
    assert truth.injection.hole_offset_m == (0.01, 0.0)
    # the world frame is the plate's: the hole is 10 mm further in +x than the arm believes,
    # so the peg, held above the believed hole, is 10 mm short of the real one
    assert truth.peg_pose[0] == pytest.approx(-0.01, abs=1e-3)
    state = sim.get(KEYS.arm_state("arm"))
    assert state.pose[0] == pytest.approx(0.0, abs=1e-3)  # the arm believes it is on target
    moved = cam.call(CameraRequest(id=0, depth=True)).part_mask("peg")
    c0 = np.argwhere(peg0).mean(axis=0)
    c1 = np.argwhere(moved).mean(axis=0)
    assert np.linalg.norm(c1 - c0) > 2.0  # pixels
    # the same seed and overrides give the same injection
    again = sim.client(KEYS.sim_inject).call(InjectRequest(id=0, seed=11, hole_offset_m=(0.01, 0.0)))
    assert again == inj


def test_stop_holds_the_measured_pose(sim: Sim) -> None:
    sim.reset(5)
    arm = sim.client(KEYS.arm_cmd("arm"))
    ack = arm.call(Stop(id=0))
    assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).cmd_id == ack.id)
    st = sim.get(KEYS.arm_state("arm"))
    assert st.status in ("stopped", "watchdog")
    assert np.allclose(st.target[:3], st.pose[:3], atol=1e-3)


def test_sigterm_exits_cleanly() -> None:
    s = Sim("pih_dual_arm.yaml")
    try:
        info = s.client(KEYS.hw_info("sim")).call(InfoRequest(id=0))
        assert [a.name for a in info.arms] == ["peg_arm", "hole_arm"]
        assert s.get(KEYS.arm_state("hole_arm")).status in ("holding", "watchdog")
        s.proc.terminate()
        assert s.proc.wait(15) == 0
    finally:
        s.close()


def test_a_burst_of_signals_still_exits_cleanly() -> None:
    """Handlers interrupt handlers: one that set a threading.Event could wait forever for the
    Event's lock, held by the code it interrupted (seen: the stop handler of a sim orphaned by
    its parent's SIGKILL, nested inside its own Event.set(); bus.stopflag)."""
    s = Sim("pih_single_arm.yaml")
    try:
        assert s.get(KEYS.arm_state("arm")).status in ("holding", "watchdog")
        for i in range(400):
            try:
                s.proc.send_signal(signal.SIGTERM if i % 2 else signal.SIGINT)
            except ProcessLookupError:  # already gone: what we want
                break
        assert s.proc.wait(20) == 0
    finally:
        s.close()


def test_tare_zeroes_the_current_reading(sim: Sim) -> None:
    inj = sim.client(KEYS.sim_inject).call(InjectRequest(id=0, seed=21, sensor_bias={"fixture": (3.0, 0.0, 0.0, 0.0, 0.0, 0.0)}))
    assert inj.sensor_bias["fixture"] == (3.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    sim.reset(21)
    batches: list[WrenchBatch] = []
    sub = subscribe(sim.session, KEYS.ft("fixture"), WrenchBatch, lambda _k, m: batches.append(m))
    try:
        assert _wait_for(lambda: len(batches) >= 20)
        assert np.vstack([b.wrench for b in batches[-10:]])[:, 0].mean() == pytest.approx(3.0, abs=0.3)
        sim.client(KEYS.ft_cmd("fixture")).call(FtTare(id=0, duration_s=0.1))
        n = len(batches)
        assert _wait_for(lambda: len(batches) >= n + 20)
        assert np.vstack([b.wrench for b in batches[-10:]])[:, 0].mean() == pytest.approx(0.0, abs=0.3)
    finally:
        sub.close()


def test_realtime_paces_to_the_wall_clock_and_its_watchdog_uses_it() -> None:
    s = Sim("pih_single_arm.yaml", "--realtime")
    try:
        c0, w0 = s.get(KEYS.sim_clock), time.monotonic()
        time.sleep(1.0)
        c1, w1 = s.get(KEYS.sim_clock), time.monotonic()
        assert c1.realtime and not c1.lockstep
        assert (c1.t - c0.t) / (w1 - w0) == pytest.approx(1.0, abs=0.25)
        # a guarded move with no heartbeat: held ~100 ms of wall time later
        arm = s.client(KEYS.arm_cmd("arm"))
        arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0), guard="max", f_limit=10.0))
        assert _wait_for(lambda: s.get(KEYS.arm_state("arm")).status == "watchdog", 5)
    finally:
        s.close()


def test_same_seed_same_trajectory_in_lockstep(sim: Sim) -> None:
    """A controller that acknowledges each clock tick and commands at a fixed sim time gets the
    same F/T samples, bit for bit, from two cycles of the same seed. It sends the command with
    its acknowledged time (the sim applies it at ``t_ack + lookahead``) and waits for the ack
    before acknowledging the tick, so no later heartbeat can overtake it."""
    beats = HeartbeatSender(sim.session, KEYS).start()
    arm = sim.client(KEYS.arm_cmd("arm"))
    run: dict = {}
    lock = threading.Lock()

    def on_clock(_k: str, m: SimClock) -> None:
        with lock:
            if not run.get("armed"):
                # ticks of the previous cycle come first on this key; the new one starts at 0.01
                if abs(m.t - 0.01) > 1e-9:
                    return
                run["armed"] = True
            if not run.get("sent") and m.t >= 0.1 - 1e-9:
                run["sent"] = True
                # with its acknowledged time, as the controller sends it: a heartbeat sent
                # before may reach the sim after the command (Zenoh orders neither way)
                arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.04, 0.0, 0.0, 0.0), guard="max", f_limit=15.0,
                                     timeout_s=5.0), t_ack=beats.t_ack)
        beats.processed(m.t)

    def on_ft(_k: str, m: WrenchBatch) -> None:
        with lock:
            if not run.get("ft_armed"):
                if abs(m.t[0] - 0.001) > 1e-9:
                    return
                run["ft_armed"] = True
            run.setdefault("ft", []).append(m.wrench.copy())

    subs = [subscribe(sim.session, KEYS.sim_clock, SimClock, on_clock),
            subscribe(sim.session, KEYS.ft("wrist"), WrenchBatch, on_ft)]
    token = declare_token(sim.session, KEYS.alive_controller)
    results = []
    try:
        for _ in range(2):
            with lock:
                run.clear()
            beats.restart(0.0)
            # the hole 4 mm off: the peg lands on the rim at ~1.1 s and presses
            sim.client(KEYS.sim_inject).call(InjectRequest(id=0, seed=42, hole_offset_m=(0.004, 0.0)))
            sim.reset(42)
            assert _wait_for(lambda: len(run.get("ft", [])) >= 150, 30)  # 1.5 s: through contact
            with lock:
                results.append(np.vstack(run["ft"][:150]))
    finally:
        token.undeclare()
        for s in subs:
            s.close()
        beats.close()
    a, b = results
    assert np.abs(a[:, 2]).max() > 5.0  # the peg reached the plate and pressed
    diff = np.flatnonzero(np.any(a != b, axis=1))
    assert diff.size == 0, f"first difference at sample {diff[0] if diff.size else None} of {len(a)}"


def test_impedance_ramp_reaches_the_target_and_gripper_releases_and_grasps() -> None:
    # A real-time sim of its own: a free-running one feeds its 100 ms watchdog with sim time
    # at each heartbeat's arrival, and at 10-20x real time a feeder thread stalled for 5-10 ms
    # of wall time on a loaded machine let it trip (seen in CI: 'watchdog', not 'holding')
    sim = Sim("pih_single_arm.yaml", "--realtime")
    try:
        _ramp_and_grip(sim)
    finally:
        sim.close()


def _ramp_and_grip(sim: Sim) -> None:
    sim.reset(6)
    hb = Publisher(sim.session, KEYS.ctl_heartbeat, Heartbeat)
    stop = threading.Event()

    def feed() -> None:  # keep the watchdog fed (a real-time sim: on the wall clock)
        while not stop.wait(0.005):
            hb.put(Heartbeat(seq=1, t_ack=0.0, wall=time.time()))

    feeder = threading.Thread(target=feed)
    feeder.start()
    try:
        arm = sim.client(KEYS.arm_cmd("arm"))
        st = sim.get(KEYS.arm_state("arm"))
        goal = (st.pose[0] + 0.01, st.pose[1], st.pose[2] + 0.02, *st.pose[3:])
        ack = arm.call(ImpedanceTarget(id=0, pose=goal, stiffness=(2000.0,) * 3 + (60.0,) * 3,
                                       damping=(250.0,) * 3 + (15.0,) * 3, ramp_s=0.3, primitive="free_air"))
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).cmd_id == ack.id)
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).status == "holding", 10)
        t_done = sim.get(KEYS.sim_clock).t
        assert _wait_for(lambda: sim.get(KEYS.sim_clock).t > t_done + 1.0)  # let the arm settle
        end = sim.get(KEYS.arm_state("arm"))
        assert end.status == "holding"
        assert np.allclose(end.target[:3], goal[:3], atol=1e-6)
        assert np.allclose(end.pose[:3], goal[:3], atol=1e-3)
        assert sim.get(KEYS.sim_truth).primitive == "free_air"
        arm.call(Gripper(id=0, action="open"))
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).gripper == "open")
        arm.call(Gripper(id=0, action="close"))
        assert _wait_for(lambda: sim.get(KEYS.arm_state("arm")).gripper in ("holding", "closed"))
    finally:
        stop.set()
        feeder.join()
        hb.close()
