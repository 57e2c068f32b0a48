"""Loop latency: an F/T sample over the limit, published by a driver, to the stop command the
controller sends back, cross-process over real Zenoh on loopback.

This process plays the driver (as a real arm driver would: two F/T streams at 1 kHz, arm
state at 100 Hz, the arm command and tare queryables, a liveliness token); ``cell run`` runs
the controller in its own process. Every ~100 ms one wrist sample reads 200 N; the time from
its publication to the arrival of the controller's ``arm.stop`` (on the halt publication or
the command queryable, whichever comes first) is one latency sample. The
peer figure, measured in the same run, is raw Zenoh's own cross-process round trip (a ping
published to an echo process that publishes it back: pub -> sub twice, the floor under any
controller), pinged from this driver process between the spikes while it streams, so that
both figures carry the same driver-side load; ``ratio_p99_over_zenoh`` is the loop's p99
over it (goal: under 3). The same round trip idle, after the run, is printed beside it
(``ratio_p99_over_idle_zenoh``).

    .venv/bin/python bench/loop_latency.py [--seconds 20] [--record off|on|both] [--secure]

``--record both`` (the default) measures the same driver input twice, first with ``cell run
--no-record``, then with the run's MCAP recording on (the recorder process beside the
controller), and prints both and their ratios. Per run: ``p50_ms``, ``p99_ms``,
``controller_cpu_percent`` (5 s of streaming with no fault), ``controller_cpu_percent_with_faults``
(during the latency phase: every spike is a fault and a new cycle), ``recorder_cpu_percent``,
the Zenoh round trip, ratios.

``--streaming-guard MODEL`` (``hmm_sax`` or ``window_rf``) binds a sequence model of that type
to each F/T stream (two instances, one per sensor, trained briefly on tests/sequences.py's
synthetic contact states) and a net guard that calls ``state()`` on both, recording off: the
controller streams every sample of both 1 kHz sensors into the models while the loop is
measured. Printed: ``stream`` with the F/T samples that reached the controller, the samples
fed to the models, ``dropped`` (their difference) and ``lost_batches`` (sequence gaps on the
way), from the run log's last ``cycle.end`` (issue 17's goal: zero dropped at 2 x 1 kHz).

``--secure`` measures the same driver input with the recording off, first on plain tcp, then
with every process on mutual TLS with the cell's ACL (``cell keys init``; this process is the
``driver`` identity, ``cell run --keys``), and prints both and their ratios (goal: TLS adds
under 30% at p50). The echo then pings on ``hw/bench/ping`` and answers on ``ctl/bench/pong``,
keys the ACL lets the driver and the controller identity use.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bus.keys import CellKeys  # noqa: E402
from bus.liveliness import declare_token  # noqa: E402
from bus.messages import ARM_COMMANDS, ArmState, ControllerState, FtTare, Stop, WrenchBatch  # noqa: E402
from bus.pubsub import Publisher, subscribe, subscribe_state  # noqa: E402
from bus.rpc import CommandServer  # noqa: E402
from bus.session import open_session  # noqa: E402
from bus.testing import free_port  # noqa: E402

CELL = """\
cell: bench
bus: {{endpoint: "{endpoint}"}}
hardware:
  driver: bench
  arms: [{{name: arm}}]
  ft_sensors: [{{name: wrist, mount: arm}}, {{name: fixture, mount: fixture}}]
skills:
  hold: {{type: wait_stable, params: {{min_s: 60, max_s: 60}}}}
nets: {{main: net.yaml}}
safety: {{force_limit_n: 100.0, torque_limit_nm: 50.0, stale_sensor_s: 1.0}}
run: {{cycles: 100000, cycle_timeout_s: 3600, runs_dir: runs}}
"""
NET = """\
net: hold
uses: {events: [skill.done, skill.failed], actions: [hold]}
places: {p: {tokens: 1, action: hold}, done: {final: success}}
transitions: {t: {in: [p], out: [done], on: skill.done}}
"""

ECHO = textwrap.dedent("""
    import sys, time, zenoh
    sys.path.insert(0, %r)
    import json
    from bus.session import open_session
    extra = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
    s = open_session({"endpoint": sys.argv[1], **extra}, identity="controller" if extra else None)
    ping, pong = (sys.argv[4], sys.argv[5]) if len(sys.argv) > 5 else ("bench/ping", "bench/pong")
    pub = s.declare_publisher(pong)
    s.declare_subscriber(ping, lambda sample: pub.put(sample.payload))
    print("ready", flush=True)
    time.sleep(float(sys.argv[2]))
