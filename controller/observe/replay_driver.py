"""A recorded run played back as a live driver of its cell (``cell replay-driver RUN``).

:func:`load_run` reads a run directory (``run.mcap``, ``events.jsonl``, ``cell.yaml``) into
step batches: each sensor's F/T batch, the arm states and the ground truth the driver had
published in that batch, and the batch's end time (the sim clock tick that followed them).
:class:`ReplayDriver` (a :class:`~bus.driver.DriverNode`) serves them on the cell's keys: its
liveliness token and ``hw.info``, every arm command (valid ones accepted, malformed ones
refused by the codec, a guarded move on an unknown sensor rejected), tare, and for a recording
of a simulated cell the sim keys too, so that ``cell run --driver external`` runs its cycles
against it: every ``sim.reset`` starts the next recorded cycle (``sim.inject`` picks the cycle
recorded with that seed and refuses other injections: the recording cannot show them).

Determinism: the controller must see what it saw when the run was recorded, in the same
order and at the same driver times, to take the same decisions:

* lock-step as the sim does it: with a controller connected the driver never publishes past
  ``t_ack + lookahead``;
* a **command gate**: the run log says at which driver time the controller sent each arm
  command; a batch ending after that time goes out only once the live controller has sent
  that command (else a recorded arm state showing the command's effect could reach the
  controller before it sent the command). A controller that never sends it has diverged from
  the recording: after ``gate_timeout_s`` of wall time the gate opens and the replay goes on;
* **command ids**: the recorded arm states carry the recorded command ids; the k-th command
  the live controller sends to an arm in a cycle takes the place of the k-th recorded one,
  and states carry its live id (0, which no controller uses, for one it has not sent).

Without a reset (a probe, a monitor) the recording plays from its start on one monotonic
clock, paced to wall time while no controller acknowledges. What the recording lacks is not
invented: arm states have no joints and a zero twist, the ground truth no part poses, and the
TCP-in-flange pose of ``hw.info`` is the identity. A watchdog hold stops the playback (a
recording cannot show the arm holding) and repeats each arm's last state as ``watchdog``.
"""

from __future__ import annotations

import bisect
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
import zenoh

from bus.driver import DriverNode
from bus.errors import CommandRejected, MessageError
from bus.lockstep import LOOKAHEAD_S
from bus.messages import (
    ArmInfo,
    ArmState,
    DriverInfo,
    FtTare,
    Gripper,
    GroundTruth,
    GuardedMove,
    ImpedanceTarget,
    Injection,
    InjectRequest,
    ResetDone,
    ResetRequest,
    SensorInfo,
    Stop,
)
from bus.messages.hw import ANGULAR_SPEED_MAX, DAMPING_MAX, LINEAR_SPEED_MAX, STIFFNESS_MAX
from controller.observe.recording.reader import RecordingError, metadata, read_messages

log = logging.getLogger(__name__)

RECORDING = "run.mcap"
EVENTS = "events.jsonl"
#: how long the command gate waits for a command the recording says comes next (wall s)
GATE_TIMEOUT_S = 10.0
IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
#: injection fields a ``sim.inject`` may override, compared with the recorded cycle's
_OVERRIDES = ("hole_offset_m", "grasp_offset_m", "grasp_angle_offset_rad", "bad_part", "friction",
              "clearance_m", "sensor_bias")


class ReplayError(ValueError):
    """A run that cannot be replayed; the message names the file (and line)."""


@dataclass
class Batch:
    """What the driver published in one step batch, ending at driver time ``t``."""

    t: float
    ft: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    states: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    truths: list[dict[str, Any]] = field(default_factory=list)


@dataclass
class RecordedCommand:
    """An arm command the controller sent: driver time, arm, type, and its id if known."""

    t: float
    arm: str
    msg: str
    rid: int | None = None


@dataclass
class Cycle:
    """One recorded controller cycle and the driver epoch (sim time from 0) it ran in."""

    index: int
    seed: int | None
    injection: dict[str, Any] | None
    sim_cycle: int
    batches: list[Batch]
    commands: dict[str, list[RecordedCommand]]


@dataclass
class Recording:
    """A run, ready to replay."""

    run_dir: Path
    cell_id: str
    driver: str
    kind: str
    sensors: dict[str, str | None]  # sensor -> the arm it is on (None: fixture)
    arms: list[str]
    ft_rate_hz: float
    batch: int
    state_rate_hz: float
    epochs: list[list[Batch]]
    cycles: list[Cycle]

    @property
    def batch_s(self) -> float:
        """Driver time one batch covers (s)."""
        return self.batch / self.ft_rate_hz


