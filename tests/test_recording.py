"""Recording a cell into MCAP (controller.observe.recording) over real Zenoh on loopback: topics, the
in-process recorder, the recorder process, ``cell record``, the reader's bad-input cases."""

from __future__ import annotations

import itertools
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bus import qos
from bus.keys import CellKeys
from bus.messages import ControllerState, Event, Marking, WrenchBatch
from bus.pubsub import EVENTS_HISTORY, Publisher, StatePublisher, subscribe
from bus.testing import loopback_pair
from controller.observe.recording import reader, topics
from controller.observe.recording.process import RecorderProcess
from controller.observe.recording.reader import RecordingError
from controller.observe.recording.recorder import record
from waiting import subscriber_known, wait_until

CELL = "rec_cell"
KEYS = CellKeys(CELL)


def batch(seq: int, n: int = 10) -> WrenchBatch:
    t = 0.001 * (np.arange(n) + seq * n)
    w = np.column_stack([np.sin(t), np.cos(t), -10 + t, 0.01 * t, -0.01 * t, 0 * t])
    return WrenchBatch(seq=seq, t=t, wrench=w)


def rows_of(b: WrenchBatch) -> list[dict]:
    return [json.loads(text) for text in topics.ft_json(b)]


def test_ft_rows_round_trip_to_the_bus_batch() -> None:
    b = batch(7)
    rows = rows_of(b)
    assert len(rows) == 10 and rows[0]["seq"] == 7
    assert rows[3]["force_norm"] == pytest.approx(float(np.linalg.norm(b.wrench[3, :3])), abs=1e-5)
    back = topics.batch_of(rows)
    assert back.seq == 7
    assert np.allclose(back.t, b.t, atol=1e-6) and np.allclose(back.wrench, b.wrench, atol=1e-5)


def test_ft_json_rows_hold_the_batch_values() -> None:
    b = batch(3)
    for got, t, w in zip(rows_of(b), b.t, b.wrench, strict=True):
        assert got.keys() == {"t", "seq", "force", "torque", "force_norm"} and got["seq"] == 3
        for k, v in (("force", w[:3]), ("torque", w[3:])):
            assert [got[k][a] for a in "xyz"] == pytest.approx(v.tolist(), abs=1e-5)
        assert got["t"] == pytest.approx(float(t), abs=1e-6)


def test_decision_rows_carry_label_and_confidence() -> None:
    ev = Event(t=1.0, seq=1, kind="decision", name="t1_classified",
               data={"classifier": "orientation", "label": "3", "confidence": 0.93})
    assert topics.decision_row(ev) == {"t": 1.0, "transition": "t1_classified", "classifier": "orientation",
                                       "label": "3", "confidence": 0.93}
    assert topics.decision_row(Event(t=1.0, seq=2, kind="firing", name="t1")) is None


def _publish_cell(session, stop: threading.Event, batches: int = 40) -> None:
    """A cell's traffic: two F/T streams, its state, a marking, events (one decision)."""
    # blocking, as a lock-stepped sim publishes (the real-time DROP may lose a batch before it
    # reaches the recorder on a starved machine: seen in CI, 380 of 400 samples)
    with Publisher(session, KEYS.ft("wrist"), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP) as wrist, \
            Publisher(session, KEYS.ft("fixture"), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP) as fixture:
        for seq in range(1, batches + 1):
            wrist.put(batch(seq))
            fixture.put(batch(seq))
            time.sleep(0.002)  # a sensor's pace (500 batches/s), not a synchronisation
        # a malformed sample on an F/T key: dropped and counted, never recorded
        session.put(KEYS.ft("wrist"), b"\x00garbage")


