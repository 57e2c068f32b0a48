"""Replay steps from a run log, their pacing, and ``cell replay`` without a bus (the bus
replay against a live run is in tests/test_monitor.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import petri
from controller.observe.monitor.replay import Step, pace, replay_steps

ROOT = Path(__file__).resolve().parents[1]
NET = ROOT / "cells" / "nets" / "pih_insert.yaml"
TOK = {"try": 0, "adj": 0}


def _log() -> list[dict]:
    return [
        {"seq": 0, "wall": 100.0, "t": 0.0, "type": "lifecycle", "old": "idle", "new": "starting", "reason": "1 cycles"},
        {"seq": 1, "wall": 100.1, "t": 0.02, "type": "cycle", "cycle": 0},
        {"seq": 2, "wall": 100.1, "t": 0.02, "type": "lifecycle", "old": "starting", "new": "running", "reason": "cycle 0", "cycle": 0},
        {"seq": 3, "wall": 100.2, "t": 0.5, "type": "command", "name": "k/arm/cmd", "msg": "arm.impedance", "id": 3},
        {"seq": 4, "wall": 101.0, "t": 2.0, "type": "firing", "name": "t1_contact", "path": "pih_insert", "cycle": 0,
         "consumed": {"s1_approach": [TOK]}, "produced": {"s1_settle": [TOK]}},
        {"seq": 5, "wall": 101.0, "t": 2.0, "type": "log", "name": "outcome", "cycle": 0},
        {"seq": 6, "wall": 101.0, "t": 2.0, "type": "firing", "name": "t1_classified", "path": "pih_insert", "cycle": 0,
         "consumed": {"s1_settle": [TOK]}, "produced": {"s2_orient": [{**TOK, "o": 1}]}},
        {"seq": 7, "wall": 102.0, "t": 3.0, "type": "decision", "name": "t1_classified", "cycle": 0,
         "classifier": "orientation", "label": 1, "confidence": 0.9},
        {"seq": 8, "wall": 102.5, "t": 3.5, "type": "cycle.end", "cycle": 0, "outcome": "timeout"},
    ]


def test_steps_are_what_the_controller_published() -> None:
    steps = list(replay_steps(petri.load(NET), _log()))
    markings = [(s.t, s.payload["places"]) for s in steps if s.kind == "marking"]
    # one at the cycle start, one after the two firings of t = 2.0 (one tick)
    assert markings == [(0.02, {"s1_approach": [TOK]}), (2.0, {"s2_orient": [{**TOK, "o": 1}]})]
    states = [s.payload["lifecycle"] for s in steps if s.kind == "state"]
    assert states == ["starting", "running"]
    events = [(s.payload["kind"], s.payload["name"]) for s in steps if s.kind == "event"]
    assert ("command", "k/arm/cmd") not in events  # hardware commands are not on the bus
    assert ("decision", "t1_classified") in events and ("log", "cycle.end") in events
    dec = next(s for s in steps if s.kind == "event" and s.payload["kind"] == "decision")
    assert dec.payload["data"] == {"classifier": "orientation", "label": 1, "confidence": 0.9}


def test_pace_follows_wall_time_divided_by_speed() -> None:
    slept: list[float] = []
    steps = [Step(10.0, 0, 0.0, "event", {}), Step(12.0, 0, 0.0, "event", {})]
    assert pace(steps, 4.0, lambda _s: None, sleep=slept.append) == 2
    assert len(slept) == 1 and 0.4 < slept[0] <= 0.5
    slept.clear()
    pace(steps, 0.0, lambda _s: None, sleep=slept.append)
    assert slept == []


def test_cli_prints_steps_and_refuses_bad_input(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _log()))
    cmd = [sys.executable, "-m", "controller.cli.main", "replay", str(run)]
    p = subprocess.run([*cmd, "--net", str(NET), "--speed", "0"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    lines = [json.loads(line) for line in p.stdout.splitlines()]
    assert [x["places"] for x in lines if x["kind"] == "marking"][-1] == {"s2_orient": [{**TOK, "o": 1}]}
    p = subprocess.run([*cmd, "--speed", "0"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "pass --net" in p.stderr
    p = subprocess.run([*cmd, "--net", str(NET), "--speed", "-1"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--speed" in p.stderr
    p = subprocess.run([*cmd[:-1], str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no events.jsonl" in p.stderr
