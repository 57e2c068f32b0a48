"""``cell monitor`` against a real controller and the real simulator over Zenoh on loopback:
late joining, ``--once --json`` equal to the controller's marking, two cells, gone and back."""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
import yaml

from bus.keys import CellKeys
from bus.messages import Marking
from bus.pubsub import subscribe_state
from bus.session import open_session
from controller.cellfile import load_cell
from controller.controller import Controller
from controller.observe.monitor.feed import MonitorFeed
from controller.observe.monitor.replay import replay_steps
from controller.observe.monitor.view import render_text
from controller.observe.netpicture import marking_at
from controller.runlog import read_events
from controller.validate import check_loaded
from waiting import wait_until

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"
KEYS = CellKeys("pih_single_arm")


def copy_cell(tmp_path: Path, cell_id: str) -> Path:
    """The single-arm cell under another id, its relative paths made absolute."""
    data = yaml.safe_load(CELL.read_text())
    data["cell"] = cell_id
    data["nets"]["main"] = str((CELL.parent / data["nets"]["main"]).resolve())
    for c in data["classifiers"].values():
        c["model"] = str((CELL.parent / c["model"]).resolve())
    # the copy lives elsewhere: it names the repository's folders it reads from as its roots
    data["paths"] = {"roots": [str(CELL.parent.resolve()), str((CELL.parent / "../models").resolve())]}
    path = tmp_path / f"{cell_id}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def make_controller(session, tmp_path: Path, cell_path: Path = CELL) -> Controller:
    cell = load_cell(cell_path)
    # these tests are about what a monitor sees, not about stale sensors: a loaded CI machine
    # can stall the lock-stepped sim for seconds
    cell.spec.safety.stale_sensor_s = 10.0
    models, problems = check_loaded(cell)
    assert problems == []
    return Controller(cell, session, models, runs_root=tmp_path / "runs")


def wait_for(pred, timeout: float = 15.0) -> bool:
    """``pred`` within ``timeout`` s, or an AssertionError naming the condition."""
    wait_until(pred, timeout, f"`{inspect.getsource(pred).strip()}`")
    return True


def monitor_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", "monitor", *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.slow
def test_late_monitor_once_json_matches_the_controllers_marking(
        session, endpoint: str, tmp_path: Path) -> None:
    markings: list[Marking] = []
    sub = subscribe_state(session, KEYS.ctl_marking, Marking, lambda _k, m: markings.append(m))
    with make_controller(session, tmp_path) as ctl:
        assert ctl.wait_for_driver(30)
        (result,) = ctl.run(cycles=1, seed=5)
        sub.close()
        # the run log replays to every marking the controller published, in order
        events = list(read_events(ctl.log.run_dir))
        t0 = next(e["t"] for e in events if e["type"] == "cycle")
        assert len(markings) >= 5
        for m in markings:
            replayed, _ = marking_at(ctl.net, events, 0, m.t - t0, final_tokens=False)
            assert replayed == json.loads(json.dumps({k: list(v) for k, v in m.places.items()})), m
        live = [(m.t, json.loads(json.dumps({k: list(v) for k, v in m.places.items()}))) for m in markings]
        steps = [(s.t, s.payload["places"]) for s in replay_steps(ctl.net, events) if s.kind == "marking"]
        assert steps == live  # the replay reproduces the marking sequence exactly
        # ... and re-published on the bus under a replay id, as the controller published it
        got: dict[int, Marking] = {}
        rsub = subscribe_state(session, CellKeys("replay_x").ctl_marking, Marking, lambda _k, m: got.setdefault(m.seq, m))
        p = subprocess.run([sys.executable, "-m", "controller.cli.main", "replay", str(ctl.log.run_dir), "--net", str(CELL),
                            "--speed", "0", "--publish", "--as", "replay_x", "--connect", endpoint, "--quiet",
                            "--linger", "0.5"], capture_output=True, text=True, timeout=60)
        rsub.close()
        assert p.returncode == 0, p.stderr
        assert [(got[k].t, json.loads(json.dumps({a: list(b) for a, b in got[k].places.items()}))) for k in sorted(got)] == live
        # the monitor starts after the run: it must get the state from the publishers' caches
        proc = monitor_cli("pih_single_arm", "--once", "--json", "--connect", endpoint)
        assert proc.returncode == 0, proc.stderr
        snap = json.loads(proc.stdout)
        assert snap["marking"] == json.loads(json.dumps(ctl.marking_snapshot()))
        assert snap["lifecycle"] == "done" and snap["alive"] is True
        fired = [e["name"] for e in snap["last_events"] if e["kind"] == "firing"]
        assert fired, snap["last_events"]
        assert snap["active_skills"] == []
        text = monitor_cli("pih_single_arm", "--once", "--connect", endpoint)
        assert text.returncode == 0 and "cell pih_single_arm" in text.stdout
        assert "done" in text.stdout
    # seed 5's error is one the shipped cell recovers from (the lock-stepped sim is
    # deterministic in the seed): anything but success is a regression
    assert result.outcome == "success", result


