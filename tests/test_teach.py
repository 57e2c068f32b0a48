"""``cell teach``: a person's demonstration for the learning loop, over Zenoh.

Against the simulator: the learning cell asks for a demonstration (``--demonstrator
operator``), holds the cell in ``teaching``, refuses bad steps (too fast for the skill, NaN,
an unknown op), and ``cell teach --script`` moves the peg over the hole; the recording is
stored and the insertion succeeds. The role check: only an engineer may teach."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zenoh

from bus.acl import ROLE_COMMANDS
from bus.errors import CommandError, CommandRejected, MessageError
from bus.keys import CellKeys
from bus.messages import ControllerState, TeachCommand
from bus.pubsub import subscribe_state
from bus.rpc import CommandClient
from bus.session import open_session
from controller import runner
from controller.cli.commands.teach import parse_script
from controller.cli.errors import CliError
from controller.security.gate import CommandGate
from fastcell import fast_cell
from skills.learning.store import SqliteStore
from waiting import wait_until

# the correction for a hole 4 mm off along +x: up 8 mm, across, down again (10 steps a second)
SCRIPT = """\
# lift, across, down
move 0 0 0.01 0.8
hold 0.3
move 0.01 0 0 0.4
hold 0.3
move 0 0 -0.01 0.8
hold 0.5
done
"""


def test_a_script_is_checked_whole_with_line_numbers() -> None:
    steps = parse_script(SCRIPT, "s.txt")
    assert [s.op for s in steps] == ["move", "hold", "move", "hold", "move", "hold", "done"]
    assert steps[2].velocity == (0.01, 0.0, 0.0, 0.0, 0.0, 0.0) and steps[2].seconds == 0.4
    for text, words in [("move 0 0 1\ndone\n", "s.txt:1: not a teach step: expected 'move VX VY VZ"),
                        ("hold nan\ndone\n", "s.txt:1: hold: arguments must be finite"),
                        ("hold x\ndone\n", "s.txt:1: hold: arguments must be numbers"),
                        ("hold 1\n", "must end with done or abort"),
                        ("done\nhold 1\ndone\n", "done or abort only as the last step"),
                        ("jump 1\ndone\n", "s.txt:1: not a teach step"),
                        ("root:x:0:0:root:/root:/bin/bash\ndone\n", "s.txt:1: not a teach step"),
                        ("hold 99999\ndone\n", "s.txt:1: hold: SECONDS must be 0-3600")]:
        with pytest.raises(CliError, match=re.escape(words)) as err:
            parse_script(text, "s.txt")
        assert "root" not in str(err.value) and "jump" not in str(err.value)  # the file is never quoted


def test_only_an_engineer_may_teach() -> None:
    assert "teach" in ROLE_COMMANDS["engineer"] and "teach" not in ROLE_COMMANDS["operator"]
    handled: list[str] = []
    events: list[tuple[str, str, dict]] = []
    gate = CommandGate(lambda cmd, sender, role: handled.append(sender) or {"ok": True},
                       lambda kind, name, data: events.append((kind, name, data)), threading.Lock())
    cmd = TeachCommand(id=3, op="move", velocity=(0.01, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert gate.handle(cmd, ("ana", "engineer")) == {"ok": True} and handled == ["ana"]
    with pytest.raises(CommandRejected, match="bob \\(role operator\\) may not send teach"):
        gate.handle(cmd, ("bob", "operator"))
    assert events[-1][0] == "command" and events[-1][1] == "teach" and "refused" in events[-1][2]


def test_a_step_the_bus_cannot_carry_is_refused_before_it_is_sent() -> None:
    with pytest.raises(MessageError, match=r"velocity: 0\.3 m/s is above 0\.25"):
        TeachCommand(id=0, op="move", velocity=(0.3, 0.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(MessageError, match="velocity\\[1\\]: must be finite"):
        TeachCommand(id=0, op="move", velocity=(0.0, float("nan"), 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(MessageError, match="only allowed with op 'move'"):
        TeachCommand(id=0, op="done", velocity=(0.01, 0.0, 0.0, 0.0, 0.0, 0.0))


@pytest.mark.slow
def test_an_operator_teaches_the_cell_over_zenoh(tmp_path: Path) -> None:
    path, endpoint = fast_cell(tmp_path, cycles=1)
    text = path.read_text()
    text = re.sub(r"(?m)^  errors: \{pattern: ring.*$", "  errors: {pattern: fixed, offset_m: [0.004, 0.0]}", text)
    text = re.sub(r"(?m)^  cycle_timeout_s: [0-9.]+", "  cycle_timeout_s: 30.0", text)
    path.write_text(text)
    (tmp_path / "teach.txt").write_text(SCRIPT)
    cell = runner.with_learning(runner.with_demonstrator(runner.load(path), "operator"))
    keys = CellKeys("pih_single_arm")
    states: list[str] = []
    refusals: list[str] = []
    teacher: dict[str, subprocess.CompletedProcess[str]] = {}

    def teach() -> None:
        session = open_session({"endpoint": endpoint})
        try:
            sub = subscribe_state(session, keys.ctl_state, ControllerState,
                                  lambda _k, m: states.append(m.lifecycle))
            wait_until(lambda: "teaching" in states, timeout=60.0, what="the cell to ask for a demonstration")
            client = CommandClient(session, keys.ctl_cmd, timeout=3.0)
            try:  # bad steps first: each refused, none moves the arm
                for cmd in (TeachCommand(id=0, op="move", velocity=(0.2, 0.0, 0.0, 0.0, 0.0, 0.0)),
                            TeachCommand(id=0, op="move", velocity=(0.0, 0.0, 0.0, 0.9, 0.0, 0.0))):
                    with pytest.raises(CommandError) as err:
                        client.call(cmd)
                    refusals.append(err.value.reason)
                for raw in (b'{"msg":"ctl.teach","v":1,"id":1,"op":"move","velocity":[NaN,0,0,0,0,0],"hold_s":0.25}',
                            b'{"msg":"ctl.teach","v":1,"id":1,"op":"jump","hold_s":0.25}'):
                    replies = list(session.get(keys.ctl_cmd, payload=zenoh.ZBytes(raw), timeout=3.0))
                    refusals.append(replies[0].err.payload.to_string() if replies and replies[0].err
                                    else replies[0].ok.payload.to_string())
            finally:
                client.close()
            sub.close()
        finally:
            session.close()
        teacher["proc"] = subprocess.run(
            [sys.executable, "-m", "controller.cli.main", "teach", "pih_single_arm", "--connect", endpoint,
             "--script", str(tmp_path / "teach.txt"), "--wait", "30"],
            capture_output=True, text=True, timeout=120)

    thread = threading.Thread(target=teach, daemon=True)
    with runner.CellRun(cell, endpoint=endpoint, runs_root=tmp_path / "runs", record=False) as run:
        thread.start()
        summary = run.run()
    thread.join(timeout=60)
    proc = teacher["proc"]
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["op"] == "done"
    assert "above this demonstration's 0.02 m/s" in refusals[0], refusals
    assert "above this demonstration's 0.2 rad/s" in refusals[1], refusals
    assert "must be finite" in refusals[2] or "malformed" in refusals[2], refusals
    assert "jump" in refusals[3], refusals
    (r,) = summary.results
    assert r.success, (r.reason, [f"{s['kind']}:{s['event']}" for s in r.skills])
    demo = next(s for s in r.skills if s["kind"] == "demonstration")
    assert demo["event"] == "done" and demo["data"]["by"] == "operator"
    with SqliteStore(path.parent / "strategies" / "pih_single_arm.sqlite", create=False) as s:
        (strategy,) = s.export()
    moved = strategy.demo.positions[-1] - strategy.demo.positions[0]
    assert abs(moved[0] - 0.004) < 0.0015 and abs(moved[2]) < 0.002, moved
    assert strategy.meta["source"] == "operator_demonstration"
