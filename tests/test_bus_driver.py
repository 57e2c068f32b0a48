"""bus.driver.DriverNode: a driver in one class. The example of docs/protocol.md section 14 is
imported from the document and run on real Zenoh sessions: the probe passes it, commands are
validated on Zenoh threads and applied by the owner thread, the watchdog holds, and hw.info's
versions come from the codec."""

from __future__ import annotations

import importlib.util
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from bus.codec import spoken
from bus.driver import DRIVER_MESSAGES, DriverNode, needed_messages
from bus.errors import CommandError
from bus.keys import PROTOCOL_VERSION, CellKeys
from bus.messages import (
    ArmState,
    FtTare,
    GuardedMove,
    Heartbeat,
    ImpedanceTarget,
    InfoRequest,
    Stop,
)
from bus.probe import run as probe
from bus.pubsub import Publisher, subscribe
from bus.rpc import CommandClient
from bus.testing import loopback_pair
from tests.waiting import wait_until

CELL = "drivertest"
KEYS = CellKeys(CELL)


def _toy_class(repo_root: Path, tmp_path: Path) -> type:
    doc = (repo_root / "docs" / "protocol.md").read_text(encoding="utf-8")
    section = doc[doc.index("## 14. Writing a driver in one class"):doc.index("## 15.")]
    blocks = re.findall(r"```python\n(.*?)\n```", section, flags=re.S)
    assert len(blocks) == 1, "section 14 shows one complete driver"
    path = tmp_path / "toy_driver.py"
    path.write_text(blocks[0] + "\n", encoding="utf-8")
    spec = importlib.util.spec_from_file_location("toy_driver", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ToyArm


@contextmanager
def running(cls: type, session: Any) -> Iterator[Any]:
    node = cls(session, CELL)
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        node.stopping.set()
        node.wake()
        thread.join(10)
        node.close()


class _States:
    def __init__(self, session: Any) -> None:
        self.last: ArmState | None = None
        self.sub = subscribe(session, KEYS.arm_state("arm"), ArmState, self._keep)

    def _keep(self, _key: str, msg: ArmState) -> None:
        self.last = msg


def test_the_documented_driver_passes_the_probe(repo_root: Path, tmp_path: Path) -> None:
    toy = _toy_class(repo_root, tmp_path)
    with loopback_pair() as (a, b, _port), running(toy, a):
        report, _ = probe(b, CELL, seconds=1.0, wait=5.0)
        info = CommandClient(b, KEYS.hw_info("toy"), timeout=2.0).call(InfoRequest(id=0))
    assert report["drivers"] == ["toy"]
    # rates are checked against half the advertised figure; a loaded machine may be slower
    assert [p for p in report["problems"] if "/s, advertised" not in p] == []
    assert report["keys"][KEYS.arm_state("arm")]["messages"] > 20
    assert info.protocol == PROTOCOL_VERSION
    ours = spoken()
    assert info.messages == {m: ours[m] for m in DRIVER_MESSAGES}


def test_commands_are_validated_then_applied_by_the_owner_thread(repo_root: Path, tmp_path: Path) -> None:
    toy = _toy_class(repo_root, tmp_path)
    with loopback_pair() as (a, b, _port), running(toy, a) as node:
        states = _States(b)
        arm = CommandClient(b, KEYS.arm_cmd("arm"), timeout=2.0)
        wait_until(lambda: states.last is not None, 5.0, "a first arm state")
        pose = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0)
        with pytest.raises(CommandError) as err:  # the hook's own limit: refused, nothing moves
            arm.call(ImpedanceTarget(id=0, pose=pose, stiffness=(5000.0,) * 6, damping=(10.0,) * 6))
        assert err.value.code == "rejected" and err.value.reason.startswith("stiffness[2]")
        with pytest.raises(CommandError) as err:  # a driver may refuse a whole kind of command
            arm.call(GuardedMove(id=0, twist=(0.0, 0.0, -0.01, 0.0, 0.0, 0.0), guard="max", f_limit=5.0))
        assert err.value.code == "unsupported"
        reply = next(iter(b.get(KEYS.arm_cmd("arm"), payload=b'{"msg":"arm.stop","v":1}', timeout=2.0)))
        assert reply.err is not None and b"malformed" in reply.err.payload.to_bytes()
        assert node.cmd_id == 0 and node.target_z == pytest.approx(0.2)
        # a heartbeat feed keeps the watchdog from holding while the arm moves
        hb = Publisher(b, KEYS.ctl_heartbeat, Heartbeat)
        stop_feed = threading.Event()

        def feed() -> None:
            while not stop_feed.wait(0.01):
                hb.put(Heartbeat(seq=1, t_ack=0.0, wall=0.0))

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        try:
            ack = arm.call(ImpedanceTarget(id=0, pose=pose, stiffness=(2000.0,) * 6, damping=(10.0,) * 6))
            st = wait_until(lambda: states.last if states.last and states.last.cmd_id == ack.id else None,
                            5.0, "the state of the accepted command")
            assert st.status == "holding" and st.target[2] == pytest.approx(0.3)
            wait_until(lambda: states.last is not None and states.last.pose[2] > 0.29, 5.0, "the arm to get there")
            tare = CommandClient(b, KEYS.ft_cmd("wrist"), timeout=2.0).call(FtTare(id=0))
            assert tare.detail == {}
            assert states.last.status == "holding"
        finally:
            stop_feed.set()
            feeder.join()
            hb.close()
        # no heartbeat and no command for 100 ms: the watchdog holds, the next command resumes
        wait_until(lambda: states.last is not None and states.last.status == "watchdog", 5.0, "the watchdog")
        stop = arm.call(Stop(id=0))
        wait_until(lambda: states.last is not None and states.last.cmd_id == stop.id and states.last.status == "stopped",
                   5.0, "the stop to be applied")
        states.sub.close()


def test_a_driver_must_write_every_abstract_hook() -> None:
    class Half(DriverNode):
        def info(self) -> Any:  # the motion hooks are missing
            raise AssertionError

    with pytest.raises(TypeError, match="abstract"):
        Half(None, CELL, driver="half")  # type: ignore[abstract, arg-type]
    assert set(DriverNode.__abstractmethods__) == {
        "info", "on_impedance", "on_guarded", "on_stop", "on_gripper", "on_tare", "on_watchdog"}


def test_needed_messages_follow_the_kind_and_the_cameras() -> None:
    assert needed_messages("real", False) == DRIVER_MESSAGES
    assert "camera.snapshot" in needed_messages("real", True)
    sim = needed_messages("sim", True)
    assert {"sim.clock", "sim.reset_done", "camera.request"} <= set(sim)
    assert set(sim) <= set(spoken())


def test_a_halt_publication_stops_the_arm_without_a_command(repo_root: Path, tmp_path: Path) -> None:
    """The safety stop's fast path: an ``arm.stop`` published on ``hw/arm/<arm>/halt`` is applied
    like the command, with no query (no reply either: the controller also sends the command)."""
    toy = _toy_class(repo_root, tmp_path)
    with loopback_pair() as (a, b, _port), running(toy, a):
        states = _States(b)
        wait_until(lambda: states.last is not None, 5.0, "a first arm state")
        halt = Publisher(b, KEYS.arm_halt("arm"), Stop)
        try:
            # published until seen: the driver's subscription may not have reached b yet
            wait_until(lambda: halt.put(Stop(id=77)) or (states.last is not None and states.last.cmd_id == 77),
                       5.0, "the halt to be applied", every=0.05)
            assert states.last.status == "stopped"
        finally:
            halt.close()
            states.sub.close()
