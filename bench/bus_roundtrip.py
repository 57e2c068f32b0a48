"""Cross-process command round trip on loopback: petricell's bus.rpc vs raw Zenoh queries.

Ours: ``CommandClient.call(ImpedanceTarget)`` -> a ``CommandServer`` in another process that
decodes and validates the command, calls a no-op handler and replies with a validated
``ack``, which the client decodes. Peer: a raw Zenoh ``get`` with the same JSON payload to a
raw queryable in the same server process that replies fixed bytes (no validation at all).
Both use the same session pair and QoS. Also times encode+decode of a 10-sample F/T batch
(binary) against the same batch as JSON.

    .venv/bin/python bench/bus_roundtrip.py [--n 2000] [--secure]

``--secure``: the same command round trip over plain tcp and over mutual TLS with the cell's
ACL (keys from ``cell keys init``, server = driver identity, client = controller identity),
interleaved in the same run. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bus import qos  # noqa: E402
from bus.keys import CellKeys  # noqa: E402
from bus.messages import ImpedanceTarget, Stop, WrenchBatch  # noqa: E402
from bus.rpc import CommandClient  # noqa: E402
from bus.session import open_session  # noqa: E402
from bus.testing import bus_block, free_port  # noqa: E402

KEYS = CellKeys("bench")
RAW_KEY = KEYS.prefix + "/bench/raw"

SERVER = """
import sys, time
sys.path.insert(0, sys.argv[2])
from bus.keys import CellKeys
from bus.messages import ARM_COMMANDS
from bus.rpc import CommandServer
from bus.session import open_session
keys = CellKeys("bench")
import json
s = open_session({"listen": [sys.argv[1]], "connect": [], **json.loads(sys.argv[3])},
                 identity=sys.argv[4] if len(sys.argv) > 4 else None)