""") % str(ROOT)


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def zenoh_rtt(session, endpoint: str, n: int = 2000, sec: dict | None = None) -> list[float]:
    ping, pong = _ping_keys(sec)
    proc = subprocess.Popen([sys.executable, "-c", ECHO, endpoint, "120", json.dumps(sec or {}), ping, pong],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        got = threading.Event()
        session.declare_subscriber(pong, lambda _s: got.set())
        pub = session.declare_publisher(ping)
        time.sleep(1.0)
        out = []
        for _ in range(n):
            got.clear()
            t0 = time.perf_counter()
            pub.put(b"x" * 100)
            if got.wait(1.0):
                out.append((time.perf_counter() - t0) * 1e3)
        return out
    finally:
        proc.kill()
        proc.wait()


def children(pid: int) -> list[int]:
    """The direct children of ``pid``."""
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def recorder_pid(pid: int) -> int | None:
    """The recorder process among ``cell run``'s children, if any."""
    for c in children(pid):
        try:
            if b"controller.observe.recording" in Path(f"/proc/{c}/cmdline").read_bytes():
                return c
        except OSError:
            continue
    return None


def _ping_keys(sec: dict | None) -> tuple[str, str]:
    """The echo's keys: plain ones, or (secure) keys the ACL lets driver and controller use."""
    if not sec:
        return "bench/ping", "bench/pong"
    keys = CellKeys("bench")
    return f"{keys.prefix}/hw/bench/ping", f"{keys.prefix}/ctl/bench/pong"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--record", choices=("off", "on", "both"), default="both")
    ap.add_argument("--secure", action="store_true",
                    help="recording off, plain tcp then mutual TLS + ACL, same driver input")
    ap.add_argument("--streaming-guard", choices=("hmm_sax", "window_rf"), default=None,
                    help="recording off, a sequence model streaming each F/T sensor")
    args = ap.parse_args()
    if args.streaming_guard:
        result = measure(args.seconds, False, stream_model=args.streaming_guard)
        print(json.dumps({"runs": {f"streaming_{args.streaming_guard}": result},
                          "load_average": [round(x, 2) for x in os.getloadavg()]}, indent=2))
        return
    if args.secure:
        from controller.security.keys import KeyDir

        keydir = Path(tempfile.mkdtemp(prefix="loop-latency-keys-")) / "K"
        KeyDir(keydir).init("bench")
        runs = {"plain": measure(args.seconds, False), "mtls_acl": measure(args.seconds, False, keydir)}
        out: dict = {"runs": runs}
        for k in ("p50_ms", "p99_ms", "controller_cpu_percent", "zenoh_rtt_p50_ms"):
            if runs["plain"].get(k) and runs["mtls_acl"].get(k) is not None:
                out[f"ratio_{k}_tls_to_plain"] = round(runs["mtls_acl"][k] / runs["plain"][k], 2)
        out["load_average"] = [round(x, 2) for x in os.getloadavg()]
        print(json.dumps(out, indent=2))
        return
    modes = {"off": [False], "on": [True], "both": [False, True]}[args.record]
    runs = {("on" if rec else "off"): measure(args.seconds, rec) for rec in modes}
    out: dict = {"runs": runs}
    if len(runs) == 2:
        off, on = runs["off"], runs["on"]
        for k in ("p50_ms", "p99_ms", "controller_cpu_percent"):
            if off.get(k) and on.get(k) is not None:
                out[f"ratio_{k}_on_to_off"] = round(on[k] / off[k], 2)
    out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    print(json.dumps(out, indent=2))