# -- reading a run ------------------------------------------------------------------------------


def _split_epochs(rows: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """Rows cut where the driver clock went back (a sim reset)."""
    epochs: list[list[dict[str, Any]]] = [[]]
    prev = -np.inf
    for r in rows:
        if r["t"] < prev - 1e-9:
            epochs.append([])
        epochs[-1].append(r)
        prev = r["t"]
    return [e for e in epochs if e]


def _ft_batches(rows: list[dict[str, Any]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """One sensor's rows of an epoch grouped back into the bus batches they came in."""
    out: list[tuple[np.ndarray, np.ndarray]] = []
    group: list[dict[str, Any]] = []
    for r in [*rows, None]:
        if group and (r is None or r["seq"] != group[0]["seq"]):
            t = np.array([g["t"] for g in group], dtype=float)
            w = np.array([[g["force"]["x"], g["force"]["y"], g["force"]["z"],
                           g["torque"]["x"], g["torque"]["y"], g["torque"]["z"]] for g in group], dtype=float)
            out.append((t, w.reshape(len(group), 6)))
            group = []
        if r is not None:
            group.append(r)
    return out


def _epoch_batches(ft: dict[str, list[dict[str, Any]]], states: dict[str, list[dict[str, Any]]],
                   truths: list[dict[str, Any]]) -> list[Batch]:
    """One epoch's step batches: the F/T batches ending at the same time, and the states and
    truth published up to that time. The batch ends at the most precise time on record (arm
    states and truth carry the full float; F/T rows microseconds)."""
    by_end: dict[float, Batch] = {}
    for sensor, rows in ft.items():
        for t, w in _ft_batches(rows):
            key = round(float(t[-1]), 6)
            by_end.setdefault(key, Batch(key)).ft[sensor] = (t, w)
    ends = sorted(by_end)
    batches = [by_end[e] for e in ends]
    if not batches:
        return []

    def place(t: float) -> Batch | None:
        i = bisect.bisect_left(ends, t - 1e-7)
        return batches[i] if i < len(batches) else None

    for arm, rows in states.items():
        for r in rows:
            b = place(r["t"])
            if b is not None:
                b.states.append((arm, r))
                if abs(r["t"] - b.t) < 1e-6:
                    b.t = float(r["t"])
    for r in truths:
        b = place(r["t"])
        if b is not None:
            b.truths.append(r)
            if abs(r["t"] - b.t) < 1e-6:
                b.t = float(r["t"])
    return batches


def _events(path: Path) -> list[dict[str, Any]]:
    out = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read the run log ({exc.strerror or exc})") from None
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines):
                break  # the last line of a killed controller may be cut
            raise ReplayError(f"{path}:{n}: not a JSON line") from None
        if isinstance(rec, dict):
            out.append(rec)
    return out


def _cell_file(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "cell.yaml"
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return {}
    return data if isinstance(data, dict) else {}


def _median_rate(times: list[float], default: float) -> float:
    d = np.diff(np.asarray(times, dtype=float))
    d = d[d > 1e-9]
    return float(1.0 / np.median(d)) if d.size else default


def infer_ids(cmds: list[RecordedCommand], observed: list[int], where: str) -> None:
    """Give the recorded commands of one cycle their ids. The controller numbers commands
    from one counter, so one cycle's arm commands have consecutive ids; the ids the arm states
    show (motion commands: a gripper command sets none) fix where the run starts. A log that
    kept every id needs none of this."""
    if all(c.rid is not None for c in cmds):
        return
    motion = [j for j, c in enumerate(cmds) if c.msg != "arm.gripper"]
    if not observed or not motion:
        return
    r0 = observed[0] - motion[0]
    if all(0 <= o - r0 < len(cmds) and cmds[o - r0].msg != "arm.gripper" for o in observed):
        for j, c in enumerate(cmds):
            c.rid = r0 + j
        return
    log.warning("%s: command ids are not consecutive; matching the ids the states show in order", where)
    for o, j in zip(observed, motion, strict=False):
        cmds[j].rid = o


def load_run(run: Path) -> Recording:
    """Read a run directory (or its ``run.mcap``) for replay; :class:`ReplayError` if it cannot
    be replayed."""
    run = Path(run)
    run_dir = run.parent if run.name == RECORDING else run
    mcap, events_path = run_dir / RECORDING, run_dir / EVENTS
    if not run_dir.is_dir():
        raise ReplayError(f"{run_dir}: no such run directory")
    if not mcap.exists():
        raise ReplayError(f"{mcap}: no recording in this run (was it made with --no-record?)")
    ft: dict[str, list[dict[str, Any]]] = {}
    states: dict[str, list[dict[str, Any]]] = {}
    truths: list[dict[str, Any]] = []
    try:
        for m in read_messages(mcap):
            if m.topic.startswith("/ft/"):
                ft.setdefault(m.topic[4:], []).append(m.data)
            elif m.topic.startswith("/arm/") and m.topic.endswith("/state"):
                states.setdefault(m.topic[5:-6], []).append(m.data)
            elif m.topic == "/sim/truth":
                truths.append(m.data)
    except RecordingError as exc:
        raise ReplayError(str(exc)) from None
    if not ft:
        raise ReplayError(f"{mcap}: no F/T samples to play")
    try:
        ft_epochs = {s: _split_epochs(rows) for s, rows in ft.items()}
        st_epochs = {a: _split_epochs(rows) for a, rows in states.items()}
        tr_epochs = _split_epochs(truths)
        n = len(next(iter(ft_epochs.values())))
        for name, e in [*ft_epochs.items(), *st_epochs.items(), *([("/sim/truth", tr_epochs)] if truths else [])]:
            if len(e) != n:
                raise ReplayError(f"{mcap}: {name} has {len(e)} clock epochs, the F/T streams {n}")
        epochs = [_epoch_batches({s: e[i] for s, e in ft_epochs.items()}, {a: e[i] for a, e in st_epochs.items()},
                                 tr_epochs[i] if truths else []) for i in range(n)]
        sample_t = [r["t"] for r in next(iter(ft_epochs.values()))[-1]]
        ft_rate = _median_rate(sample_t, 1000.0)
        batch = int(np.median([len(t) for b in epochs[-1] for t, _ in b.ft.values()]))
        state_rate = _median_rate([r["t"] for r in next(iter(st_epochs.values()))[-1]], 100.0) if states else 100.0
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ReplayError):
            raise
        raise ReplayError(f"{mcap}: not a petricell run recording ({type(exc).__name__}: {exc})") from None
    cell = _cell_file(run_dir)
    hw = cell.get("hardware") if isinstance(cell.get("hardware"), dict) else {}
    mounts = {s.get("name"): s.get("mount") for s in hw.get("ft_sensors") or [] if isinstance(s, dict)}
    sensors = {s: (mounts.get(s) if mounts.get(s) in states else None) for s in sorted(ft)}
    kind = "sim" if truths or "sim" in hw else "real"
    cell_id = str(metadata(mcap).get("cell") or cell.get("cell") or "cell")
    rec = Recording(run_dir, cell_id, str(hw.get("driver") or "sim"), kind, sensors, sorted(states),
                    ft_rate, max(1, batch), state_rate, epochs, [])
    rec.cycles = _cycles(events_path, rec, tr_epochs if truths else [])
    return rec


def _cycles(path: Path, rec: Recording, truth_epochs: list[list[dict[str, Any]]]) -> list[Cycle]:
    """The controller's cycles of the run log, each with its epoch and commands."""
    if not path.exists():
        return []
    starts: list[dict[str, Any]] = []
    ends: dict[int, dict[str, Any]] = {}
    commands: dict[int, list[RecordedCommand]] = {}
    for r in _events(path):
        kind = r.get("type")
        if kind == "cycle":
            starts.append(r)
        elif kind == "cycle.end" and isinstance(r.get("cycle"), int):
            ends[r["cycle"]] = r
        elif kind == "command" and starts:
            name = str(r.get("name", ""))
            parts = name.split("/")
            if len(parts) >= 3 and parts[-3] == "arm" and parts[-1] == "cmd":
                idx = r["cycle"] if isinstance(r.get("cycle"), int) else starts[-1]["cycle"]
                cid = r.get("id")  # the id sent, in logs that keep it (0: before the client set it)
                rid = cid if isinstance(cid, int) and not isinstance(cid, bool) and cid > 0 else None
                commands.setdefault(idx, []).append(
                    RecordedCommand(float(r.get("t") or 0.0), parts[-2], str(r.get("msg")), rid))
    sim_cycles = [int(e[0]["cycle"]) for e in truth_epochs]
    cycles = []
    for k, s in enumerate(starts):
        idx = int(s.get("cycle", k))
        truth = (ends.get(idx) or {}).get("truth") or {}
        sim_cycle = truth.get("cycle") if isinstance(truth.get("cycle"), int) else None
        if sim_cycle is not None and sim_cycle in sim_cycles:
            e = sim_cycles.index(sim_cycle)
        elif len(rec.epochs) >= len(starts) - k:  # no truth: the last epochs, in order
            e = len(rec.epochs) - (len(starts) - k)
        else:
            continue
        cmds = commands.get(idx, [])
        observed = sorted({int(row["cmd_id"]) for b in rec.epochs[e] for _, row in b.states if row["cmd_id"]})
        infer_ids(cmds, observed, f"{path}: cycle {idx}")
        inj = truth_epochs[e][0]["injection"] if truth_epochs else s.get("injection")
        if isinstance(inj, dict):
            inj = {k2: v for k2, v in inj.items() if k2 != "error_class"}
        by_arm: dict[str, list[RecordedCommand]] = {a: [] for a in rec.arms}
        for c in cmds:
            by_arm.setdefault(c.arm, []).append(c)
        seed = s.get("seed")
        cycles.append(Cycle(idx, seed if isinstance(seed, int) else None, inj if isinstance(inj, dict) else None,
                            sim_cycle if sim_cycle is not None else e, rec.epochs[e], by_arm))
    return cycles


# -- the driver ---------------------------------------------------------------------------------


class ReplayDriver(DriverNode):
    """Serves a :class:`Recording` on ``session`` as the driver of its cell (module docstring).

    ``cycle_started(index)`` (optional) is called on the owner thread when a reset starts a
    recorded cycle; :attr:`diverged` lists the command gates that timed out.
    """

    def __init__(self, recording: Recording, session: zenoh.Session, *, cell_id: str | None = None,
                 lookahead_s: float = LOOKAHEAD_S, gate_timeout_s: float = GATE_TIMEOUT_S,
                 cycle_started: Callable[[int], None] | None = None) -> None:
        self.rec = recording
        self.gate_timeout_s = gate_timeout_s
        self.cycle_started = cycle_started
        self.diverged: list[str] = []
        self._rlock = threading.Lock()
        self._cycle: Cycle | None = None
        self._current = -1  # the recorded cycle playing (index into rec.cycles)
        self._pending: int | None = None  # the cycle sim.inject chose for the next reset
        self._epoch = recording.epochs[0]
        self._free_epoch = 0
        self._offset = 0.0  # free play: added to recorded times, so the clock never goes back
        self._pos = 0
        self._t = 0.0
        self._steps = 0
        self._map: dict[int, int] = {}
        self._received = {a: 0 for a in recording.arms}
        self._gate_since: float | None = None
        self._gate_open = False
        self._held = False
        self._anchor: tuple[float, float] | None = None
        self._last: dict[str, ArmState] = {}
        super().__init__(session, cell_id or recording.cell_id, driver=recording.driver, realtime=False,
                         lookahead_s=lookahead_s, batch_s=recording.batch_s)

    # ------------------------------------------------------------------ what it serves
    def info(self) -> DriverInfo:
        """Arms and sensors as recorded, at the recorded rates; limits the protocol's own."""
        r = self.rec
        arms = tuple(ArmInfo(
            name=a, joints=(), wrist_sensor=next((s for s, on in r.sensors.items() if on == a), None),
            tcp_in_flange=IDENTITY, stiffness_max=(STIFFNESS_MAX,) * 6, damping_max=(DAMPING_MAX,) * 6,
            speed_max_mps=LINEAR_SPEED_MAX, angular_speed_max=ANGULAR_SPEED_MAX, gripper_width_max_m=0.5,
            state_rate_hz=round(r.state_rate_hz, 3)) for a in r.arms)
        sensors = tuple(SensorInfo(
            name=s, attached_to=on or "fixture", frame="tcp" if on else "world", origin=(0.0, 0.0, 0.0),
            rate_hz=round(r.ft_rate_hz, 3), batch=r.batch) for s, on in r.sensors.items())
        return self.driver_info(kind=r.kind, arms=arms, sensors=sensors)

    def clock(self) -> float:
        """The end of the last batch played (0 right after a reset)."""
        return self._t

    def next_time(self) -> float:
        """The end of the next batch to play."""
        if self._pos < len(self._epoch):
            return self._epoch[self._pos].t + self._offset
        return self._t + self.batch_s

    # ------------------------------------------------------------------ arm commands
    def _command(self, arm: str, cmd: Any) -> Callable[[], None]:
        with self._rlock:
            k = self._received[arm]
            self._received[arm] = k + 1
            cyc = self._cycle
            recorded = cyc.commands.get(arm, []) if cyc is not None else []
            if k < len(recorded):
                rc = recorded[k]
                if rc.msg != cmd.TYPE:
                    log.warning("arm %s command %d: %s, the recording has %s", arm, k, cmd.TYPE, rc.msg)
                if rc.rid is not None:
                    self._map[rc.rid] = cmd.id
        return self._resume

    def _resume(self) -> None:
        self._held = False  # the next valid command ends a watchdog hold

    def on_impedance(self, arm: str, cmd: ImpedanceTarget) -> Callable[[], None]:
        """Accepted (the recording shows what it did)."""
        return self._command(arm, cmd)

    def on_guarded(self, arm: str, cmd: GuardedMove) -> Callable[[], None]:
        """Accepted unless it guards a sensor the recording does not have."""
        if cmd.sensor is not None and cmd.sensor not in self.rec.sensors:
            raise CommandRejected(f"sensor: no F/T sensor {cmd.sensor!r} (have {', '.join(self.rec.sensors)})")
        return self._command(arm, cmd)

    def on_stop(self, arm: str, cmd: Stop) -> Callable[[], None]:
        """Accepted."""
        return self._command(arm, cmd)

    def on_gripper(self, arm: str, cmd: Gripper) -> Callable[[], None]:
        """Accepted."""
        return self._command(arm, cmd)

    def on_tare(self, sensor: str, cmd: FtTare) -> None:
        """Acknowledged: the recorded samples are tared as they were."""
        return None

    def on_watchdog(self) -> None:
        """Stop playing; repeat each arm's last state as held by the watchdog."""
        self._held = True
        for arm, st in self._last.items():
            self.publish_arm_state(arm, self.arm_state(arm, **{**_fields(st), "t": self._t, "status": "watchdog"}))

    # ------------------------------------------------------------------ sim keys
    def _find(self, seed: int | None) -> int:
        cycles = self.rec.cycles
        if not cycles:
            raise CommandRejected(f"{self.rec.run_dir}: the run log has no cycles to replay")
        if seed is None:
            if self._current + 1 < len(cycles):
                return self._current + 1
            raise CommandRejected(f"all {len(cycles)} recorded cycles have been played")
        # from the cycle playing: a controller that retries a reset gets the same cycle again
        for i in range(max(self._current, 0), len(cycles)):
            if cycles[i].seed == seed:
                return i
        seeds = ", ".join(str(c.seed) for c in cycles)
        raise CommandRejected(f"seed: no recorded cycle with seed {seed} to play next (the run recorded "
                              f"seeds {seeds}; {self._current + 1} played)")

    def on_controller(self, alive: bool) -> None:
        """A new controller replays the recording from its first cycle."""
        if alive:
            with self._rlock:
                self._current, self._pending = -1, None

    def on_inject(self, cmd: InjectRequest) -> Injection:
        """The injection of the recorded cycle with this seed; other overrides are refused."""
        with self._rlock:
            i = self._find(cmd.seed)
        cyc = self.rec.cycles[i]
        if cyc.injection is None:
            raise CommandRejected(f"cycle {cyc.index}: the recording has no injection")
        inj = Injection.from_dict(cyc.injection)
        for name in _OVERRIDES:
            want = getattr(cmd, name)
            if want is not None and not _same(want, getattr(inj, name)):
                raise CommandRejected(f"{name}: {want!r}, but cycle {cyc.index} was recorded with {getattr(inj, name)!r}")
        with self._rlock:
            self._pending = i
        return inj

    def on_reset(self, cmd: ResetRequest) -> Callable[[], ResetDone]:
        """Start the recorded cycle ``sim.inject`` chose (or the next, or the one with ``seed``)."""
        with self._rlock:
            i = self._pending if self._pending is not None else self._find(cmd.seed)
            if cmd.seed is not None and self.rec.cycles[i].seed != cmd.seed:
                i = self._find(cmd.seed)
            self._pending = None
        cyc = self.rec.cycles[i]
        if not cyc.batches:
            raise CommandRejected(f"cycle {cyc.index}: nothing recorded to play")
        try:
            inj = Injection.from_dict(cyc.injection or {})
        except MessageError as exc:
            raise CommandRejected(f"cycle {cyc.index}: recorded injection: {exc}") from None

        def apply() -> ResetDone:
            with self._rlock:
                self._current, self._cycle = i, cyc
                self._map = {}
                self._received = dict.fromkeys(self.rec.arms, 0)
            self._epoch, self._pos, self._offset, self._t = cyc.batches, 0, 0.0, 0.0
            self._gate_since, self._gate_open, self._held, self._anchor = None, False, False, None
            if self.cycle_started is not None:
                self.cycle_started(cyc.index)
            return ResetDone(id=cmd.id, t=0.0, cycle=cyc.sim_cycle, injection=inj, step=self._steps)

        return apply

    # ------------------------------------------------------------------ the loop
    def _commands_sent(self, t: float) -> bool:
        """Whether the live controller sent every command recorded before driver time ``t``."""
        cyc = self._cycle
        if cyc is None or self._gate_open:
            return True
        with self._rlock:
            for arm, cmds in cyc.commands.items():
                due = bisect.bisect_left([c.t for c in cmds], t - 1e-9)
                if self._received.get(arm, 0) < due:
                    return False
        return True

    def ready(self) -> bool:
        """Play the next batch once the controller sent the commands before it, at wall pace
        while no controller acknowledges."""
        if self._held:
            return False
        if self._pos >= len(self._epoch):
            if self._cycle is not None or self._free_epoch + 1 >= len(self.rec.epochs):
                return False  # played out: wait for a reset
            self._free_epoch += 1
            self._offset = self._t + self.batch_s - self.rec.epochs[self._free_epoch][0].t
            self._epoch, self._pos = self.rec.epochs[self._free_epoch], 0
        nxt = self._epoch[self._pos]
        if not self._commands_sent(nxt.t):
            now = time.monotonic()
            if self._gate_since is None:
                self._gate_since = now
            if now - self._gate_since < self.gate_timeout_s:
                return False
            cyc = self._cycle
            what = f"cycle {cyc.index if cyc else '?'}: no command from the controller for t < {nxt.t:.3f} s " \
                   f"after {self.gate_timeout_s:g} s: it diverged from the recording"
            log.warning(what)
            self.diverged.append(what)
            self._gate_open = True
        self._gate_since = None
        if self.gate.active:
            self._anchor = None
            return True
        now, t = time.monotonic(), nxt.t + self._offset
        if self._anchor is None or t < self._anchor[1]:
            self._anchor = (now - self.batch_s, t - self.batch_s)
        return now >= self._anchor[0] + (t - self._anchor[1])

    def step(self) -> None:
        """Publish the next recorded batch: F/T, arm states, truth, then the clock."""
        b = self._epoch[self._pos]
        self._pos += 1
        off = self._offset
        for sensor, (t, w) in b.ft.items():
            self.publish_wrench(sensor, t + off if off else t, w)
        for arm, row in b.states:
            st = self._state(arm, row, off)
            self._last[arm] = st
            self.publish_arm_state(arm, st)
        if self.truth_pub is not None:
            for row in b.truths:
                self.publish_truth(GroundTruth.from_dict({**row, "t": row["t"] + off, "peg_pose": None, "hole_pose": None}))
        self._t = b.t + off
        self._steps += sum(len(t) for t, _ in b.ft.values()) // max(1, len(b.ft))
        if self.clock_pub is not None:
            self.publish_clock(self._t, self._steps, 1.0 / self.rec.ft_rate_hz)

    def _state(self, arm: str, row: dict[str, Any], off: float) -> ArmState:
        with self._rlock:
            cmd_id = self._map.get(int(row["cmd_id"]), 0)
        return self.arm_state(
            arm, t=row["t"] + off, cmd_id=cmd_id, status=row["status"], gripper=row["gripper"],
            pose=_pose(row["pose"]), twist=(0.0,) * 6, target=_pose(row["target"]),
            gripper_width=float(row["gripper_width"]), q=(), dq=(), tau=())


def _pose(p: dict[str, Any]) -> tuple[float, ...]:
    pos, q = p["position"], p["orientation"]
    return (pos["x"], pos["y"], pos["z"], q["x"], q["y"], q["z"], q["w"])


def _fields(st: ArmState) -> dict[str, Any]:
    d = {k: getattr(st, k) for k in ("t", "cmd_id", "status", "gripper", "pose", "twist", "target",
                                     "gripper_width", "q", "dq", "tau")}
    return d


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return abs(float(a) - float(b)) <= 1e-12
    return a == b
