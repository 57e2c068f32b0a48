"""The Foxglove bridge (``cell monitor CELL_ID --foxglove``): a real foxglove-sdk WebSocket server
fed over real Zenoh on loopback, read by a WebSocket client speaking Foxglove's protocol as the
Foxglove app does."""

from __future__ import annotations

import contextlib
import json
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from websockets.sync.client import connect

from bus.keys import CellKeys
from bus.messages import Marking, WrenchBatch
from bus.pubsub import Publisher, StatePublisher
from bus.testing import free_port, loopback_pair
from controller.observe.recording.bridge import Bridge, BridgeError
from waiting import subscriber_known

CELL = "fox_cell"
KEYS = CellKeys(CELL)
SUBPROTOCOL = "foxglove.sdk.v1"


def _recv_json(ws, op: str, timeout: float = 10.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = ws.recv(timeout=max(end - time.monotonic(), 0.01))
        if isinstance(msg, str):
            d = json.loads(msg)
            if d.get("op") == op:
                return d
    raise AssertionError(f"no {op} within {timeout} s")


def _advertised(ws, topic: str, timeout: float = 10.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        d = _recv_json(ws, "advertise", max(end - time.monotonic(), 0.01))
        for ch in d["channels"]:
            if ch["topic"] == topic:
                return ch
    raise AssertionError(f"{topic} not advertised")


def _message_data(ws, sub_id: int, timeout: float = 10.0) -> tuple[int, dict]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = ws.recv(timeout=max(end - time.monotonic(), 0.01))
        if isinstance(msg, bytes) and msg[0] == 0x01:  # opcode 1: message data
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            if sid == sub_id:
                return log_time, json.loads(msg[13:])
    raise AssertionError("no message data")


def _message_once_subscribed(ws, sub_id: int, put, timeout: float = 10.0) -> tuple[int, dict]:
    """The first message of subscription ``sub_id``, ``put`` again until one arrives: the server
    handles a subscribe at a moment the client cannot see, and a message put before is not sent."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        put()
        try:
            return _message_data(ws, sub_id, timeout=0.2)
        except (AssertionError, TimeoutError):
            continue
    raise AssertionError(f"no message data on subscription {sub_id} within {timeout} s")


def test_foxglove_client_sees_the_cells_marking_and_ft_live() -> None:
    with loopback_pair() as (cell, tool, _port), Bridge(tool, CELL, port=0) as bridge:
        marking = StatePublisher(cell, KEYS.ctl_marking, Marking)
        ft = Publisher(cell, KEYS.ft("wrist"), WrenchBatch)
        try:
            subscriber_known(cell, KEYS.ctl_marking)
            subscriber_known(cell, KEYS.ft("wrist"))
            marking.put(Marking(t=1.0, seq=1, places={"s1_approach": ({},)}))
            with connect(bridge.url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
                info = _recv_json(ws, "serverInfo")
                assert CELL in info["name"]
                ch = _advertised(ws, "/ctl/marking")
                assert ch["encoding"] == "json" and ch["schemaName"] == "petricell.Marking"
                assert json.loads(ch["schema"])["properties"]["active"]["type"] == "string"
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
                _log, data = _message_once_subscribed(
                    ws, 7, lambda: marking.put(Marking(t=2.0, seq=2, places={"s2_settle": ({"adj": 1},)})))
                assert data["active"] == "s2_settle" and data["places"] == {"s2_settle": [{"adj": 1}]}
                # F/T: a channel per sensor, one message per sample, for the Plot panel
                t = np.arange(10) * 0.001
                ft.put(WrenchBatch(seq=1, t=t, wrench=np.tile([0.0, 0.0, -5.0, 0, 0, 0], (10, 1))))
                fch = _advertised(ws, "/ft/wrist")
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 8, "channelId": fch["id"]}]}))
                _log, sample = _message_once_subscribed(
                    ws, 8, lambda: ft.put(WrenchBatch(seq=2, t=t + 0.01, wrench=np.tile([3.0, 4.0, 0.0, 0, 0, 0], (10, 1)))))
                assert sample["force_norm"] == pytest.approx(5.0) and sample["seq"] == 2
        finally:
            marking.close()
            ft.close()


def test_a_taken_port_is_a_clear_error() -> None:
    with loopback_pair() as (_cell, tool, _port), Bridge(tool, CELL, port=0) as first, \
            pytest.raises(BridgeError, match=f"cannot serve on 127.0.0.1:{first.port}"):
        Bridge(tool, CELL, port=first.port)


def _monitor(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", "monitor", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, needle", [
    (["*", "--foxglove"], "needs one CELL_ID"),
    ([CELL, "--foxglove", "--once"], "does not go with --once"),
    ([CELL, "--foxglove", "--port", "70000"], "must be 0..65535"),
    ([CELL, "--port", "9000"], "--port needs --foxglove"),
])
def test_monitor_foxglove_bad_arguments_exit_2(args: list[str], needle: str) -> None:
    p = _monitor(*args)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


def test_monitor_foxglove_serves_until_stopped() -> None:
    port = free_port()
    with loopback_pair() as (_cell, _tool, zport):
        proc = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "monitor", CELL, "--foxglove",
                                 "--port", str(port), "--connect", f"tcp/127.0.0.1:{zport}"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()
            assert f"ws://127.0.0.1:{port}" in line, line
            with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
                assert CELL in _recv_json(ws, "serverInfo")["name"]
        finally:
            proc.terminate()
            assert proc.wait(20) == 0


def test_monitor_foxglove_joins_a_secure_cell_as_a_viewer(tmp_path) -> None:
    """``--keys K``: the bridge's session is mutual TLS as the ``viewer`` identity, under the
    cell's ACL, and still shows the cell's marking live."""
    from bus.session import open_session
    from controller.security.keys import KeyDir

    keydir = tmp_path / "K"
    KeyDir(keydir).init(CELL)
    zport, port = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    secure = {"security": {"keys": str(keydir)}}
    with open_session({**secure, "listen": [ep], "connect": []}, identity="driver") as _driver, \
            open_session({**secure, "connect": [ep]}, identity="controller") as controller:
        marking = StatePublisher(controller, KEYS.ctl_marking, Marking)
        proc = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "monitor", CELL, "--foxglove",
                                 "--port", str(port), "--connect", ep, "--keys", str(keydir)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()
            assert f"ws://127.0.0.1:{port}" in line, (line, proc.stderr.read() if proc.poll() is not None else "")
            seq = iter(range(1, 100_000))

            def put() -> None:
                marking.put(Marking(t=1.0, seq=next(seq), places={"s5_inserted": ({},)}))

            with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
                # a channel is advertised once its first message crossed the secure link
                end = time.monotonic() + 20
                ch = None
                while ch is None and time.monotonic() < end:
                    put()
                    with contextlib.suppress(AssertionError, TimeoutError):
                        ch = _advertised(ws, "/ctl/marking", timeout=0.3)
                assert ch is not None, "the marking never reached the bridge over mTLS"
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": ch["id"]}]}))
                _log, data = _message_once_subscribed(ws, 3, put, timeout=20)
                assert data["active"] == "s5_inserted"
        finally:
            marking.close()
            proc.terminate()
            assert proc.wait(20) == 0