@pytest.mark.slow
def test_monitor_follows_a_running_cycle_and_ctl_pauses_it(session, endpoint: str, tmp_path: Path) -> None:
    with make_controller(session, tmp_path) as ctl:
        assert ctl.wait_for_driver(30)
        th = threading.Thread(target=ctl.run, kwargs={"cycles": 1, "seed": 5}, daemon=True)
        th.start()
        mon = open_session({"endpoint": endpoint})
        try:
            with MonitorFeed(mon, "pih_single_arm") as feed:
                cell = feed.model.cell("pih_single_arm")
                assert wait_for(lambda: cell.snapshot()["active_skills"])
                assert wait_for(lambda: cell.sensors() == ["fixture", "wrist"])
                ctl_cli = [sys.executable, "-m", "controller.cli.main", "ctl", "pih_single_arm"]
                p = subprocess.run([*ctl_cli, "pause", "--connect", endpoint], capture_output=True, text=True, timeout=60)
                assert p.returncode == 0 and json.loads(p.stdout) == {"lifecycle": "paused"}, p.stderr
                assert wait_for(lambda: cell.snapshot()["lifecycle"] == "paused")
                with ctl.runtime.lock:
                    want = ctl.marking_snapshot()
                assert wait_for(lambda: cell.snapshot()["marking"] == json.loads(json.dumps(want)), 5)
                p = subprocess.run([*ctl_cli, "resume", "--connect", endpoint], capture_output=True, text=True, timeout=60)
                assert p.returncode == 0, p.stderr
                th.join(60)
                assert wait_for(lambda: cell.snapshot()["lifecycle"] == "done")
                events = cell.snapshot(events=256)["last_events"]
                kinds = {e["kind"] for e in events}
                errors = [e for e in events if e["kind"] == "error"]
                assert {"firing", "decision", "skill", "command", "lifecycle"} <= kinds, errors
        finally:
            mon.close()


CONTROLLER_PROCESS = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from bus.session import open_session
    from controller.cellfile import load_cell
    from controller.controller import Controller
    from controller.validate import check_loaded
    cell = load_cell(Path(sys.argv[1]))
    models, _ = check_loaded(cell)
    s = open_session({"endpoint": sys.argv[2]})
    ctl = Controller(cell, s, models, runs_root=Path(sys.argv[3]))
    print("up", flush=True)
    time.sleep(600)  # stays up until the test SIGKILLs it (a lost test's child still ends)
""")


@pytest.mark.slow
def test_two_cells_a_killed_controller_is_gone_and_one_that_returns_is_back(
        session, endpoint: str, tmp_path: Path) -> None:
    other = copy_cell(tmp_path, "pih_other")
    err = (tmp_path / "controller.err").open("w")
    proc = subprocess.Popen([sys.executable, "-c", CONTROLLER_PROCESS, str(other), endpoint, str(tmp_path / "r2")],
                            stdout=subprocess.PIPE, stderr=err, text=True, cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    mon = open_session({"endpoint": endpoint})
    try:
        with MonitorFeed(mon, "*") as feed:
            with make_controller(session, tmp_path):
                up = proc.stdout.readline().strip() if proc.stdout is not None else ""
                assert up == "up", (tmp_path / "controller.err").read_text()[-2000:]
                assert wait_for(lambda: feed.model.get("pih_other") is not None
                                and feed.model.cell("pih_other").has_state()
                                and feed.model.cell("pih_single_arm").has_state())
                text = render_text(feed.model)
                assert "cell pih_single_arm" in text and "cell pih_other" in text
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(10)
                other_cell = feed.model.cell("pih_other")
                assert wait_for(lambda: other_cell.gone, 12)
                assert "GONE" in render_text(feed.model)
                assert not feed.model.cell("pih_single_arm").gone
            # the controller closed (its token left): gone; a new one is back, same monitor
            here = feed.model.cell("pih_single_arm")
            assert wait_for(lambda: here.gone, 5)
            with make_controller(session, tmp_path):
                assert wait_for(lambda: not here.gone and here.comebacks == 1, 10)
                assert wait_for(lambda: here.snapshot()["lifecycle"] == "idle", 5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        mon.close()
        err.close()


@pytest.mark.slow
def test_live_view_runs_until_interrupted(session, endpoint: str, tmp_path: Path) -> None:
    with make_controller(session, tmp_path):
        # as in a terminal (rich redraws only there), so the test sees the view while it runs
        env = {**os.environ, "TTY_INTERACTIVE": "1", "TTY_COMPATIBLE": "1", "NO_COLOR": "1", "COLUMNS": "120"}
        proc = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "monitor", "pih_single_arm",
                                 "--connect", endpoint], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=env)
        out: list[str] = []
        reader = threading.Thread(target=lambda: out.extend(iter(lambda: proc.stdout.read(1), "")), daemon=True)
        reader.start()
        try:
            assert wait_for(lambda: "cell pih_single_arm" in "".join(out) and "idle" in "".join(out), 60)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(20) == 0, proc.stderr.read()
            reader.join(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
            proc.stdout.close()
            proc.stderr.close()