class _Seen:
    """What reached a session, per key: the last seq and the samples that did not decode.

    Its plain subscribers cover the keys a recorder in the same session subscribes to, and
    are known to the cell's session before the recorder is declared: Zenoh then sends the
    session every sample on those keys, and hands each to all the session's subscribers, so
    what this has seen a recorder declared since was handed too."""

    def __init__(self, session, cell, routes: dict[str, type]) -> None:
        self.last: dict[str, int] = {}
        self.rejected = 0
        self._subs = [subscribe(session, key, t, self._on, on_error=self._bad) for key, t in routes.items()]
        for key in routes:
            subscriber_known(cell, key)

    def _on(self, key: str, msg) -> None:
        self.last[key] = max(self.last.get(key, 0), msg.seq)

    def _bad(self, _key: str, _err: object) -> None:
        self.rejected += 1

    def has(self, want: dict[str, int]) -> bool:
        return all(self.last.get(k, 0) >= v for k, v in want.items())

    def close(self) -> None:
        for sub in self._subs:
            sub.close()


def test_record_takes_every_sample_the_late_state_and_the_decisions(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    with loopback_pair() as (cell, tool, _port):
        state = StatePublisher(cell, KEYS.ctl_state, ControllerState)
        marking = StatePublisher(cell, KEYS.ctl_marking, Marking)
        events = StatePublisher(cell, KEYS.ctl_events, Event, history=EVENTS_HISTORY)
        seen = _Seen(tool, cell, {KEYS.all_ft: WrenchBatch, KEYS.ctl_state: ControllerState,
                                  KEYS.ctl_marking: Marking, KEYS.ctl_events: Event})
        # published before the recorder exists: a late recorder still gets the current state
        state.put(ControllerState(t=0.5, seq=1, lifecycle="running", net="pih_insert", cycle=0))
        marking.put(Marking(t=0.5, seq=1, places={"s1_approach": ({},)}))
        wait_until(lambda: seen.has({KEYS.ctl_state: 1, KEYS.ctl_marking: 1}), 10,
                   "the first state and marking to reach the tool's session")
        stop = threading.Event()
        ready = threading.Event()
        result: list = []
        th = threading.Thread(target=lambda: result.append(
            record(tool, CELL, out, stop, ready=ready.set, metadata={"run": "r1"})))
        th.start()
        assert ready.wait(10)  # subscribed in the tool's session, which gets the cell's samples
        _publish_cell(cell, stop)
        marking.put(Marking(t=1.0, seq=2, places={"s2_settle": ({"adj": 0},)}))
        events.put(Event(t=1.0, seq=1, kind="decision", name="t1_classified",
                         data={"classifier": "orientation", "label": "2", "confidence": 0.8}))
        wait_until(lambda: seen.rejected >= 1 and seen.has({KEYS.ft("wrist"): 40, KEYS.ft("fixture"): 40,
                                                            KEYS.ctl_marking: 2, KEYS.ctl_events: 1}),
                   10, "every batch, the garbage sample, the marking and the decision at the tool")
        stop.set()
        th.join(15)
        seen.close()
        for p in (state, marking, events):
            p.close()
    (stats,) = result
    assert stats.rejected == 1
    streams = reader.ft_streams(out)
    assert sorted(streams) == ["fixture", "wrist"]
    for s in streams.values():
        assert len(s.t) == 400  # 40 batches of 10: none lost
        assert np.all(np.diff(s.seq) >= 0) and set(np.diff(s.seq).tolist()) <= {0, 1}
        assert np.all(np.diff(s.log_ns) > 0)  # each sensor's log time only increases
        assert np.allclose(s.t, 0.001 * np.arange(10, 410), atol=1e-6)
    msgs = list(reader.read_messages(out, ["/ctl/marking", "/ctl/state", "/ctl/decisions"]))
    by = {}
    for m in msgs:
        by.setdefault(m.topic, []).append(m.data)
    assert [d["active"] for d in by["/ctl/marking"]] == ["s1_approach", "s2_settle"]
    assert by["/ctl/state"][0]["lifecycle"] == "running"
    assert by["/ctl/decisions"] == [{"t": 1.0, "transition": "t1_classified", "classifier": "orientation",
                                     "label": "2", "confidence": 0.8}]
    meta = reader.metadata(out)
    assert meta["cell"] == CELL and meta["run"] == "r1"
    # the channels carry JSON schemas (Foxglove shows the fields)
    from mcap.reader import make_reader
    with open(out, "rb") as f:
        schemas = {s.name: json.loads(s.data) for s in make_reader(f).get_summary().schemas.values()}
    assert schemas["petricell.FtSample"]["properties"]["force"]["properties"].keys() == {"x", "y", "z"}


def test_a_stopped_recorder_waits_for_the_controllers_last_messages(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    with loopback_pair() as (cell, tool, _port):
        marking = StatePublisher(cell, KEYS.ctl_marking, Marking)
        stop, ready = threading.Event(), threading.Event()
        th = threading.Thread(target=record, args=(tool, CELL, out, stop),
                              kwargs={"ready": ready.set, "expect": {"marking": 2}})
        th.start()
        assert ready.wait(10)
        subscriber_known(cell, KEYS.ctl_marking)
        marking.put(Marking(t=1.0, seq=1, places={"a": ({},)}))
        stop.set()  # ... before the controller's last marking went out
        th.join(1.0)  # the last marking comes late: time passing is the test
        assert th.is_alive(), "the recorder closed before the controller's last marking"
        marking.put(Marking(t=2.0, seq=2, places={}))
        th.join(15)
        marking.close()
    assert [m.data["seq"] for m in reader.read_messages(out, ["/ctl/marking"])] == [1, 2]


def test_record_refuses_to_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    out.write_bytes(b"precious")
    with loopback_pair() as (_cell, tool, _port), pytest.raises(FileExistsError, match="never overwrites"):
        record(tool, CELL, out, threading.Event())
    assert out.read_bytes() == b"precious"


def test_a_recorder_told_the_last_batches_waits_for_them_and_no_longer(tmp_path: Path) -> None:
    """``expect`` may name the driver's streams (``ft/<sensor>``, the seq of the newest batch the
    controller received): the recorder stops once it has those, so the recording holds every
    input the controller acted on, and does not wait for the streams to go quiet."""
    out = tmp_path / "run.mcap"
    with loopback_pair() as (cell, tool, _port):
        stop = threading.Event()
        ready = threading.Event()
        result: list = []
        expect: dict[str, int] = {}
        th = threading.Thread(target=lambda: result.append(record(tool, CELL, out, stop, ready=ready.set,
                                                                  expect=expect)))
        th.start()
        assert ready.wait(10)
        with Publisher(cell, KEYS.ft("wrist"), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP) as wrist, \
                Publisher(cell, KEYS.ft("fixture"), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP) as fixture:
            for seq in range(1, 41):
                wrist.put(batch(seq))
                fixture.put(batch(seq))
            # the controller's view: it received batch 40 of each; a stream that goes on after it
            # (a driver outlives the run) must not hold the recorder up
            expect.update({"ft/wrist": 40, "ft/fixture": 40})
            t0 = time.monotonic()
            stop.set()
            for seq in range(41, 400):
                wrist.put(batch(seq))
                time.sleep(0.002)
                if not th.is_alive():
                    break
            th.join(15)
            took = time.monotonic() - t0
    assert took < 3.0, took  # once it had batch 40 (DRAIN_MAX_S is 5 s)
    streams = reader.ft_streams(out)
    for name in ("wrist", "fixture"):
        assert set(range(1, 41)) <= set(streams[name].seq.tolist()), name


def test_reader_names_the_file_of_bad_input(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"nope\.mcap: cannot read"):
        list(reader.read_messages(tmp_path / "nope.mcap"))
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file at all")
    with pytest.raises(RecordingError, match=r"bad\.mcap: not a readable MCAP recording"):
        list(reader.read_messages(bad))
    assert reader.metadata(bad) == {}


def _recorder_cli(port: int, out: Path, *extra: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "controller.observe.recording", "--connect", f"tcp/127.0.0.1:{port}",
                             "--cell-id", CELL, "--out", str(out), *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


class _Stream:
    """A sensor streaming batches 1, 2, ... on both F/T keys until stopped (every 2 ms: a pace,
    not a synchronisation): a recorder started while it runs says ready only once it has
    received a sample, so the test knows it records without guessing how long that takes."""

    def __init__(self, session) -> None:
        self.last = 0
        self._stop = threading.Event()
        # blocking, as a lock-stepped sim publishes: the real-time streams' DROP may lose a batch
        # on a starved machine before it reaches the recorder (seen at load 6: 436 of 434-456),
        # which is not the recorder's loss
        self._pubs = [Publisher(session, KEYS.ft(s), WrenchBatch, qos_profile=qos.STREAM_LOCKSTEP)
                      for s in ("wrist", "fixture")]
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.wait(0.002):
            seq = self.last + 1
            for p in self._pubs:
                p.put(batch(seq))
            self.last = seq

    def stop(self) -> int:
        """Stop it; the seq of the last batch sent."""
        self._stop.set()
        self._th.join(10)
        for p in self._pubs:
            p.close()
        return self.last


def _recorded_up_to(path: Path, sensor: str, last: int, first: int) -> None:
    """The recording holds ``sensor``'s batches without a gap from ``first`` (the first sent
    after the recorder said ready: what it promises) up to the last one sent. Before ready the
    links Zenoh is still meshing may lose one (seen under CI load: batch 80 of 79-197)."""
    s = reader.ft_streams(path)[sensor]
    seqs = sorted(set(s.seq.tolist()))
    assert seqs and seqs[0] <= first and seqs[-1] == last, (seqs[:3], seqs[-3:], first, last)
    after = [q for q in seqs if q >= first]
    assert after == list(range(first, last + 1)), (after[:3], after[-3:], first, last)
    assert len(s.t) == 10 * len(seqs)


@pytest.mark.slow
def test_the_recorder_process_closes_its_file_on_sigterm_and_when_its_parent_dies(tmp_path: Path) -> None:
    with loopback_pair() as (cell, _tool, port):
        stream = _Stream(cell)
        rec = RecorderProcess(f"tcp/127.0.0.1:{port}", CELL, tmp_path / "a.mcap", log_path=tmp_path / "a.log").start()
        first = stream.last + 1
        wait_until(lambda: stream.last >= first + 20, 10, "20 batches sent after ready")
        last = stream.stop()
        assert rec.stop() == 0  # stopped without the controller's seqs: drains until F/T is quiet
        _recorded_up_to(tmp_path / "a.mcap", "wrist", last, first)
        assert "recorded" in (tmp_path / "a.log").read_text()
        # the parent's pipe closes (cell run killed): the recorder still closes its file
        stream = _Stream(cell)
        proc = _recorder_cli(port, tmp_path / "b.mcap", "--stdin-control")
        assert proc.stdout.readline().strip() == b"ready"
        first = stream.last + 1
        wait_until(lambda: stream.last >= first + 20, 10, "20 batches sent after ready")
        last = stream.stop()
        proc.stdin.close()
        assert proc.wait(15) == 0
        _recorded_up_to(tmp_path / "b.mcap", "fixture", last, first)
        from mcap.reader import make_reader
        with open(tmp_path / "b.mcap", "rb") as f:
            assert make_reader(f).get_summary() is not None  # closed properly: summary and index
        # a burst of signals: handlers interrupting handlers take no lock (bus.stopflag)
        stream = _Stream(cell)
        proc = _recorder_cli(port, tmp_path / "c.mcap")
        assert proc.stdout.readline().strip() == b"ready"
        first = stream.last + 1
        wait_until(lambda: stream.last >= first + 20, 10, "20 batches sent after ready")
        last = stream.stop()
        for _ in range(300):
            if proc.poll() is not None:
                break
            proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
        _recorded_up_to(tmp_path / "c.mcap", "fixture", last, first)


def test_a_recording_cut_short_reads_up_to_the_cut(tmp_path: Path) -> None:
    import foxglove
    from foxglove.mcap import MCAPWriteOptions

    path = tmp_path / "full.mcap"
    ctx = foxglove.Context()
    w = foxglove.open_mcap(path, context=ctx, writer_options=MCAPWriteOptions(chunk_size=2048, compression=None))
    ch = foxglove.Channel("/ft/wrist", schema=topics.FT_SAMPLE, context=ctx)
    for i, row in enumerate(topics.ft_json(batch(1, n=500))):
        ch.log(row, log_time=1_000_000 * (i + 1))
    w.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    n = len(reader.ft_streams(cut).get("wrist", reader.FtStream("wrist", *(np.zeros(0),) * 4)).t)
    assert 0 < n < 500


def test_recorder_process_bad_arguments_exit_2_with_one_line(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep")
    p = subprocess.run([sys.executable, "-m", "controller.observe.recording", "--connect", "tcp/127.0.0.1:1",
                        "--cell-id", CELL, "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "never overwrites" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == b"keep"
    p = subprocess.run([sys.executable, "-m", "controller.observe.recording", "--connect", "tcp/127.0.0.1:1",
                        "--cell-id", CELL, "--out", str(tmp_path / "y.mcap"), "--meta", "novalue"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "KEY=VALUE" in p.stderr


def _cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True, timeout=60)


def test_cell_record_records_for_a_duration_and_checks_its_arguments(tmp_path: Path) -> None:
    with loopback_pair() as (cell, _tool, port):
        stop = threading.Event()
        # traffic through the whole --duration: bursts of 10 batches every 0.2 s (a pace)
        th = threading.Thread(target=lambda: [(_publish_cell(cell, stop, batches=10), time.sleep(0.2))
                                              for _ in range(15)], daemon=True)
        th.start()
        out = tmp_path / "r.mcap"
        p = _cell("record", CELL, "-o", str(out), "--connect", f"tcp/127.0.0.1:{port}", "--duration", "1.5")
        th.join(30)
    assert p.returncode == 0, p.stderr
    assert "messages on" in p.stderr
    assert len(reader.ft_streams(out)["wrist"].t) > 0
    for args, needle in [(["record", CELL, "-o", str(out)], "exists"),
                         (["record", CELL, "-o", str(tmp_path / "r.txt")], "must end in .mcap"),
                         (["record", CELL, "-o", str(tmp_path / "no" / "r.mcap")], "no such directory"),
                         (["record", "bad id", "-o", str(tmp_path / "z.mcap")], "not a valid name"),
                         (["record", CELL, "-o", str(tmp_path / "z.mcap"), "--duration", "0"], "must be positive")]:
        p = _cell(*args)
        assert p.returncode == 2 and needle in p.stderr, (args, p.stderr)
        assert "Traceback" not in p.stderr


@pytest.mark.slow
def test_a_cell_run_is_recorded_and_replays_its_skills_and_ft_streams(tmp_path: Path) -> None:
    """``cell run`` (real controller, real sim) records run.mcap: the recorded markings are
    the ones the run log replays to, every F/T batch is there, and ``cell replay --publish``
    puts the same batches and skills back on the bus."""
    from bus.messages import ActiveSkills
    from bus.pubsub import subscribe, subscribe_state
    from bus.testing import free_port
    from controller.observe.monitor.replay import replay_steps
    from controller.observe.netpicture import load_net_or_cell
    from controller.runlog import read_events

    root = Path(__file__).resolve().parents[1]
    cell_file = root / "cells" / "pih_single_arm.yaml"
    p = subprocess.run([sys.executable, "-m", "controller.cli.main", "run", str(cell_file), "--cycles", "1",
                        "--endpoint", f"tcp/127.0.0.1:{free_port()}", "--runs", str(tmp_path / "runs"),
                        "--no-progress"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    run_dir = Path(json.loads(p.stdout)["run_dir"])
    mcap = run_dir / "run.mcap"
    assert mcap.is_file()
    net, _ = load_net_or_cell(cell_file)
    events = list(read_events(run_dir))
    want = [s.payload["places"] for s in replay_steps(net, events) if s.kind == "marking"]
    got = [m.data["places"] for m in reader.read_messages(mcap, ["/ctl/marking"])]
    assert got == want  # the recording saw every marking the controller published
    streams = reader.ft_streams(mcap)
    assert sorted(streams) == ["fixture", "wrist"]
    for s in streams.values():
        # within the run (from the first cycle's reset, when the driver clock restarts) no batch
        # is missing: the sim's counter only restarts at a reset
        first_reset = int(np.argmax(np.diff(s.t) < 0)) + 1
        steps = np.diff(s.seq[first_reset:])
        assert set(steps[steps >= 0].tolist()) <= {0, 1}, s.sensor
    skills = [m.data["skills"] for m in reader.read_messages(mcap, ["/ctl/skills"])]
    assert any(skills)

    # replay it onto a network of ours, as the run's driver and controller
    got_ft: list[WrenchBatch] = []
    got_skills: list[ActiveSkills] = []
    with loopback_pair() as (listener, _other, port):
        keys = CellKeys("replay_z")
        f_sub = subscribe(listener, keys.ft("wrist"), WrenchBatch, lambda _k, m: got_ft.append(m))
        s_sub = subscribe_state(listener, keys.ctl_skills, ActiveSkills, lambda _k, m: got_skills.append(m))
        r = subprocess.run([sys.executable, "-m", "controller.cli.main", "replay", str(run_dir), "--net", str(cell_file),
                            "--speed", "0", "--publish", "--as", "replay_z", "--connect", f"tcp/127.0.0.1:{port}",
                            "--quiet", "--linger", "1"], capture_output=True, text=True, timeout=300)
        f_sub.close()
        s_sub.close()
    assert r.returncode == 0, r.stderr
    wrist = streams["wrist"]
    assert sum(len(b.t) for b in got_ft) == len(wrist.t)
    assert np.allclose(np.concatenate([b.t for b in got_ft]), wrist.t)
    assert np.allclose(np.concatenate([b.wrench for b in got_ft]), wrist.wrench)
    assert [b.seq for b in got_ft] == [int(k) for k, _ in itertools.groupby(wrist.seq)]  # batch by batch
    assert [[s.to_dict() for s in m.skills] for m in got_skills] == skills


def test_tool_endpoint_follows_the_bus_block() -> None:
    from controller.cli.driving import tool_endpoint

    assert tool_endpoint({"endpoint": "tcp/127.0.0.1:9001"}) == "tcp/127.0.0.1:9001"
    assert tool_endpoint({"connect": ["tcp/10.0.0.5:7447"], "listen": ["tcp/0.0.0.0:7000"]}) == "tcp/10.0.0.5:7447"
    assert tool_endpoint({"listen": ["tcp/127.0.0.1:7000"]}) == "tcp/127.0.0.1:7000"  # the controller listens
    assert tool_endpoint({}) == "tcp/127.0.0.1:7447"


@pytest.mark.slow
def test_cell_run_no_record_leaves_no_recording(tmp_path: Path) -> None:
    from bus.testing import free_port

    cell_file = Path(__file__).resolve().parents[1] / "cells" / "pih_single_arm.yaml"
    p = subprocess.run([sys.executable, "-m", "controller.cli.main", "run", str(cell_file), "--cycles", "1",
                        "--endpoint", f"tcp/127.0.0.1:{free_port()}", "--runs", str(tmp_path / "runs"),
                        "--no-progress", "--no-record"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    run_dir = Path(json.loads(p.stdout)["run_dir"])
    assert (run_dir / "events.jsonl").is_file()
    assert not (run_dir / "run.mcap").exists() and not (run_dir / "recorder.log").exists()


def test_cell_record_stops_on_sigint_before_its_duration(tmp_path: Path) -> None:
    import signal

    with loopback_pair() as (_cell, _tool, port):
        out = tmp_path / "r.mcap"
        proc = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "record", CELL, "-o", str(out),
                                 "--connect", f"tcp/127.0.0.1:{port}", "--duration", "600"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert "recording cell" in proc.stderr.readline()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0
    assert reader.metadata(out)["cell"] == CELL  # closed properly
