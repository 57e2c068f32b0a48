"""A secure cell across three hosts, for real: three network namespaces joined by veth pairs.

    ctl host (10.213.0.1, .5)  -- veth --  driver host (10.213.0.2)
          |  cell router (mode router, the router identity), cell run --driver external
          +-------------------- veth --  operator host (10.213.0.6)

The simulator (the driver identity) listens on the driver host; the router connects to it and
listens for the others; the controller connects to the router on its own host; the operator
host reaches the cell only through the router. Everything is mutual TLS with the cell's ACL.
Shown: the operator's pause/resume work from the third host; a viewer's pause is refused and
a viewer's raw command query gets no answer; a peer with no certificate cannot connect; a
peer with a valid certificate of the wrong role cannot publish F/T (no safety trip, every
cycle ends, the run completes).

Needs root (network namespaces); skipped with the reason otherwise. CI runs as root.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from bus.testing import free_port
from waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "pih_single_arm.yaml"
PY = sys.executable
TAG = uuid.uuid4().hex[:6]
CTL, DRV, OPS = f"pc13c{TAG}", f"pc13d{TAG}", f"pc13o{TAG}"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=30)


def _netns_problem() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs this as root)"
    if shutil.which("ip") is None:
        return "no ip command (iproute2)"
    probe = f"pc13p{TAG}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"network namespaces not permitted here: {exc.stderr.strip()}"
    _ip("netns", "del", probe)
    return None


def _build() -> None:
    for ns in (CTL, DRV, OPS):
        _ip("netns", "add", ns)
        _ip("-n", ns, "link", "set", "lo", "up")
    for a, b, a_ip, b_ip, name in ((CTL, DRV, "10.213.0.1/30", "10.213.0.2/30", "d"),
                                   (CTL, OPS, "10.213.0.5/30", "10.213.0.6/30", "o")):
        va, vb = f"v{name}a{TAG}", f"v{name}b{TAG}"
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        _ip("-n", a, "addr", "add", a_ip, "dev", va)
        _ip("-n", b, "addr", "add", b_ip, "dev", vb)
        _ip("-n", a, "link", "set", va, "up")
        _ip("-n", b, "link", "set", vb, "up")


def _teardown() -> None:
    for ns in (CTL, DRV, OPS):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def _in(ns: str, *cmd: str, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(["ip", "netns", "exec", ns, *cmd], text=True, cwd=ROOT, **kw)  # type: ignore[call-overload]


def _run_in(ns: str, *cmd: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", "netns", "exec", ns, *cmd], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _cell(*args: str) -> tuple[str, ...]:
    return (PY, "-m", "controller.cli.main", *args)


FORGE = """
import sys, time, numpy as np
from bus.keys import CellKeys
from bus.messages import WrenchBatch
from bus.session import open_session
keys, ep, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = open_session({"security": {"keys": keys}, "mode": "client", "connect": [ep]}, identity="operator")
pub = s.declare_publisher(CellKeys("pih_single_arm").ft("wrist"))
end, seq = time.monotonic() + seconds, 10**6
while time.monotonic() < end:
    seq += 1
    pub.put(WrenchBatch(seq=seq, t=np.array([1e6]), wrench=np.array([[0, 0, 500.0, 0, 0, 0]])).encode())
    time.sleep(0.01)
print("forged", seq - 10**6, flush=True)
s.close()
"""

VIEWER_QUERY = """
import sys
from bus.acl import command_key
from bus.keys import CellKeys
from bus.messages import ControllerCommand
from bus.session import open_session
keys, ep = sys.argv[1], sys.argv[2]
s = open_session({"security": {"keys": keys}, "mode": "client", "connect": [ep]}, identity="viewer")
k = CellKeys("pih_single_arm")
cmd = ControllerCommand(id=1, command="pause").encode()
n = sum(1 for key in (command_key(k, "operator", "operator"), command_key(k, "viewer", "viewer"), k.ctl_cmd)
        for _ in s.get(key, payload=cmd, timeout=2.0))