srv = CommandServer(s, keys.arm_cmd("left"), ARM_COMMANDS, lambda cmd: None)
raw = s.declare_queryable(keys.prefix + "/bench/raw", lambda q: q.reply(q.key_expr, b'{"ok":1}'))
print("ready", flush=True)
sys.stdin.read()
srv.close(); raw.undeclare(); s.close()
"""


def _pct(samples: list[float]) -> dict[str, float]:
    arr = np.array(samples) * 1e3
    return {
        "p50_ms": round(float(np.percentile(arr, 50)), 4),
        "p99_ms": round(float(np.percentile(arr, 99)), 4),
    }


def _codec(n: int) -> dict[str, object]:
    batch = WrenchBatch(
        seq=1, t=np.arange(10) * 1e-3, wrench=np.random.default_rng(0).normal(size=(10, 6))
    )
    t0 = time.perf_counter()
    for _ in range(n):
        WrenchBatch.decode(batch.encode())
    ours = (time.perf_counter() - t0) / n
    obj = {"seq": 1, "t": batch.t.tolist(), "wrench": batch.wrench.tolist()}
    t0 = time.perf_counter()
    for _ in range(n):
        back = json.loads(json.dumps(obj))
        np.asarray(back["t"]), np.asarray(back["wrench"])
    peer = (time.perf_counter() - t0) / n
    return {
        "what": "encode+decode of a 10-sample F/T batch (validated binary vs unvalidated JSON)",
        "ours_us": round(ours * 1e6, 2),
        "peer_json_us": round(peer * 1e6, 2),
        "ratio_ours_over_peer": round(ours / peer, 3),
        "bytes_ours": len(batch.encode()),
        "bytes_json": len(json.dumps(obj)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="round trips per side")
    ap.add_argument("--secure", action="store_true", help="plain tcp vs mutual TLS + ACL, same run")
    args = ap.parse_args()
    if args.secure:
        return _secure(args.n)
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        [sys.executable, "-c", SERVER, ep, str(ROOT), "{}"], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    session = None
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
        session = open_session(bus_block(port))
        client = CommandClient(session, KEYS.arm_cmd("left"), timeout=2.0)
        deadline = time.monotonic() + 5
        while True:  # wait until the route exists
            try:
                client.call(Stop(id=0), timeout=0.2)
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
        cmd = ImpedanceTarget(
            id=1,
            pose=(0.4, 0.1, 0.2, 0.0, 1.0, 0.0, 0.0),
            stiffness=(2000.0,) * 3 + (150.0,) * 3,
            damping=(90.0,) * 3 + (8.0,) * 3,
            ramp_s=0.5,
        )
        payload = cmd.encode()
        raw = session.declare_querier(RAW_KEY, timeout=2.0, **qos.COMMAND)
        for _ in range(200):  # warm both paths
            client.call(cmd)
            list(raw.get(payload=payload))
        ours, peer = [], []
        for _ in range(args.n):  # interleaved so both see the same machine load
            t0 = time.perf_counter()
            client.call(cmd)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            replies = list(raw.get(payload=payload))
            peer.append(time.perf_counter() - t0)
            assert replies and replies[0].ok is not None
        o, p = _pct(ours), _pct(peer)
        result = {
            "bench": "bus_roundtrip",
            "n": args.n,
            "command_roundtrip": {
                "what": "cross-process JSON command round trip on loopback tcp",
                "ours_bus_rpc": o,
                "peer_raw_zenoh_get": p,
                "ratio_p50_ours_over_peer": round(o["p50_ms"] / p["p50_ms"], 3),
                "ratio_p99_ours_over_peer": round(o["p99_ms"] / p["p99_ms"], 3),
                "payload_bytes": len(payload),
            },
            "ft_codec": _codec(20000),
        }
        print(json.dumps(result, indent=2))
        raw.undeclare()
        client.close()
        return 0
    finally:
        if session is not None:
            session.close()
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        if proc.stdout is not None:
            proc.stdout.close()


def _start_server(ep: str, extra: dict[str, object], identity: str | None) -> subprocess.Popen[bytes]:
    args = [sys.executable, "-c", SERVER, ep, str(ROOT), json.dumps(extra)]
    if identity:
        args.append(identity)
    proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
    return proc


def _ready(client: CommandClient) -> None:
    deadline = time.monotonic() + 10
    while True:  # wait until the route exists
        try:
            client.call(Stop(id=0), timeout=0.2)
            return
        except Exception:
            if time.monotonic() > deadline:
                raise


def _secure(n: int) -> int:
    """Plain tcp vs mutual TLS + ACL: two server processes, two client sessions, interleaved."""
    import tempfile

    from controller.security.keys import KeyDir

    tmp = tempfile.TemporaryDirectory(prefix="bench-keys-")
    KeyDir(Path(tmp.name) / "K").init("bench")
    sec = {"security": {"keys": str(Path(tmp.name) / "K")}}
    plain_port, tls_port = free_port(), free_port()
    procs, sessions = [], []
    try:
        procs.append(_start_server(f"tcp/127.0.0.1:{plain_port}", {}, None))
        procs.append(_start_server(f"tcp/127.0.0.1:{tls_port}", sec, "driver"))
        sessions.append(open_session(bus_block(plain_port)))
        sessions.append(open_session({**sec, **bus_block(tls_port)}, identity="controller"))
        clients = [CommandClient(s, KEYS.arm_cmd("left"), timeout=2.0) for s in sessions]
        for c in clients:
            _ready(c)
        cmd = ImpedanceTarget(id=1, pose=(0.4, 0.1, 0.2, 0.0, 1.0, 0.0, 0.0),
                              stiffness=(2000.0,) * 3 + (150.0,) * 3,
                              damping=(90.0,) * 3 + (8.0,) * 3, ramp_s=0.5)
        for _ in range(200):
            for c in clients:
                c.call(cmd)
        times: list[list[float]] = [[], []]
        for _ in range(n):  # interleaved so both see the same machine load
            for i, c in enumerate(clients):
                t0 = time.perf_counter()
                c.call(cmd)
                times[i].append(time.perf_counter() - t0)
        plain, tls = _pct(times[0]), _pct(times[1])
        print(json.dumps({
            "bench": "bus_roundtrip --secure", "n": n,
            "what": "cross-process JSON command round trip (bus.rpc) on loopback, same run",
            "plain_tcp": plain, "mtls_acl": tls,
            "tls_overhead_p50": round(tls["p50_ms"] / plain["p50_ms"] - 1, 3),
            "tls_overhead_p99": round(tls["p99_ms"] / plain["p99_ms"] - 1, 3),
        }, indent=2))
        for c in clients:
            c.close()
        return 0
    finally:
        for s in sessions:
            s.close()
        for proc in procs:
            if proc.stdin is not None:
                proc.stdin.close()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        tmp.cleanup()


if __name__ == "__main__":
    raise SystemExit(main())
