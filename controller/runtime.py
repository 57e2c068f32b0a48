"""The cell runtime: a cell's nets, skills, classifier guards and safety, with no Zenoh in it.

Inputs are method calls: :meth:`CellRuntime.on_wrench` (an F/T batch), :meth:`on_arm_state`,
:meth:`on_clock` (driver time advanced: the sim clock, or the F/T samples themselves),
:meth:`on_command` (an operator command) and :meth:`on_driver_lost`. Outputs leave through
the :class:`~controller.ports.Outputs` it is given: arm commands, and the controller's state,
marking, active skills and events. The bus adapter (:mod:`controller.busadapter`) connects
both sides to Zenoh; :class:`~controller.ports.LocalPorts` runs a cell in-process, driven by
recorded or computed readings on a virtual clock.

Threading: every input is handled under :attr:`CellRuntime.lock` (an ``RLock``), so a
firing, a skill update and a command never interleave and a swap lands between two firings.
Safety checks each F/T batch before taking the lock, so a stop never waits for a firing. A
cycle is begun and finished by the caller's thread (:meth:`begin_cycle`,
:meth:`wait_cycle`, :meth:`finish_cycle`); in between it runs on the input threads.

Time: the engine's clock is driver time (the sim clock, or the F/T sample times of a real
driver), so the nets' timeouts are in driver time and a fast simulation runs them fast.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

import petri
from bus.errors import CommandRejected
from bus.keys import CellKeys
from bus.messages import (
    ActiveSkills,
    ArmState,
    ControllerCommand,
    ControllerState,
    Event,
    Marking,
    SkillInfo,
    TeachCommand,
)
from classifiers import GuardModel, SequenceModel
from controller.cellfile import Cell, CellSpec
from controller.environment import build_environment
from controller.forcelimits import over_limit
from controller.guards import GuardBank, scan
from controller.lifecycle import Lifecycle, LifecycleError, State
from controller.ports import Outputs
from controller.runlog import RunLog
from controller.safety import Limits, Safety
from controller.sensorview import SensorView
from controller.skillhost import Context, SkillHost, SkillInstance
from controller.streams import StreamBank, scan_states
from skills import ArmLink, Readings
from skills.camera import CameraLink

log = logging.getLogger(__name__)

#: how often (driver time, s) the net and the skills advance when the F/T samples are the clock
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
    """The engine's reports, turned into the runtime's events."""

    def __init__(self, rt: CellRuntime) -> None:
        self.rt = rt

    def on_fire(self, firing: petri.Firing) -> None:
        self.rt.emit("firing", firing.transition, {"path": firing.path, "event": firing.event,
                                                   "consumed": firing.consumed, "produced": firing.produced})

    def on_outcome(self, path: str, outcome: str) -> None:
        self.rt.emit("log", "outcome", {"path": path, "outcome": outcome})

    def on_fault(self, fault: petri.Fault) -> None:
        self.rt.emit("error", fault.element, {"kind": fault.kind, "path": fault.path,
                                              "message": fault.message})


class CellRuntime:
    """Runs one cell's cycles on its inputs; see the module doc.

    ``sample_clock``: the first sensor's F/T samples drive the net and the skills (a real
    driver, every :data:`TICK_S`); otherwise :meth:`on_clock` does (a simulator's clock).
    """

    def __init__(
        self,
        cell: Cell,
        models: Mapping[str, GuardModel],
        outputs: Outputs,
        runlog: RunLog,
        *,
        net: Path | None = None,
        sample_clock: bool | None = None,
    ) -> None:
        spec = cell.spec
        self.cell = cell
        self.spec: CellSpec = spec
        self.outputs = outputs
        self.log = runlog
        self.lock = threading.RLock()
        self.sample_clock = (not spec.hardware.simulated) if sample_clock is None else sample_clock
        self.sensors = spec.sensor_names()
        self._keys = CellKeys(spec.cell)  # names only: the run log names commands by their key
        self.readings = Readings(self.sensors)
        self.lifecycle = Lifecycle(on_change=self._lifecycle_changed)
        self.cycle = 0
        self.t = 0.0  #: driver time of the newest tick
        self.engine: petri.Engine | None = None
        self.stop_requested = False  #: an abort or e-stop asked the run to end
        self._closing = False
        self._seq: dict[str, int] = {}
        self._finished_skills: list[dict[str, Any]] = []
        self._cycle_over = threading.Event()
        self._cycle_end: tuple[str, str, float] | None = None  #: outcome, reason, driver time
        self._cycle_t0 = 0.0
        self._teaching_s = 0.0  #: driver time the current cycle spent teaching (not held against its timeout)
        self._teaching_since: float | None = None
        self._inputs: dict[str, dict[str, int]] = {}
        self._last_seq: dict[str, int] = {}
        self._arm_seq: dict[str, int] = {}  #: the seq of the newest state received per arm

        # a net given in place of the cell's (a campaign's own) may use its own directory too
        roots = cell.roots if net is None else (*cell.roots, Path(net).resolve().parent)
        self.net = petri.load(net if net is not None else cell.resolve(spec.nets.main), roots=roots)
        # sequence models stream every F/T sample (state('name') in the nets); the rest are guards
        self.streams = StreamBank({n: m for n, m in models.items() if isinstance(m, SequenceModel)},
                                  inputs={n: c.inputs for n, c in spec.classifiers.items()},
                                  on_change=self._on_stream_change)
        models = {n: m for n, m in models.items() if n not in self.streams.models}
        self.guards = GuardBank(
            models, self.readings,
            inputs={n: c.inputs for n, c in spec.classifiers.items()},
            windows={n: c.window_s for n, c in spec.classifiers.items()},
            bindings=spec.bindings,
            on_decision=self._on_decision, on_error=self._on_classifier_error,
        )
        problems = self.guards.check(scan(self.net), self.sensors)
        problems += self.streams.check(scan_states(self.net), self.sensors)
        if problems:
            raise ValueError(f"{cell.path}: {problems[0]}")
        self.links: dict[str, ArmLink] = {
            arm: ArmLink(arm, outputs.arm(arm), spec.wrist_sensor(arm), on_command=self._on_command_sent)
            for arm in spec.arm_names()
        }
        self.book = _open_book(cell)
        camera = getattr(outputs, "camera", None)  # in-process ports have no camera
        cams = [spec.hardware.camera.name] if spec.hardware.camera is not None and camera is not None else []
        self.ctx = Context(self.links, self.readings, strategies=self.book,
                           cameras={c: CameraLink(c, camera(c)) for c in cams})
        default_arm = spec.arm_names()[0]
        self.host = SkillHost(
            {n: SkillInstance(n, s.type, s.arm or default_arm, s.params) for n, s in spec.skills.items()},
            self.ctx, on_skill=self._on_skill, refuse=self._refuse_skill,
        )
        self.env = build_environment(
            spec, classify=self.guards.classify, context=self.guards.context, state=self.streams.state,
            sensor=self._sensor_reader,
            cycle=lambda: self.cycle, start=self.host.start, cancel=self.host.cancel,
        )
        self.cnet = petri.compile_net(self.net, self.env)
        self.safety = Safety({s: _limits(spec, s) for s in self.sensors}, self._on_trip)
        self.publish_state()
        self.safety.start()

    def _sensor_reader(self, sensor: str) -> Callable[[], SensorView]:
        return lambda: SensorView(self.readings.mean(sensor, 0.02))

    def close(self) -> None:
        """Cancel every skill and stop the safety watchdog (the run log stays open: its owner
        closes it). No input or output is handled afterwards."""
        with self.lock:
            self._closing = True
            self.host.cancel_all()
        self.safety.close()
        if self.book is not None:
            self.book.close()

    # -- the run and its cycles (the caller's thread) ----------------------------------------

    def start_run(self, cycles: int, seed: int) -> None:
        """The lifecycle's ``start``: a run of ``cycles`` cycles begins."""
        with self.lock:
            self.lifecycle.apply("start", f"{cycles} cycles, seed {seed}")

    def finish_run(self) -> None:
        """Cancel every skill; the lifecycle ends ``done`` (a faulted cell stays faulted when
        an operator stopped it)."""
        with self.lock:
            self.host.cancel_all()
            if self.lifecycle.state is not State.FAULTED or not self.stop_requested:
                if self.lifecycle.allows("stop"):
                    self.lifecycle.apply("stop", "run over")
                if self.lifecycle.allows("finished"):
                    self.lifecycle.apply("finished", "run over")

    def new_epoch(self, t: float) -> None:
        """The driver's clock restarts at ``t`` (a sim reset): no cycle runs until the next
        :meth:`begin_cycle`."""
        with self.lock:
            self.engine = None
            self.t = t
            self.ctx.set_truth(None)

    def begin_cycle(self, index: int, seed: int, injection: Mapping[str, Any] | None = None) -> None:
        """Start cycle ``index``: a fresh engine on the net from its initial marking."""
        with self.lock:
            self.cycle = index
            self.readings.clear()
            self.streams.reset()
            self._finished_skills = []
            self._cycle_over.clear()
            self._cycle_end = None
            if self.lifecycle.state in (State.FAULTED, State.RUNNING, State.TEACHING):
                self.lifecycle.apply("restart", f"cycle {index}")
            self._teaching_s, self._teaching_since = 0.0, None
            self.engine = petri.Engine(self.cnet, self.env, petri.VirtualClock(self.t),
                                       observers=[_Observer(self)])
            self._cycle_t0 = self.t
            self.lifecycle.apply("started", f"cycle {index}")
            self.log.write("cycle", t=self.t, cycle=index, seed=seed, injection=dict(injection or {}))
            self.safety.rearm()
            self.safety.watch(True)
            self.engine.run_until_idle()
            self._publish_marking()
            self._check_end()

    def wait_cycle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s of wall time for the cycle to end; False if it did not."""
        return self._cycle_over.wait(timeout=timeout)

    @property
    def cycle_over(self) -> bool:
        """Whether the current cycle has ended."""
        return self._cycle_over.is_set()

    def finish_cycle(
        self,
        wall0: float,
        injection: Mapping[str, Any] | None = None,
        truth: Mapping[str, Any] | None = None,
        judge: Callable[[str, Mapping[str, Any]], bool] | None = None,
    ) -> CycleResult:
        """End the current cycle (a timeout if it has not ended) and return its result.

        ``judge(outcome, truth)`` decides success (a simulator's ground truth); without it a
        cycle succeeds when its net's outcome is ``success``.
        """
        with self.lock:
            if not self._cycle_over.is_set():
                self.end_cycle("timeout", "no end in the cycle's wall-time limit")
            self.safety.watch(False)
            self.host.cancel_all()
            # the driver time the cycle ended at, not this call's: the caller's thread gets here
            # a tick or so later, by the wall clock's timing
            outcome, reason, t_end = self._cycle_end or ("timeout", "", self.t)
            steps = self.engine.firings if self.engine else 0
            truth = dict(truth or {})
            success = judge(outcome, truth) if judge is not None else outcome == "success"
            result = CycleResult(self.cycle, outcome, success, steps, t_end - self._cycle_t0,
                                 time.monotonic() - wall0, reason, dict(injection or {}), truth,
                                 list(self._finished_skills))
            self.log.write("cycle.end", t=t_end, cycle=self.cycle, outcome=outcome, success=success,
                           steps=steps, reason=reason, truth=truth, inputs=self.input_counts())
            self.log.sync()
        return result

    def end_cycle(self, outcome: str, reason: str) -> None:
        """End the current cycle with ``outcome`` (once; later calls change nothing)."""
        with self.lock:
            if self._cycle_over.is_set():
                return
            self._cycle_end = (outcome, reason, self.t)
            self.host.cancel_all()
            self._publish_skills()
            self._cycle_over.set()

    # -- inputs -----------------------------------------------------------------------------

    def on_wrench(self, sensor: str, t: np.ndarray, wrench: np.ndarray, seq: int | None = None) -> None:
        """An F/T batch of ``sensor``: sample times ``t`` (n,), wrenches (n, 6); ``seq``, its
        transport sequence number if it has one (see :meth:`on_batch_seq`)."""
        ok = self.safety.check(sensor, wrench)  # first, before the lock
        with self.lock:
            if self._closing:
                return
            c = self._count_seq(sensor, seq)
            c["batches"] += 1
            c["samples"] += len(wrench)
            self.readings.add(sensor, t, wrench)
            self.streams.on_wrench(sensor, wrench)
            # the first sensor's samples drive the net, at most every TICK_S (safety sees all)
            if ok and self.sample_clock and sensor == self.sensors[0] and t[-1] >= self.t + TICK_S:
                self._tick(float(t[-1]))

    def on_batch_seq(self, sensor: str, seq: int) -> None:
        """The transport's sequence number of an F/T batch of ``sensor`` that :meth:`on_wrench`
        does not see (one of an old epoch): a gap in the numbers is batches lost on the way. A
        driver that restarts its count (a reset) is no loss."""
        with self.lock:
            self._count_seq(sensor, seq)

    def _count_seq(self, sensor: str, seq: int | None) -> dict[str, int]:
        c = self._inputs.setdefault(sensor, {"batches": 0, "samples": 0, "lost_batches": 0})
        if seq is not None:
            last = self._last_seq.get(sensor)
            if last is not None and seq > last + 1:
                c["lost_batches"] += seq - last - 1
            self._last_seq[sensor] = seq
        return c

    def input_counts(self) -> dict[str, Any]:
        """What reached the runtime since the run began: per F/T sensor the batches, samples
        and batches lost on the way (``seq`` gaps); the samples the streaming models were fed
        and refused (not finite). The run log's ``cycle.end`` records carry it."""
        with self.lock:
            return {"ft": {s: dict(c) for s, c in self._inputs.items()},
                    "streamed_samples": self.streams.samples, "stream_rejected": self.streams.rejected}

    def on_arm_state(self, arm: str, state: ArmState) -> None:
        """The newest state of ``arm``."""
        self._arm_seq[arm] = int(state.seq)  # a dict store: atomic, no lock on this hot path
        link = self.links.get(arm)
        if link is not None:
            link.on_state(state)

    def on_clock(self, t: float) -> None:
        """Driver time reached ``t`` and every input up to it has arrived: update the skills
        and run the net."""
        with self.lock:
            if not self._closing:
                self._tick(t)

    def on_truth(self, truth: Mapping[str, Any]) -> None:
        """A simulator's ground truth of the current epoch (the learning loop's demonstrator
        knows where the hole is from it)."""
        with self.lock:
            self.ctx.set_truth(dict(truth))

    def on_driver_lost(self, driver: str) -> None:
        """The driver's liveliness went: a fault unless the cell is idle or done."""
        if self.lifecycle.state not in (State.IDLE, State.DONE):
            self.safety.driver_lost(driver)

    def on_command(self, cmd: ControllerCommand, sender: str | None = None,
                   role: str | None = None) -> dict[str, Any]:
        """An operator command (already decoded and validated as a message) from ``sender``
        with ``role`` (the authenticated identity, when the cell is secure); returns the
        reply's detail or raises :class:`~bus.errors.CommandRejected` with the reason."""
        if isinstance(cmd, TeachCommand):
            return self._cmd_teach(cmd, sender, role)
        with self.lock:
            self.emit("command", cmd.command, {"id": cmd.id, "transition": cmd.transition,
                                               "classifier": cmd.classifier, "reason": cmd.reason,
                                               **({"sender": sender} if sender else {}),
                                               **({"role": role} if role else {})})
            handler = getattr(self, f"_cmd_{cmd.command}", None)
            if handler is None:
                raise CommandRejected(f"{cmd.command}: unknown command")
            try:
                return handler(cmd)
            except (LifecycleError, ValueError) as exc:
                self.emit("error", cmd.command, {"refused": str(exc)})
                raise CommandRejected(f"{cmd.command}: {exc}") from None

    def _tick(self, t: float) -> None:
        if t < self.t - 1e-9:
            return  # an old sample (e.g. from before a reset)
        self.t = t
        self.ctx.now = t
        engine = self.engine
        if engine is None or self._cycle_over.is_set():
            return
        self.guards.new_snapshot()
        if self.lifecycle.state in (State.RUNNING, State.TEACHING):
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
            self.end_cycle(engine.outcome, "")
        elif self._teaching_since is None and \
                self.t - self._cycle_t0 - self._teaching_s > self.spec.run.cycle_timeout_s:
            # a person's demonstration takes its own time (the skill has its own limit)
            self.end_cycle("timeout", f"no outcome after {self.spec.run.cycle_timeout_s:g} s")

    # -- safety -----------------------------------------------------------------------------

    def _on_trip(self, reason: str, detail: dict[str, Any]) -> None:
        self._halt_all()  # first: no lock, no logging before this
        # The rest (logging with fsync, the net's fault handling) runs on its own thread: the
        # input thread that tripped must return at once so the stop leaves without delay.
        threading.Thread(target=self._handle_trip, args=(reason, detail), name="fault", daemon=True).start()

    def _halt_all(self) -> None:
        """Every arm holds: each halt published first, then each confirmed by its command (a
        command's query costs the thread ~0.3 ms, which the next arm's halt must not wait)."""
        stops = [(link, link.halt()) for link in self.links.values()]
        for link, stop in stops:
            link.send(stop)

    def _handle_trip(self, reason: str, detail: dict[str, Any]) -> None:
        with self.lock:
            if self._closing:
                return
            self.emit("error", "safety", {"reason": reason, **detail})
            if self.lifecycle.state in (State.RUNNING, State.PAUSED, State.STARTING, State.TEACHING):
                self.lifecycle.apply("fault", reason)
            engine = self.engine
            if engine is None or self._cycle_over.is_set():
                return
            self.host.pause()  # every skill stops where it is; the net decides what follows
            handled = engine.post("fault", {"reason": reason, **detail})
            engine.run_until_idle()
            if handled:
                self.host.resume()
                self.lifecycle.apply("recover", f"net handled: {reason}")
                self.safety.rearm()
            else:
                self.end_cycle("fault", reason)

    # -- commands ---------------------------------------------------------------------------

    def _cmd_teach(self, cmd: TeachCommand, sender: str | None, role: str | None) -> dict[str, Any]:
        """A teleoperation step for the demonstration being taught (a move is not written to
        the run log one by one: the demonstration is; its start, end and refusals are)."""
        with self.lock:
            who = {**({"sender": sender} if sender else {}), **({"role": role} if role else {})}
            teaching = [a.skill for a in self.host.active if getattr(a.skill, "by_operator", False)]
            if cmd.op != "move":
                self.emit("command", "teach", {"id": cmd.id, "op": cmd.op, "reason": cmd.reason, **who})
            try:
                if not teaching or self.lifecycle.state is not State.TEACHING:
                    raise ValueError(f"no demonstration is being taught (lifecycle {self.lifecycle.state})")
                return teaching[0].teach(cmd.op, cmd.velocity, cmd.hold_s)
            except ValueError as exc:
                self.emit("error", "teach", {"refused": str(exc), "op": cmd.op, **who})
                raise CommandRejected(f"teach: {exc}") from None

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
        if cmd.transition is None or cmd.classifier is None:
            raise ValueError("swap needs a transition and a classifier")
        before = self.guards.bindings.get(cmd.transition)
        self.guards.swap(cmd.transition, cmd.classifier, self.sensors)
        self.emit("swap", cmd.transition, {"classifier": cmd.classifier, "was": before})
        return {"transition": cmd.transition, "classifier": cmd.classifier}

    def _cmd_abort(self, cmd: ControllerCommand) -> dict[str, Any]:
        if self.engine is None or self._cycle_over.is_set():
            raise ValueError("no cycle is running")
        self.stop_requested = True
        self.host.cancel_all()
        for link in self.links.values():
            link.stop()
        self.end_cycle("aborted", cmd.reason or "operator abort")
        return {"aborted": True}

    def _cmd_estop(self, cmd: ControllerCommand) -> dict[str, Any]:
        self._halt_all()
        self.stop_requested = True
        self.host.cancel_all()
        self.lifecycle.apply("fault", f"estop: {cmd.reason or 'operator'}")
        self.end_cycle("estop", cmd.reason or "operator e-stop")
        return {"estop": True}

    # -- outputs ----------------------------------------------------------------------------

    def published_seqs(self) -> dict[str, int]:
        """The ``seq`` of the last message published on each channel (``state``,
        ``marking``, ``skills``, ``events``): a recorder stops once it has them all."""
        with self.lock:
            return dict(self._seq)

    def received_seqs(self) -> dict[str, int]:
        """The ``seq`` of the newest F/T batch (``ft/<sensor>``) and arm state (``arm/<arm>``)
        that reached the runtime: a recorder that also has these holds every input the
        controller acted on (a replay of the run needs them)."""
        with self.lock:
            out = {f"ft/{s}": q for s, q in self._last_seq.items()}
        out.update({f"arm/{a}": q for a, q in dict(self._arm_seq).items()})
        return out

    def _next_seq(self, key: str) -> int:
        self._seq[key] = self._seq.get(key, 0) + 1
        return self._seq[key]

    def emit(self, kind: str, name: str, data: dict[str, Any]) -> None:
        """Log an event and publish it on ``events``."""
        if self._closing:
            return
        self.log.write(kind, t=self.t, name=name, cycle=self.cycle, **data)
        self._publish("events", Event(t=self.t, seq=self._next_seq("events"), kind=kind, name=name[:256],
                                      data=json_safe(data)))

    def _publish(self, channel: str, msg: Any) -> None:
        try:
            self.outputs.publish(channel, msg)
        except Exception as exc:  # an output must never stop the cell: note it and go on
            log.warning("%s not published: %s", channel, exc)

    def _lifecycle_changed(self, old: State, new: State, reason: str) -> None:
        self.log.write("lifecycle", t=self.t, old=str(old), new=str(new), reason=reason, cycle=self.cycle)
        self.log.sync()
        self.publish_state()
        self._publish("events", Event(t=self.t, seq=self._next_seq("events"), kind="lifecycle",
                                      name=str(new), data={"old": str(old), "reason": reason}))

    def publish_state(self) -> None:
        """Publish the lifecycle state (also on request: a late joiner's first message)."""
        self._publish("state", ControllerState(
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
                out[prefix + place] = [json_safe(t) for t in engine.tokens(place, path)]
        return out

    def _publish_marking(self) -> None:
        places = self.marking_snapshot()
        self._publish("marking", Marking(t=self.t, seq=self._next_seq("marking"),
                                         places={k: tuple(v) for k, v in places.items()}))

    def _publish_skills(self) -> None:
        infos = tuple(
            SkillInfo(place=d["place"], skill=d["skill"], started_t=float(d["started_t"]), arm=d["arm"],
                      params=json_safe(d["params"]))
            for d in self.host.describe()
        )
        self._publish("skills", ActiveSkills(t=self.t, seq=self._next_seq("skills"), skills=infos))

    def _on_decision(self, transition: str, classifier: str, label: Any, confidence: float) -> None:
        self.emit("decision", transition, {"classifier": classifier, "label": label,
                                           "confidence": round(float(confidence), 4)})

    def _on_stream_change(self, stream: str, label: Any, confidence: float) -> None:
        # a "log" event (the protocol's event kinds are fixed): a change of a streamed state
        self.emit("log", "stream.state", {"stream": stream, "label": label,
                                          "confidence": round(float(confidence), 4)})

    def _on_classifier_error(self, transition: str, classifier: str, message: str) -> None:
        self.emit("error", "classifier.error", {"transition": transition, "classifier": classifier,
                                                "message": message})

    def _on_skill(self, what: str, place: str, skill: Any, data: dict[str, Any]) -> None:
        if getattr(skill, "by_operator", False):
            self._teaching(what == "started", skill.name)
        small = {k: v for k, v in data.items() if k not in ("wrench",)}
        self.emit("skill", skill.name, {"what": what, "place": place, "kind": skill.kind, **small})
        if what in ("done", "failed"):
            self._finished_skills.append({"place": place, "name": skill.name, "kind": skill.kind,
                                          "event": what, "data": json_safe(data)})
        if what == "started":
            self._publish_skills()

    def _teaching(self, begins: bool, name: str) -> None:
        """An operator's demonstration began or ended: the lifecycle says ``teaching`` while it
        runs (monitors and ``cell teach`` show it), and its time is not the cycle's."""
        if begins and self.lifecycle.allows("teach"):
            self.lifecycle.apply("teach", f"{name}: waiting for a demonstration (cell teach {self.spec.cell})")
            self._teaching_since = self.t
        elif not begins and self._teaching_since is not None:
            self._teaching_s += self.t - self._teaching_since
            self._teaching_since = None
            if self.lifecycle.allows("taught"):
                self.lifecycle.apply("taught", f"{name}: demonstration over")

    def _refuse_skill(self, inst: SkillInstance, params: dict[str, Any]) -> str | None:
        """Why a skill must not start with ``params`` (computed from tokens: validation saw only
        the written ones), or None: a force or torque above its arm's safety limits is refused,
        as an ``error`` event, unless the cell file allows it for that skill."""
        over = over_limit(self.spec, inst.name, params, what=f"skills.{inst.name}")
        if not over:
            return None
        allowed = self.spec.skills[inst.name].allow_over_limit if inst.name in self.spec.skills else None
        if allowed:
            log.warning("%s; allowed by skills.%s.allow_over_limit: %s", over[0].text, inst.name, allowed)
            return None
        self.emit("error", inst.name, {"refused": over[0].text})
        return over[0].text

    def _on_command_sent(self, arm: str, cmd: Any) -> None:
        # arm commands are frequent (streamed targets): the log keeps them, with their ids
        self.log.write("command", t=self.t, name=self._keys.arm_cmd(arm), msg=cmd.TYPE,
                       id=self.links[arm].last_cmd_id)


def _open_book(cell: Cell) -> Any:
    """The strategy book of the cell's ``learning:`` block (None without one); the store's
    directory is made if missing. ``ValueError`` naming the store if it cannot be opened."""
    from skills.learning.book import StrategyBook
    from skills.learning.store import StoreError

    spec = cell.spec.learning
    if spec is None:
        return None
    path = cell.resolve(spec.store)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return StrategyBook.open(path, cell=cell.spec.cell, task=spec.task, h=spec.h,
                                 sensors=spec.sensors or cell.spec.sensor_names(),
                                 torque_scale=spec.torque_scale, pca_min=spec.pca_min, energy=spec.energy,
                                 n_weights=spec.n_weights, demonstrator=spec.demonstrator)
    except (OSError, StoreError) as exc:
        raise ValueError(f"{cell.where('learning', 'store')}: learning.store: {exc}") from None


def _limits(spec: CellSpec, sensor: str) -> Limits:
    """A sensor's safety limits: its own from ``safety.sensors``, else the cell's."""
    own = spec.safety.sensors.get(sensor)
    pick = (lambda key, default: getattr(own, key) or default) if own else (lambda _key, default: default)
    return Limits(force_n=pick("force_n", spec.safety.force_limit_n),
                  torque_nm=pick("torque_nm", spec.safety.torque_limit_nm),
                  stale_s=pick("stale_s", spec.safety.stale_sensor_s))


def as_dict(msg: Any) -> dict[str, Any]:
    """A message dataclass as a JSON-safe dict (``{}`` for None)."""
    if msg is None or not is_dataclass(msg):
        return {}
    return json_safe(asdict(msg))


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as plain Python, other objects as strings."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return str(value)
