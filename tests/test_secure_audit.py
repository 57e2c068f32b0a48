"""The controller's command audit and rate limit, on a real (idle) controller over real Zenoh.

Every command that reaches the controller is an event with its sender and role; a burst is
refused beyond the rate limit and counted, not logged one line per command; a malformed
command is audited too.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from bus.keys import CellKeys
from bus.messages import ControllerCommand
from bus.session import open_session
from bus.testing import open_listener
from controller.cellfile import load_cell
from controller.controller import Controller
from controller.security.gate import DEFAULT_RATE
from controller.validate import check_loaded
from waiting import wait_until

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"
KEYS = CellKeys("pih_single_arm")


@pytest.fixture
def controller(tmp_path: Path) -> Iterator[tuple[Controller, object]]:
    hub, port = open_listener()
    ep = f"tcp/127.0.0.1:{port}"
    session = open_session({"endpoint": ep})
    client = open_session({"endpoint": ep})
    cell = load_cell(CELL)
    models, problems = check_loaded(cell)
    assert problems == []
    ctl = Controller(cell, session, models, runs_root=tmp_path / "runs")
    try:
        yield ctl, client
    finally:
        ctl.close()
        client.close()
        session.close()
        hub.close()


def _events(ctl: Controller) -> list[dict]:
    lines = (Path(ctl.log.run_dir) / "events.jsonl").read_text().splitlines()
    return [json.loads(x) for x in lines if x.strip()]


def _send(client, payload: bytes) -> str:  # type: ignore[no-untyped-def]
    """The reply's error code, or "ok"."""
    (reply,) = list(client.get(KEYS.ctl_cmd, payload=payload, timeout=5.0))
    if reply.ok is not None:
        return "ok"
    return json.loads(bytes(reply.err.payload.to_bytes()))["code"]


def test_a_burst_is_refused_beyond_the_rate_and_counted_not_logged(controller) -> None:  # type: ignore[no-untyped-def]
    ctl, client = controller
    wait_until(lambda: client.declare_querier(KEYS.ctl_cmd).matching_status.matching, 10, "the controller")
    pause = ControllerCommand(id=1, command="pause").encode()
    t0 = time.monotonic()
    codes = [_send(client, pause) for _ in range(200)]
    elapsed = time.monotonic() - t0
    # idle: an admitted pause is refused by the lifecycle; the rest by the rate limit
    admitted, busy = codes.count("rejected"), codes.count("busy")
    assert admitted + busy == 200 and admitted >= int(DEFAULT_RATE) and busy >= 100
    assert ctl.adapter.gate.refused["anonymous"] == busy
    events = _events(ctl)
    logged = [e for e in events if e.get("type") == "command" and e.get("name") == "pause"]
    assert len(logged) == admitted  # the refused ones are not logged one by one
    limited = [e for e in events if e.get("name") == "rate_limited"]
    assert 1 <= len(limited) <= elapsed / 1.0 + 1  # at most one line a second
    assert all(e["sender"] == "anonymous" and "rate limited" in e["refused"] for e in limited)
    assert 1 <= sum(e["refused_count"] for e in limited) <= busy


def test_a_malformed_command_is_audited(controller) -> None:  # type: ignore[no-untyped-def]
    ctl, client = controller
    wait_until(lambda: client.declare_querier(KEYS.ctl_cmd).matching_status.matching, 10, "the controller")
    assert _send(client, b"{not json") == "malformed"
    bad = [e for e in _events(ctl) if e.get("type") == "command" and e.get("name") == "malformed"]
    assert len(bad) == 1 and bad[0]["sender"] == "anonymous" and bad[0]["refused"]


def test_the_monitor_shows_who_sent_a_command_and_why_it_was_refused() -> None:
    from controller.observe.monitor.view import _event_line

    ok = {"kind": "command", "name": "pause", "data": {"sender": "alice", "role": "operator"}}
    assert _event_line(ok) == "pause by alice (operator)"
    refused = {"kind": "command", "name": "swap",
               "data": {"sender": "alice", "role": "operator", "refused": "alice (role operator) may not send swap"}}
    assert _event_line(refused) == "swap by alice (operator): refused: alice (role operator) may not send swap"