STREAM_NET = """\
net: hold
uses: {events: [skill.done, skill.failed], actions: [hold], functions: [state], variables: [cycle]}
places: {p: {tokens: 1, action: hold}, done: {final: success}}
transitions:
  t: {in: [p], out: [done], on: skill.done}
  # evaluated on every tick: both streams asked for their state (never true: cycle >= 0)
  t_state: {in: [p], out: [done], guard: "state('contact_wrist') == 'FI' and state('contact_fixture') == 'FI' and cycle < 0"}
"""


def stream_models(tmp: Path, kind: str) -> str:
    """Train ``kind`` on synthetic contact states at 1 kHz, save it, and return the cell
    file's ``classifiers:`` block binding one instance per F/T sensor."""
    sys.path.insert(0, str(ROOT / "tests"))
    import classifiers
    from sequences import campaign

    X, Y = campaign(range(6), 1000.0)
    kw = {"n_estimators": 50} if kind == "window_rf" else {}
    model = classifiers.SEQUENCES.create(kind, sample_rate_hz=1000.0, **kw).fit(X, Y)
    classifiers.save_sequence(model, tmp / "contact")
    return ("classifiers:\n"
            f"  contact_wrist: {{type: {kind}, model: contact}}\n"
            f"  contact_fixture: {{type: {kind}, model: contact, inputs: {{wrist: fixture}}}}\n")


def stream_counts(run_root: Path, streaming: bool) -> dict | None:
    """The input counts of the run log's last ``cycle.end`` (None if no cycle ended);
    ``streaming``: models stream the samples (else nothing can be dropped by them)."""
    from controller.runlog import read_events

    run = next(iter(run_root.glob("*/events.jsonl")), None)
    if run is None:
        return None
    ends = [e for e in read_events(run.parent) if e["type"] == "cycle.end" and "inputs" in e]
    if not ends:
        return None
    inputs = ends[-1]["inputs"]
    ft = sum(c["samples"] for c in inputs["ft"].values())
    return {"ft_samples": ft, "streamed_samples": inputs["streamed_samples"],
            "dropped": ft - inputs["streamed_samples"] if streaming else None,
            "rejected": inputs["stream_rejected"],
            "lost_batches": sum(c["lost_batches"] for c in inputs["ft"].values()),
            "cycles_ended": len(ends)}