print("replies", n, flush=True)
s.close()
"""

NO_CERT = """
import sys
from bus.errors import BusConfigError
from bus.session import open_session
try:
    open_session({"mode": "client", "connect": [sys.argv[1]]}).close()
    print("connected")
except BusConfigError as exc:
    print("refused", exc)
"""


@pytest.mark.slow
def test_a_secure_cell_across_three_hosts() -> None:
    problem = _netns_problem()
    if problem:
        pytest.skip(problem)
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="pc13-"))
    keys = tmp / "K"
    made = subprocess.run(_cell("keys", "init", str(keys)), capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    port, drv_port = free_port(), free_port()
    procs: list[subprocess.Popen[str]] = []
    try:
        _build()
        sim = _in(DRV, *_cell("sim", str(CELL), "--keys", str(keys), "--listen", f"tls/10.213.0.2:{drv_port}"),
                  stdout=subprocess.DEVNULL, stderr=(tmp / "sim.log").open("w"))
        procs.append(sim)
        router = _in(CTL, *_cell("router", str(CELL), "--keys", str(keys), "--listen", f"tls/0.0.0.0:{port}",
                                 "--connect", f"tls/10.213.0.2:{drv_port}"),
                     stdout=subprocess.PIPE, stderr=(tmp / "router.log").open("w"))
        procs.append(router)
        assert router.stdout is not None
        line = router.stdout.readline()
        assert line.startswith("router: listening on"), (line, (tmp / "router.log").read_text()[-2000:])
        runs = tmp / "runs"
        run = _in(CTL, *_cell("run", str(CELL), "--keys", str(keys), "--driver", "external", "--cycles", "2",
                              "--seed", "1", "--endpoint", f"tcp/127.0.0.1:{port}", "--runs", str(runs),
                              "--no-progress", "--no-record"),
                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        procs.append(run)

        def running() -> bool:
            assert run.poll() is None, run.communicate()[1][-3000:]
            if not runs.is_dir() or not any(runs.iterdir()):
                return False
            (run_dir,) = runs.iterdir()
            log = (run_dir / "events.jsonl")
            return log.exists() and '"new":"running"' in log.read_text()

        wait_until(running, 180, "the first cycle across hosts", every=0.2)
        (run_dir,) = runs.iterdir()
        via_router = f"tls/10.213.0.5:{port}"

        forge = _in(OPS, PY, "-c", FORGE, str(keys), via_router, "6", stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE)
        procs.append(forge)
        stranger = _run_in(OPS, PY, "-c", NO_CERT, via_router)
        assert stranger.stdout.startswith("refused"), (stranger.stdout, stranger.stderr[-2000:])
        viewer_raw = _run_in(OPS, PY, "-c", VIEWER_QUERY, str(keys), via_router)
        assert viewer_raw.stdout.strip() == "replies 0", (viewer_raw.stdout, viewer_raw.stderr[-2000:])
        # behind a router, a tool joins as a client
        ctl = ("ctl", "pih_single_arm", "--connect", via_router, "--mode", "client", "--keys", str(keys))
        viewer = _run_in(OPS, *_cell(*ctl, "pause", "--role", "viewer", "--timeout", "10"))
        assert viewer.returncode == 2 and "refused: viewer (role viewer) may not send pause" in viewer.stderr
        for command in ("pause", "resume"):
            done = _run_in(OPS, *_cell(*ctl, command, "--timeout", "15"))
            assert done.returncode == 0, (command, done.stderr)
        out, err = forge.communicate(timeout=60)
        assert out.startswith("forged"), err[-2000:]  # it was connected and published
        out, err = run.communicate(timeout=400)
        assert run.returncode == 0, err[-3000:]
        summary = json.loads(out)
        assert summary["ended"] == "completed" and summary["cycles"] == 2, summary
        events = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines() if x.strip()]
        assert [e for e in events if e.get("name") == "safety"] == []
        commands = [e for e in events if e.get("type") == "command" and "msg" not in e]
        assert [(e["name"], e["sender"], e["role"]) for e in commands] == [
            ("pause", "operator", "operator"), ("resume", "operator", "operator")]
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=10)
        _teardown()
        shutil.rmtree(tmp, ignore_errors=True)
