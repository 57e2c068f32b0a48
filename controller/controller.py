"""The cell controller: binds a cell's nets, skills, classifiers and safety to the bus.

Threading: every input (sensor batches, arm states, the sim clock, operator commands) arrives
on a Zenoh thread and is handled under one lock, so a firing, a skill update and a command are
never interleaved; a swap therefore lands between two firings. The thread that called
:meth:`Controller.run` only sequences the cycles (reset, wait, summarise).

Time: the engine's clock follows the driver's clock (``sim.clock`` in a simulation, the F/T
sample times otherwise), so timeouts in nets are in driver time and a fast simulation runs
them fast. Safety checks every F/T batch as it arrives, before anything else.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

import petri
from bus import keys as bus_keys
from bus.errors import BusError, CommandRejected
from bus.liveliness import LivelinessWatcher, declare_token
from bus.lockstep import HeartbeatSender
from bus.messages import (
    ActiveSkills,
    ArmState,
    ControllerCommand,
    ControllerState,
    Event,
    FtTare,
    GroundTruth,
    InjectRequest,
    Marking,
    ResetDone,
    ResetRequest,
    SimClock,
    SkillInfo,
    WrenchBatch,
)
from bus.pubsub import StatePublisher, subscribe_ordered
from bus.rpc import CommandClient, CommandServer
from classifiers import GuardModel
from controller.cellfile import Cell
from controller.environment import build_environment
from controller.guards import GuardBank, scan, tagged
from controller.lifecycle import Lifecycle, LifecycleError, State
from controller.runlog import RunLog, sha256_of
from controller.safety import Limits, Safety
from controller.sensorview import SensorView
from controller.skillhost import Context, SkillHost, SkillInstance
from skills import ArmLink, Readings

log = logging.getLogger(__name__)

#: a stream sample this far (s) past the newest one seen is from an earlier clock epoch
EPOCH_GAP_S = 0.25
#: ... unless this many come in a row: then the driver clock really jumped
RESYNC = 1000
#: how often (driver time, s) the net and the skills advance when no sim clock drives them
TICK_S = 0.005



@dataclass
class CycleResult:
    """How one cycle ended."""

    cycle: int
    outcome: str  # the net's outcome, or "timeout", "fault", "aborted", "estop"
    success: bool
    steps: int
    sim_s: float
    wall_s: float
    reason: str = ""
    injection: dict[str, Any] = field(default_factory=dict)
    truth: dict[str, Any] = field(default_factory=dict)
    #: every skill that finished, in order: ``{place, name, kind, event, data}``
    skills: list[dict[str, Any]] = field(default_factory=list)


class _Observer(petri.Observer):
    def __init__(self, ctl: Controller) -> None:
        self.ctl = ctl

    def on_fire(self, firing: petri.Firing) -> None:
        self.ctl._on_fire(firing)

    def on_outcome(self, path: str, outcome: str) -> None:
        self.ctl._emit("log", "outcome", {"path": path, "outcome": outcome})

    def on_fault(self, fault: petri.Fault) -> None:
        self.ctl._emit("error", fault.element, {"kind": fault.kind, "path": fault.path,
                                               "message": fault.message})

    def on_event(self, event: petri.Event, receptive: int) -> None:
        if event.type == "fault":
            self.ctl._fault_receptive = receptive


class Controller:
    """Runs one cell. Use as a context manager; :meth:`run` executes the cycles."""

    def __init__(
        self,
        cell: Cell,
        session: zenoh.Session,
        models: Mapping[str, GuardModel],
        *,
        runs_root: Path | None = None,
        progress: Callable[[CycleResult, list[CycleResult]], None] | None = None,
        net: Path | None = None,
    ) -> None:
        spec = cell.spec
        self.cell = cell
        self.spec = spec
        self.session = session
        self.keys = bus_keys.CellKeys(spec.cell)
        self._lock = threading.RLock()
        self._closing = False
        self._finished_skills: list[dict[str, Any]] = []
        self._progress = progress
        self.sensors = spec.sensor_names()
        self.readings = Readings(self.sensors)
        self.log = RunLog.create(runs_root or Path(spec.run.runs_dir), spec.cell)
        self.log.keep_file(cell.path, "cell.yaml")
        # which models decided this run: enough to explain it later
        self.log.keep_json("models.json", {
            name: {"plugin": c.plugin, "model": c.model,
                   "sha256": sha256_of(cell.resolve(c.model)) if c.model and cell.resolve(c.model).exists() else None}
            for name, c in spec.classifiers.items()
        })
        self.lifecycle = Lifecycle(on_change=self._lifecycle_changed)
        self._seq: dict[str, int] = {}
        self.cycle = 0
        self.t = 0.0  # driver time of the newest tick

        # nets: classify calls tagged per transition, compiled once against our environment
        self.net = petri.load(net if net is not None else cell.resolve(spec.nets.main))
        self.guards = GuardBank(
            models, self.readings,
            inputs={n: c.inputs for n, c in spec.classifiers.items()},
            windows={n: c.window_s for n, c in spec.classifiers.items()},
            bindings=spec.bindings,
            on_decision=self._on_decision, on_error=self._on_classifier_error,
        )
        problems = self.guards.check(scan(self.net), self.sensors)
        if problems:
            raise ValueError(f"{cell.path}: {problems[0]}")

        # the bus
        self.links: dict[str, ArmLink] = {}
        self._clients: list[CommandClient] = []
        for arm in spec.arm_names():
            client = CommandClient(session, self.keys.arm_cmd(arm))
            self._clients.append(client)
            self.links[arm] = ArmLink(arm, client, spec.wrist_sensor(arm), on_command=self._on_command_sent)
        self.ctx = Context(self.links, self.readings)
        default_arm = spec.arm_names()[0]
        self.host = SkillHost(
            {n: SkillInstance(n, s.type, s.arm or default_arm, s.params) for n, s in spec.skills.items()},
            self.ctx, on_skill=self._on_skill,
        )
        self.env = self._environment()
        self.cnet = petri.compile_net(tagged(self.net), self.env)
        self.engine: petri.Engine | None = None
        self._fault_receptive = 0
        self.safety = Safety({s: _limits(spec, s) for s in self.sensors}, self._on_trip)
        self.simulated = spec.hardware.simulated
        self._pub_state = StatePublisher(session, self.keys.ctl_state, ControllerState)
        self._pub_marking = StatePublisher(session, self.keys.ctl_marking, Marking)
        self._pub_skills = StatePublisher(session, self.keys.ctl_skills, ActiveSkills)
        self._pub_events = StatePublisher(session, self.keys.ctl_events, Event, history=256)
        self.heartbeat = HeartbeatSender(session, self.keys)
        # One ordered subscription for the streams: the sim publishes a batch's samples before
        # the clock tick that covers them, and separate subscribers would race on threads.
        routes: dict[str, Any] = {self.keys.ft(s): (WrenchBatch, self._wrench_handler(s)) for s in self.sensors}
        routes.update({self.keys.arm_state(a): (ArmState, self._arm_handler(a)) for a in self.links})
        self.truth: GroundTruth | None = None
        self._t_seen: float | None = None  # newest driver time of the current epoch (None: none yet)
        self._rejected = 0
        self._epoch_live = threading.Event()  # a clock tick of the current epoch arrived
        if self.simulated:
            routes[self.keys.sim_clock] = (SimClock, self._on_sim_clock)
            routes[self.keys.sim_truth] = (GroundTruth, self._on_truth)
        self._subs = [subscribe_ordered(session, self.keys.prefix + "/**", routes)]
        if self.simulated:
            self._reset_client = CommandClient(session, self.keys.sim_reset, timeout=30.0)
            self._inject_client = CommandClient(session, self.keys.sim_inject, timeout=5.0)
        self._tare_clients = {s: CommandClient(session, self.keys.ft_cmd(s), timeout=5.0) for s in self.sensors}
        self._driver_key = self.keys.alive_driver(spec.hardware.driver)
        self._driver = LivelinessWatcher(session, self._driver_key, self._on_liveliness)
        self._commands = CommandServer(session, self.keys.ctl_cmd, (ControllerCommand,), self._on_command,
                                       clock=lambda: self.t)
        self._token = declare_token(session, self.keys.alive_controller)
        self._cycle_over = threading.Event()
        self._cycle_end: tuple[str, str] | None = None
        self._stop_run = False
        self._publish_state()
        self.heartbeat.start()
        self.safety.start()

    # -- setup ----------------------------------------------------------------------------------

    def _environment(self) -> petri.Environment:
        return build_environment(
            self.spec, classify=self.guards.classify, sensor=self._sensor_reader,
            cycle=lambda: self.cycle, start=self.host.start, cancel=self.host.cancel,
        )

    def _sensor_reader(self, sensor: str) -> Callable[[], SensorView]:
        return lambda: SensorView(self.readings.mean(sensor, 0.02))

    def wait_for_driver(self, timeout: float) -> bool:
        """Whether the cell's driver is on the bus (its liveliness token), waiting up to
        ``timeout`` s."""
        return self._driver.wait(self._driver_key, alive=True, timeout=timeout)

    def close(self) -> None:
        """Stop every arm, undeclare everything, close the run log (not the session).

        Inputs go first, then (under the lock, so no callback is half-way through publishing)
        the outputs: a Zenoh object must not be used by two threads while it is undeclared.
        """
        with self._lock:
            self._closing = True
            self.host.cancel_all()
        self.safety.close()
        self.heartbeat.close()
        for sub in self._subs:
            sub.close()
        self._commands.close()
        self._driver.close()
        with self._lock:
            self._token.undeclare()
            for pub in (self._pub_state, self._pub_marking, self._pub_skills, self._pub_events):
                pub.close()
            for c in [*self._clients, *self._tare_clients.values()]:
                c.close()
            if self.simulated:
                self._reset_client.close()
                self._inject_client.close()
            self.log.close()

    def __enter__(self) -> Controller:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # -- cycles ---------------------------------------------------------------------------------

    def run(self, cycles: int | None = None, seed: int | None = None) -> list[CycleResult]:
        """Run ``cycles`` assembly cycles (default: the cell file's); return their results."""
        cycles = cycles or self.spec.run.cycles
        seed = self.spec.run.seed if seed is None else seed
        results: list[CycleResult] = []
        self.lifecycle.apply("start", f"{cycles} cycles, seed {seed}")
        try:
            for i in range(cycles):
                if self._stop_run:
                    break
                result = self.run_cycle(i, seed * 100_003 + i)
                results.append(result)
                if self._progress is not None:
                    self._progress(result, results)
                if result.outcome == "estop":
                    break
        finally:
            with self._lock:
                self.host.cancel_all()
                if self.lifecycle.state is not State.FAULTED or not self._stop_run:
                    if self.lifecycle.allows("stop"):
                        self.lifecycle.apply("stop", "run over")
                    if self.lifecycle.allows("finished"):
                        self.lifecycle.apply("finished", "run over")
        return results

    def run_cycle(self, index: int, seed: int, offset: tuple[float, float] | None = None) -> CycleResult:
        """One cycle: reset the sim with a fresh error (``offset``, or drawn from the cell's
        ``run.errors``), run the net to an outcome."""
        wall0 = time.monotonic()
        injection: dict[str, Any] = {}
        if self.simulated:
            injection = self._reset_sim(index, seed, offset)
        self._tare()
        if not self.simulated:
            # a real driver's clock is its own: start the cycle at its newest sample
            deadline = time.monotonic() + 2.0
            while not self._t_seen and time.monotonic() < deadline:
                time.sleep(0.005)
        with self._lock:
            self.cycle = index
            self.readings.clear()
            self.truth = None
            self._finished_skills = []
            self._cycle_over.clear()
            self._cycle_end = None
            if self.lifecycle.state is State.FAULTED or self.lifecycle.state is State.RUNNING:
                self.lifecycle.apply("restart", f"cycle {index}")
            clock = petri.VirtualClock(self.t)
            self.engine = petri.Engine(self.cnet, self.env, clock, observers=[_Observer(self)])
            self._cycle_t0 = self.t
            self.lifecycle.apply("started", f"cycle {index}")
            self.log.write("cycle", t=self.t, cycle=index, seed=seed, injection=injection)
            self.safety.rearm()
            self.safety.watch(True)
            self.engine.run_until_idle()
            self._publish_marking()
            self._check_end()
        # the cycle runs on Zenoh threads; wait for its end (or for the driver to vanish)
        wall_limit = self.spec.run.cycle_timeout_s * 20 + 30
        if not self._cycle_over.wait(timeout=wall_limit):
            with self._lock:
                self._end_cycle("timeout", f"no end after {wall_limit:.0f} s of wall time")
        with self._lock:
            self.safety.watch(False)
            self.host.cancel_all()
            outcome, reason = self._cycle_end or ("timeout", "")
            steps = self.engine.firings if self.engine else 0
            truth = _truth_dict(self.truth)
            success = bool(truth.get("inserted")) if self.simulated and truth else outcome == "success"
            result = CycleResult(index, outcome, success, steps, self.t - self._cycle_t0,
                                 time.monotonic() - wall0, reason, injection, truth,
                                 list(self._finished_skills))
            self.log.write("cycle.end", t=self.t, cycle=index, outcome=outcome, success=success,
                           steps=steps, reason=reason, truth=truth)
            self.log.sync()
        return result

    def _reset_sim(self, index: int, seed: int, offset: tuple[float, float] | None) -> dict[str, Any]:
        err = self.spec.run.errors
        rng = np.random.default_rng(seed)
        drawn = offset is None
        if offset is not None:
            pass
        elif err.pattern == "none":
            offset = (0.0, 0.0)
        elif err.pattern == "fixed":
            offset = tuple(err.offset_m)  # type: ignore[assignment]
        else:
            cls = index % err.directions
            angle = 2 * np.pi * cls / err.directions
            r = err.radius_m + (rng.uniform(-err.jitter_m, err.jitter_m) if err.jitter_m else 0.0)
            offset = (float(r * np.cos(angle)), float(r * np.sin(angle)))
        for attempt in range(3):
            with self._lock:
                # Acknowledge from 0 before asking for the reset: a heartbeat still carrying the
                # old epoch's time would let the reset sim run (and apply commands) that far ahead.
                self.engine = None
                self.t = 0.0
                self._t_seen = 0.0
                self._epoch_live.clear()
                self.heartbeat.restart(0.0)
                self.heartbeat.beat()
            try:
                self._inject_client.call(InjectRequest(id=0, seed=int(seed), hole_offset_m=offset))
                done: ResetDone = self._reset_client.call(ResetRequest(id=0, seed=int(seed)))
            except BusError as exc:
                raise RuntimeError(f"sim reset failed: {exc}") from None
            with self._lock:
                self.t = max(self.t, float(done.t))
                self._t_seen = max(self._t_seen or 0.0, self.t)
                self.heartbeat.processed(self.t)
                self.heartbeat.beat()
            # The new epoch must be ticking before the cycle starts; a sim that stays silent
            # (a lock-step handshake lost in the reset) gets the reset again.
            if self._epoch_live.wait(timeout=1.0):
                break
            log.warning("no sim clock after reset (attempt %d): resetting again", attempt + 1)
            self._emit("log", "reset.retry", {"attempt": attempt + 1})
        inj = _truth_dict(done.injection)
        if err.pattern == "ring" and drawn:
            inj["error_class"] = index % err.directions
        return inj

    def _tare(self) -> None:
        for s, client in self._tare_clients.items():
            try:
                client.call(FtTare(id=0, duration_s=0.02))
            except BusError as exc:
                log.warning("tare of %s failed: %s", s, exc)

    # -- inputs (Zenoh threads) ----------------------------------------------------------------

    def _fresh(self, t: float, advance: bool = False) -> bool:
        """Whether driver time ``t`` belongs to the current epoch of the driver clock.

        The streams arrive in order, a batch period apart, so a time far past the newest one
        seen is a sample from before a reset that Zenoh delivered after the reset's reply
        (acknowledging it would let the sim run that far ahead, or deadlock its lock-step).
        A driver clock that really jumped is followed after :data:`RESYNC` such samples.
        """
        if self._t_seen is None:  # the first sample this controller sees starts its epoch
            self._t_seen = t
        if t <= self._t_seen + EPOCH_GAP_S:
            if advance and t > self._t_seen:
                self._t_seen = t
            self._rejected = 0
            return True
        self._rejected += 1
        if self._rejected > RESYNC:
            self._t_seen, self._rejected = t, 0
            return True
        return False

    def _wrench_handler(self, sensor: str) -> Callable[[str, WrenchBatch], None]:
        def on_batch(_key: str, msg: WrenchBatch) -> None:
            w = msg.wrench
            # safety first, before the lock: a stop must not wait for a firing in progress
            # without a sim clock the F/T samples are the clock
            if not self._fresh(float(msg.t[-1]), advance=not self.simulated):
                return
            ok = self.safety.check(sensor, w)
            with self._lock:
                self.readings.add(sensor, msg.t, w)
                # without a sim clock, the first sensor's samples drive the net and the skills,
                # at most every TICK_S (safety above sees every sample)
                if ok and not self.simulated and sensor == self.sensors[0] and msg.t[-1] >= self.t + TICK_S:
                    self._tick(float(msg.t[-1]))
        return on_batch

    def _arm_handler(self, arm: str) -> Callable[[str, ArmState], None]:
        link = self.links[arm]

        def on_state(_key: str, msg: ArmState) -> None:
            link.on_state(msg)
        return on_state

    def _on_sim_clock(self, _key: str, msg: SimClock) -> None:
        if self._closing:
            return
        t = float(msg.t)
        # checked, processed and acknowledged under the lock, so that a reset (which restarts
        # the acknowledgement under the same lock) never sees an old epoch's time acknowledged
        with self._lock:
            if not self._fresh(t, advance=True):
                return
            self._epoch_live.set()
            self._tick(t)
            self.heartbeat.processed(t)

    def _on_truth(self, _key: str, msg: GroundTruth) -> None:
        if self._fresh(float(msg.t)):
            self.truth = msg

    def _tick(self, t: float) -> None:
        """Everything up to driver time ``t`` has arrived: update skills, run the net."""
        if t < self.t - 1e-9:
            return  # an old sample (e.g. from before a reset)
        self.t = t
        self.ctx.now = t
        engine = self.engine
        if engine is None or self._cycle_over.is_set():
            return
        self.guards.new_snapshot()
        if self.lifecycle.state is State.RUNNING:
            self.host.update()
            before = engine.firings
            engine.run(until=t)
            if engine.firings != before:
                self._publish_marking()
                self._publish_skills()
        self._check_end()

    def _check_end(self) -> None:
        engine = self.engine
        if engine is None or self._cycle_over.is_set():
            return
        if engine.outcome is not None:
            self._end_cycle(engine.outcome, "")
        elif self.t - self._cycle_t0 > self.spec.run.cycle_timeout_s:
            self._end_cycle("timeout", f"no outcome after {self.spec.run.cycle_timeout_s:g} s")

    def _end_cycle(self, outcome: str, reason: str) -> None:
        if self._cycle_over.is_set():
            return
        self._cycle_end = (outcome, reason)
        self.host.cancel_all()
        self._publish_skills()
        self._cycle_over.set()

    # -- safety ---------------------------------------------------------------------------------

    def _on_trip(self, reason: str, detail: dict[str, Any]) -> None:
        for link in self.links.values():  # stop first: no lock, no logging before this
            link.stop()
        # The rest (logging with fsync, the net's fault handling) runs on its own thread: the
        # Zenoh callback that tripped must return at once so the stop leaves without delay.
        threading.Thread(target=self._handle_trip, args=(reason, detail), name="fault", daemon=True).start()

    def _handle_trip(self, reason: str, detail: dict[str, Any]) -> None:
        with self._lock:
            self._emit("error", "safety", {"reason": reason, **detail})
            if self.lifecycle.state in (State.RUNNING, State.PAUSED, State.STARTING):
                self.lifecycle.apply("fault", reason)
            engine = self.engine
            if engine is None or self._cycle_over.is_set():
                return
            self.host.pause()  # every skill stops where it is; the net decides what follows
            self._fault_receptive = 0
            engine.post("fault", {"reason": reason, **detail})
            engine.run_until_idle()
            if self._fault_receptive:
                self.host.resume()
                self.lifecycle.apply("recover", f"net handled: {reason}")
                self.safety.rearm()
            else:
                self._end_cycle("fault", reason)

    def _on_liveliness(self, key: str, alive: bool) -> None:
        self._emit("log", "liveliness", {"key": key, "alive": alive})
        if not alive and key == self._driver_key and self.lifecycle.state not in (State.IDLE, State.DONE):
            self.safety.driver_lost(self.spec.hardware.driver)

    # -- commands -------------------------------------------------------------------------------

    def _on_command(self, cmd: ControllerCommand) -> dict[str, Any] | None:
        with self._lock:
            self._emit("command", cmd.command, {"id": cmd.id, "transition": cmd.transition,
                                                "classifier": cmd.classifier, "reason": cmd.reason})
            handler = getattr(self, f"_cmd_{cmd.command}")
            try:
                detail = handler(cmd)
            except (LifecycleError, ValueError) as exc:
                self._emit("error", cmd.command, {"refused": str(exc)})
                raise CommandRejected(f"{cmd.command}: {exc}") from None
            return detail

    def _cmd_pause(self, cmd: ControllerCommand) -> dict[str, Any]:
        if not self.lifecycle.allows("pause"):
            raise ValueError(f"not running (lifecycle {self.lifecycle.state})")
        self.host.pause()
        self.lifecycle.apply("pause", cmd.reason or "operator")
        self._publish_skills()
        return {"lifecycle": str(self.lifecycle.state)}

    def _cmd_resume(self, cmd: ControllerCommand) -> dict[str, Any]:
        if not self.lifecycle.allows("resume"):
            raise ValueError(f"not paused (lifecycle {self.lifecycle.state})")
        self.lifecycle.apply("resume", cmd.reason or "operator")
        self.host.resume()
        if self.engine is not None:
            self.engine.post("operator.resume")
        return {"lifecycle": str(self.lifecycle.state)}

    def _cmd_step(self, cmd: ControllerCommand) -> dict[str, Any]:
        if self.lifecycle.state is not State.PAUSED or self.engine is None:
            raise ValueError(f"step needs a paused cell (lifecycle {self.lifecycle.state})")
        fired = self.engine.step()
        self._publish_marking()
        self._publish_skills()
        if fired is None:
            return {"fired": None, "enabled": self.engine.enabled()}
        return {"fired": fired.transition, "path": fired.path}

    def _cmd_swap(self, cmd: ControllerCommand) -> dict[str, Any]:
        assert cmd.transition is not None and cmd.classifier is not None
        before = self.guards.bindings.get(cmd.transition)
        self.guards.swap(cmd.transition, cmd.classifier, self.sensors)
        self._emit("swap", cmd.transition, {"classifier": cmd.classifier, "was": before})
        return {"transition": cmd.transition, "classifier": cmd.classifier}

    def _cmd_abort(self, cmd: ControllerCommand) -> dict[str, Any]:
        if self.engine is None or self._cycle_over.is_set():
            raise ValueError("no cycle is running")
        self._stop_run = True
        self.host.cancel_all()
        for link in self.links.values():
            link.stop()
        self._end_cycle("aborted", cmd.reason or "operator abort")
        return {"aborted": True}

    def _cmd_estop(self, cmd: ControllerCommand) -> dict[str, Any]:
        for link in self.links.values():
            link.stop()
        self._stop_run = True
        self.host.cancel_all()
        self.lifecycle.apply("fault", f"estop: {cmd.reason or 'operator'}")
        self._end_cycle("estop", cmd.reason or "operator e-stop")
        return {"estop": True}

    # -- outputs -------------------------------------------------------------------------------

    def published_seqs(self) -> dict[str, int]:
        """The ``seq`` of the last message published on each ``ctl`` key (``state``,
        ``marking``, ``skills``, ``events``): a recorder stops once it has them all."""
        with self._lock:
            return dict(self._seq)

    def _next_seq(self, key: str) -> int:
        self._seq[key] = self._seq.get(key, 0) + 1
        return self._seq[key]

    def _emit(self, kind: str, name: str, data: dict[str, Any]) -> None:
        """Log an event and publish it on ``ctl/events``."""
        if self._closing:
            return
        self.log.write(kind, t=self.t, name=name, cycle=self.cycle, **data)
        try:
            self._pub_events.put(Event(t=self.t, seq=self._next_seq("events"), kind=kind, name=name[:256],
                                       data=_json_safe(data)))
        except (BusError, ValueError) as exc:
            log.warning("event not published: %s", exc)

    def _lifecycle_changed(self, old: State, new: State, reason: str) -> None:
        self.log.write("lifecycle", t=self.t, old=str(old), new=str(new), reason=reason, cycle=self.cycle)
        self.log.sync()
        self._publish_state()
        with contextlib.suppress(BusError, ValueError):
            self._pub_events.put(Event(t=self.t, seq=self._next_seq("events"), kind="lifecycle",
                                       name=str(new), data={"old": str(old), "reason": reason}))

    def _publish_state(self) -> None:
        self._pub_state.put(ControllerState(
            t=self.t, seq=self._next_seq("state"), lifecycle=str(self.lifecycle.state),
            net=self.net.id, cycle=self.cycle, reason=self.lifecycle.reason or None))

    def marking_snapshot(self) -> dict[str, list[Any]]:
        """Every place holding tokens, with the tokens' data; subnet places as ``sub.place``."""
        engine = self.engine
        if engine is None:
            return {}
        out: dict[str, list[Any]] = {}
        root = engine.instances()[0] if engine.instances() else None
        for path in engine.instances():
            prefix = "" if path == root else path.split("/", 1)[1].replace("/", ".") + "."
            for place in engine.marking(path):
                out[prefix + place] = [_json_safe(t) for t in engine.tokens(place, path)]
        return out

    def _publish_marking(self) -> None:
        places = self.marking_snapshot()
        self._pub_marking.put(Marking(t=self.t, seq=self._next_seq("marking"),
                                      places={k: tuple(v) for k, v in places.items()}))

    def _publish_skills(self) -> None:
        infos = tuple(
            SkillInfo(place=d["place"], skill=d["skill"], started_t=float(d["started_t"]), arm=d["arm"],
                      params=_json_safe(d["params"]))
            for d in self.host.describe()
        )
        self._pub_skills.put(ActiveSkills(t=self.t, seq=self._next_seq("skills"), skills=infos))

    def _on_fire(self, firing: petri.Firing) -> None:
        self._emit("firing", firing.transition, {"path": firing.path, "event": firing.event,
                                                 "consumed": firing.consumed, "produced": firing.produced})

    def _on_decision(self, transition: str, classifier: str, label: Any, confidence: float) -> None:
        self._emit("decision", transition, {"classifier": classifier, "label": label,
                                            "confidence": round(float(confidence), 4)})

    def _on_classifier_error(self, transition: str, classifier: str, message: str) -> None:
        self._emit("error", "classifier.error", {"transition": transition, "classifier": classifier,
                                                 "message": message})

    def _on_skill(self, what: str, place: str, skill: Any, data: dict[str, Any]) -> None:
        small = {k: v for k, v in data.items() if k not in ("wrench",)}
        self._emit("skill", skill.name, {"what": what, "place": place, "kind": skill.kind, **small})
        if what in ("done", "failed"):
            self._finished_skills.append({"place": place, "name": skill.name, "kind": skill.kind,
                                          "event": what, "data": _json_safe(data)})
        if what == "started":
            self._publish_skills()

    def _on_command_sent(self, arm: str, cmd: Any) -> None:
        # hardware commands are frequent (streamed targets): the log keeps them, the bus too
        self.log.write("command", t=self.t, name=self.keys.arm_cmd(arm), msg=cmd.TYPE, id=cmd.id)


def _limits(spec: Any, sensor: str) -> Limits:
    """A sensor's safety limits: its own from ``safety.sensors``, else the cell's."""
    own = spec.safety.sensors.get(sensor)
    pick = (lambda key, default: getattr(own, key) or default) if own else (lambda _key, default: default)
    return Limits(force_n=pick("force_n", spec.safety.force_limit_n),
                  torque_nm=pick("torque_nm", spec.safety.torque_limit_nm),
                  stale_s=pick("stale_s", spec.safety.stale_sensor_s))


def _truth_dict(msg: Any) -> dict[str, Any]:
    if msg is None:
        return {}
    from dataclasses import asdict, is_dataclass

    return _json_safe(asdict(msg)) if is_dataclass(msg) else {}


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return str(value)