def measure(seconds: float, record: bool, keydir: Path | None = None, stream_model: str | None = None) -> dict:
    """One controller run against this driver; ``record``: with its MCAP recording;
    ``keydir``: every process on mutual TLS with that key directory's ACL; ``stream_model``:
    a sequence model of that type streaming each F/T sensor."""
    args = argparse.Namespace(seconds=seconds)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = CellKeys("bench")
    sec = {"security": {"keys": str(keydir)}} if keydir else None
    tmp = Path(tempfile.mkdtemp(prefix="loop-latency-"))
    extra = stream_models(tmp, stream_model) if stream_model else ""
    (tmp / "cell.yaml").write_text(CELL.format(endpoint=endpoint) + extra)
    (tmp / "net.yaml").write_text(STREAM_NET if stream_model else NET)
    session = open_session({"listen": [endpoint], "connect": [], **(sec or {})},
                           identity="driver" if sec else None)
    stops: list[float] = []
    lock = threading.Lock()

    def on_arm(cmd):
        if isinstance(cmd, Stop):
            with lock:
                stops.append(time.perf_counter())
        return None

    servers = [CommandServer(session, keys.arm_cmd("arm"), ARM_COMMANDS, on_arm)]
    # a driver also holds on the controller's halt publication (the safety stop's fast path)
    halt_sub = subscribe(session, keys.arm_halt("arm"), Stop, lambda _k, cmd: on_arm(cmd))
    servers += [CommandServer(session, keys.ft_cmd(s), (FtTare,), lambda _c: None) for s in ("wrist", "fixture")]
    token = declare_token(session, keys.alive_driver("bench"))
    ft = {s: Publisher(session, keys.ft(s), WrenchBatch) for s in ("wrist", "fixture")}
    state = Publisher(session, keys.arm_state("arm"), ArmState)
    # spike only into a running cycle (after a trip the controller starts the next one)
    running = {"since": None}

    def on_state(_key, msg):
        running["since"] = time.perf_counter() if msg.lifecycle == "running" else None

    state_sub = subscribe_state(session, keys.ctl_state, ControllerState, on_state)
    ctl = subprocess.Popen(
        [sys.executable, "-m", "controller.cli.main", "run", str(tmp / "cell.yaml"), "--no-progress",
         "--runs", str(tmp / "runs"), *([] if record else ["--no-record"]),
         *(["--keys", str(keydir)] if keydir else [])],
        stdout=subprocess.DEVNULL, stderr=open(tmp / "controller.log", "w"), cwd=ROOT,  # noqa: SIM115
    )
    # raw Zenoh under the same load: a ping from this (streaming) process to an echo process
    # and back, between the spikes; the floor any controller on this bus works above
    ping_key, pong_key = _ping_keys(sec)
    echo = subprocess.Popen([sys.executable, "-c", ECHO, endpoint, str(args.seconds + 60), json.dumps(sec or {}),
                             ping_key, pong_key], stdout=subprocess.PIPE, text=True)
    assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
    pongs: list[float] = []
    pong_sub = session.declare_subscriber(pong_key, lambda _s: pongs.append(time.perf_counter()))
    ping_pub = session.declare_publisher(ping_key)
    loaded_rtt: list[float] = []
    ping_at: float | None = None
    next_ping = t_start_ping = time.perf_counter() + 3.0
    quiet = np.zeros((1, 6))
    spike = np.array([[0.0, 0.0, -200.0, 0.0, 0.0, 0.0]])
    pose = (0.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0)
    latencies: list[float] = []
    lost = 0
    t_start = time.perf_counter()
    quiet_s = 5.0  # streaming only, no spikes: the controller's steady CPU load
    next_spike = t_start + 3.0 + quiet_s  # let the controller connect and start its first cycle
    pending: float | None = None
    seq = 0
    cpu0 = wall0 = None
    rec_pid: int | None = None
    rec0: float | None = None
    rec_wall0 = 0.0
    steady_cpu: float | None = None  # CPU % while only streaming
    try:
        while time.perf_counter() - t_start < args.seconds + 3.0 + quiet_s:
            now = time.perf_counter()
            if cpu0 is None and now - t_start > 3.0:
                cpu0, wall0 = cpu_seconds(ctl.pid), now
            if record and rec_pid is None and seq % 100 == 0:
                # cell run starts its recorder once it has loaded the cell: look until it is there
                rec_pid = recorder_pid(ctl.pid)
                if rec_pid:
                    rec0, rec_wall0 = cpu_seconds(rec_pid), now
            if steady_cpu is None and now - t_start > 3.0 + quiet_s:
                steady_cpu = 100 * (cpu_seconds(ctl.pid) - cpu0) / (now - wall0)
                cpu0, wall0 = cpu_seconds(ctl.pid), now
            seq += 1
            t = time.monotonic()
            since = running["since"]
            hot = (pending is None and ping_at is None and now >= next_spike and since is not None
                   and now - since > 0.05)
            ft["wrist"].put(WrenchBatch(seq=seq, t=np.array([t]), wrench=spike if hot else quiet))
            if hot:
                pending = time.perf_counter()
                with lock:
                    stops.clear()
            ft["fixture"].put(WrenchBatch(seq=seq, t=np.array([t]), wrench=quiet))
            if seq % 10 == 0:
                state.put(ArmState(t=t, seq=seq, cmd_id=0, status="holding", gripper="open", pose=pose,
                                   twist=(0.0,) * 6, target=pose, gripper_width=0.08, q=(), dq=(), tau=()))
            if pending is None and ping_at is None and now >= next_ping and now > t_start_ping:
                pongs.clear()
                ping_at = time.perf_counter()
                ping_pub.put(b"x" * 100)
            elif ping_at is not None:
                if pongs:
                    loaded_rtt.append((pongs[0] - ping_at) * 1e3)
                    ping_at, next_ping = None, time.perf_counter() + 0.02
                elif time.perf_counter() - ping_at > 1.0:
                    ping_at, next_ping = None, time.perf_counter() + 0.02
            if pending is not None:
                with lock:
                    first = stops[0] if stops else None
                if first is not None:
                    latencies.append((first - pending) * 1e3)
                    pending, next_spike = None, time.perf_counter() + 0.05
                elif time.perf_counter() - pending > 1.0:
                    lost += 1
                    pending, next_spike = None, time.perf_counter() + 0.05
            # 1 kHz, paced on the wall clock
            time.sleep(max(0.0, 0.001 - (time.perf_counter() - now)))
        cpu1, wall1 = cpu_seconds(ctl.pid), time.perf_counter()
        rec_cpu = None
        if rec_pid and rec0 is not None:
            rec_cpu = 100 * (cpu_seconds(rec_pid) - rec0) / (wall1 - rec_wall0)
    finally:
        # SIGINT, as Ctrl-C: cell run stops its recorder, which closes the file
        ctl.send_signal(signal.SIGINT)
        try:
            ctl.wait(30)
        except subprocess.TimeoutExpired:
            ctl.kill()
            ctl.wait()
    state_sub.close()
    halt_sub.close()
    pong_sub.undeclare()
    ping_pub.undeclare()
    echo.kill()
    echo.wait()
    rtt = zenoh_rtt(session, endpoint, sec=sec)
    token.undeclare()
    session.close()
    lat = np.array(latencies)
    p = np.percentile
    recording = next(iter((tmp / "runs").glob("*/run.mcap")), None)
    result = {
        "record": record,
        "secure": bool(sec),
        "recording_bytes": recording.stat().st_size if recording else None,
        "recorder_cpu_percent": round(rec_cpu, 1) if rec_cpu is not None else None,
        "samples": len(lat),
        "lost": lost,
        "p50_ms": round(float(p(lat, 50)), 3) if len(lat) else None,
        "p99_ms": round(float(p(lat, 99)), 3) if len(lat) else None,
        "max_ms": round(float(lat.max()), 3) if len(lat) else None,
        "controller_cpu_percent": round(steady_cpu, 1) if steady_cpu is not None else None,
        "controller_cpu_percent_with_faults": round(100 * (cpu1 - cpu0) / (wall1 - wall0), 1) if cpu0 is not None else None,
        # raw Zenoh's round trip from this process while it streams, between the spikes
        "zenoh_rtt_loaded_samples": len(loaded_rtt),
        "zenoh_rtt_loaded_p50_ms": round(float(p(loaded_rtt, 50)), 3) if loaded_rtt else None,
        "zenoh_rtt_loaded_p99_ms": round(float(p(loaded_rtt, 99)), 3) if loaded_rtt else None,
        # ... and idle, after the run (no streams anywhere)
        "zenoh_rtt_p50_ms": round(float(p(rtt, 50)), 3),
        "zenoh_rtt_p99_ms": round(float(p(rtt, 99)), 3),
        "ratio_p50_to_zenoh_rtt": round(float(p(lat, 50) / p(rtt, 50)), 2) if len(lat) else None,
        # the goal: p99 within 3x of raw Zenoh's round trip under the same load
        "ratio_p99_over_zenoh": (round(float(p(lat, 99) / p(loaded_rtt, 99)), 2)
                                 if len(lat) and loaded_rtt else None),
        "ratio_p99_over_idle_zenoh": round(float(p(lat, 99) / p(rtt, 99)), 2) if len(lat) else None,
        "streams": "2 x F/T at 1 kHz (1 sample per message), arm state at 100 Hz",
    }
    # what reached the controller (every run: lost batches are the transport's, not the models')
    result["stream_model"] = stream_model
    result["stream"] = stream_counts(tmp / "runs", bool(stream_model))
    return result


if __name__ == "__main__":
    main()
