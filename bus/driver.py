"""A bus driver in one class: :class:`DriverNode` holds the protocol wiring, a subclass the arm.

Everything ``docs/protocol.md`` asks of a driver that is not about moving a particular arm
lives here: the ``hw/info/<driver>`` queryable, the ``alive/driver/<driver>`` liveliness token
(declared last, once every key is served; withdrawn first on :meth:`DriverNode.close`), the
command queryables of every arm, F/T sensor and camera (commands decoded and validated by the
bus codec before any hook sees them), the F/T, arm state and (for a simulator) clock and ground
truth publishers with their ``seq`` counters, the heartbeat subscriber, the 100 ms watchdog and
the sim's lock-step gate, and the protocol and schema versions of ``hw.info`` (from
:data:`bus.keys.PROTOCOL_VERSION` and the codec's registry: nobody types a version by hand).

A subclass writes the hooks (:meth:`~DriverNode.info`, :meth:`~DriverNode.on_impedance`,
:meth:`~DriverNode.on_guarded`, :meth:`~DriverNode.on_stop`, :meth:`~DriverNode.on_gripper`,
:meth:`~DriverNode.on_tare`, :meth:`~DriverNode.on_watchdog`, and :meth:`~DriverNode.step` for
the built-in loop :meth:`~DriverNode.run`); cameras and the simulator keys are optional hooks.

Threading contract (the sim's, for every driver):

* Hooks named ``on_<command>`` run on a **Zenoh callback thread**, one query at a time per key.
  They only *validate*: raise :class:`~bus.errors.CommandRejected` to refuse (the reply is
  ``error``, nothing changes), or return what to do as a callable (or None: nothing to do).
* The callable is applied by the **owner thread** (the one in :meth:`~DriverNode.run`, or your
  own loop calling :meth:`~DriverNode.run_due`) at a batch boundary: arm commands in lock-step
  at driver time ``t_ack + lookahead``, with the ``t_ack`` the command carries (what the
  controller had acknowledged when it sent it; else as known when it arrived), so the same
  controller behaviour gives the same trajectory whatever the wall-clock timing and whatever
  order Zenoh delivers commands and heartbeats in; otherwise at the next boundary; tare, camera and reset requests at the
  next boundary, the query waiting for their result.
* :meth:`~DriverNode.info` may be called from any thread; :meth:`~DriverNode.step` and
  :meth:`~DriverNode.on_watchdog` on the owner thread only.

Time: :meth:`~DriverNode.clock` is the driver clock of the protocol's ``t`` fields (monotonic
by default; a simulator returns its sim time). The watchdog runs on the wall clock when
``realtime``, on the driver clock otherwise (lock-step: fed with the heartbeats' ``t_ack``).
"""

from __future__ import annotations

import abc
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from bus import qos
from bus.codec import spoken
from bus.errors import CommandRejected
from bus.keys import PROTOCOL_VERSION, CellKeys, validate_name
from bus.liveliness import LivelinessWatcher, declare_token
from bus.lockstep import LOOKAHEAD_S, WATCHDOG_S, LockstepGate, Watchdog
from bus.messages import (
    ARM_COMMANDS,
    ArmInfo,
    ArmState,
    CameraInfo,
    CameraRequest,
    CameraSnapshot,
    DriverInfo,
    FtTare,
    Gripper,
    GroundTruth,
    GuardedMove,
    Heartbeat,
    ImpedanceTarget,
    InfoRequest,
    Injection,
    InjectRequest,
    ResetDone,
    ResetRequest,
    SensorInfo,
    SimClock,
    Stop,
    WrenchBatch,
)
from bus.pubsub import Publisher, subscribe
from bus.rpc import CommandInfo, CommandServer
from bus.stopflag import StopFlag

log = logging.getLogger(__name__)

#: the messages every driver speaks, then those of a driver with cameras, then a simulator's
DRIVER_MESSAGES = (
    "ack", "error", "heartbeat", "hw.info", "hw.info_request",
    "arm.impedance", "arm.guarded_move", "arm.stop", "arm.gripper", "arm.state",
    "ft.wrench", "ft.tare",
)  # fmt: skip
CAMERA_MESSAGES = ("camera.request", "camera.snapshot")
SIM_MESSAGES = (
    "sim.clock", "sim.truth", "sim.inject", "sim.injection", "sim.reset", "sim.reset_done",
)  # fmt: skip

#: how long a request waits for the owner thread before it is refused ``busy`` (s)
REQUEST_TIMEOUT_S = 30.0

Apply = Callable[[], Any]


def needed_messages(kind: str, cameras: bool) -> tuple[str, ...]:
    """The message types a driver of ``kind`` (``sim`` or ``real``) must speak."""
    return DRIVER_MESSAGES + (CAMERA_MESSAGES if cameras else ()) + (SIM_MESSAGES if kind == "sim" else ())


@dataclass(order=True)
class _Action:
    """Work for the owner thread: applied once driver time reaches ``t`` (arrival order kept)."""

    t: float
    seq: int
    fn: Apply = field(compare=False)
    future: Future | None = field(default=None, compare=False)
    immediate: bool = field(default=False, compare=False)


class DriverNode(abc.ABC):
    """The protocol side of a driver; subclass it and write the hooks (module docstring).

    A subclass sets up its own state first and calls ``super().__init__(...)`` last: that
    calls :meth:`info` to learn the arms, sensors and cameras, serves every key and declares
    the liveliness token. ``realtime``: the driver's time is wall time (a real arm, the sim
    with ``--realtime``); otherwise it waits for a connected controller (lock-step,
    ``lookahead_s``). ``batch_s``: the driver time one :meth:`step` covers.
    """

    def __init__(self, session: zenoh.Session, cell_id: str, *, driver: str, realtime: bool = True,
                 lookahead_s: float = LOOKAHEAD_S, batch_s: float = 0.01,
                 stream_qos: dict[str, Any] | None = None) -> None:
        validate_name(driver, "driver")
        if not batch_s > 0:
            raise ValueError("batch_s must be > 0")
        self.session = session
        self.keys = CellKeys(cell_id)
        self.driver = driver
        self.realtime = realtime
        self.batch_s = batch_s
        self.gate = LockstepGate(lookahead_s, realtime=realtime)
        self.watchdog = Watchdog(WATCHDOG_S)
        #: set to end :meth:`run`; a signal handler may set it (no lock: bus.stopflag)
        self.stopping = StopFlag()
        self._wd_armed = False  # a command was applied since the last hold
        self._lock = threading.Lock()
        self._actions: list[_Action] = []
        self._action_seq = 0
        self._wake = threading.Event()
        self._pub_seq: dict[str, int] = {}
        # Not real time: block rather than drop, so two runs see the same samples, and batch
        # (not express): an express put costs ~30 us of the owner thread, a batched one ~1 us.
        # The express clock tick that ends every step flushes the samples before it, in order.
        self._stream_qos = stream_qos or (qos.STREAM if realtime else {**qos.STREAM_LOCKSTEP, "express": False})
        self._serve(self.info())

    # ------------------------------------------------------------------ hooks: what a driver is
    @abc.abstractmethod
    def info(self) -> DriverInfo:
        """What this driver serves (``hw.info``); build it with :meth:`driver_info`."""

    @abc.abstractmethod
    def on_impedance(self, arm: str, cmd: ImpedanceTarget) -> Apply | None:
        """Validate an ``arm.impedance`` (Zenoh thread); return how to start it (owner thread)."""

    @abc.abstractmethod
    def on_guarded(self, arm: str, cmd: GuardedMove) -> Apply | None:
        """Validate an ``arm.guarded_move``; return how to start it. The guard is evaluated by
        the driver itself at the sensor rate."""

    @abc.abstractmethod
    def on_stop(self, arm: str, cmd: Stop) -> Apply | None:
        """Validate an ``arm.stop``; return how to hold the measured pose (status ``stopped``)."""

    @abc.abstractmethod
    def on_gripper(self, arm: str, cmd: Gripper) -> Apply | None:
        """Validate an ``arm.gripper``; return how to move the fingers (not the arm)."""

    @abc.abstractmethod
    def on_tare(self, sensor: str, cmd: FtTare) -> Callable[[], dict[str, Any] | None] | None:
        """Validate an ``ft.tare``; return the tare, run on the owner thread, the query waiting
        for it (its dict, if any, becomes the ack's ``detail``)."""

    @abc.abstractmethod
    def on_watchdog(self) -> None:
        """No command and no heartbeat for ``watchdog_s``: hold every arm where it is (status
        ``watchdog``). Owner thread."""

    def on_camera(self, camera: str, cmd: CameraRequest) -> Callable[[], CameraSnapshot]:
        """Validate a ``camera.request``; return the capture (owner thread). Needed only by a
        driver whose :meth:`info` lists cameras."""
        raise CommandRejected(f"camera {camera}: not implemented by this driver", code="unsupported")

    def on_inject(self, cmd: InjectRequest) -> Injection:
        """Simulators (``kind: sim``) only: resolve and store the next reset's injection."""
        raise CommandRejected("sim.inject: not a simulator", code="unsupported")

    def on_reset(self, cmd: ResetRequest) -> Callable[[], ResetDone]:
        """Simulators only: validate a ``sim.reset``; return the reset (owner thread). After it
        the base restarts lock-step at :meth:`clock`, forgets the watchdog and drops the old
        cycle's pending commands."""
        raise CommandRejected("sim.reset: not a simulator", code="unsupported")

    def on_controller(self, alive: bool) -> None:
        """Optional: the controller's token appeared (``alive``) or went (Zenoh thread); the
        base has already told the lock-step gate."""
        return None  # most drivers need nothing: the watchdog covers a controller that went

    def step(self) -> None:
        """One batch for :meth:`run`: advance ``batch_s`` of driver time and publish what it
        produced (F/T, arm states, then, for a simulator, truth and the clock last)."""
        raise NotImplementedError(f"{type(self).__name__}: write step() or drive run_due() from your own loop")

    def clock(self) -> float:
        """The driver clock (s) of every ``t`` on the bus: monotonic unless overridden."""
        return time.monotonic()

    def ready(self) -> bool:
        """May :meth:`run` step now? False: it serves requests and asks again shortly (woken
        at once by any command). For a driver that waits on something besides lock-step."""
        return True

    def next_time(self) -> float:
        """The driver time the next :meth:`step` reaches (what lock-step must allow first)."""
        return self.clock() + self.batch_s

    # ------------------------------------------------------------------ helpers for the hooks
    def driver_info(self, *, kind: str, arms: tuple[ArmInfo, ...], sensors: tuple[SensorInfo, ...],
                    cameras: tuple[CameraInfo, ...] = ()) -> DriverInfo:
        """A ``hw.info`` for this driver: the protocol major and every message's schema version
        taken from the codec, so they cannot drift from what the driver really speaks."""
        ours = spoken()
        return DriverInfo(driver=self.driver, kind=kind, protocol=PROTOCOL_VERSION,
                          watchdog_s=self.watchdog.timeout_s, arms=tuple(arms), sensors=tuple(sensors),
                          cameras=tuple(cameras),
                          messages={n: ours[n] for n in needed_messages(kind, bool(cameras))})

    def next_seq(self, key: str) -> int:
        """The next ``seq`` of a stream (owner thread)."""
        v = self._pub_seq.get(key, 0) + 1
        self._pub_seq[key] = v
        return v % 2**32

    def arm_state(self, arm: str, **fields: Any) -> ArmState:
        """An ``arm.state`` of ``arm`` with the next ``seq`` (fields as :class:`ArmState`)."""
        return ArmState(seq=self.next_seq("state/" + arm), **fields)

    def publish_arm_state(self, arm: str, state: ArmState) -> None:
        """Publish one arm state."""
        self.state_pubs[arm].put(state)

    def publish_wrench(self, sensor: str, t: np.ndarray, wrench: np.ndarray) -> None:
        """Publish one F/T batch (``t``: n sample times, ``wrench``: n x 6, tared) with its ``seq``."""
        self.ft_pubs[sensor].put(WrenchBatch(seq=self.next_seq("ft/" + sensor), t=t, wrench=wrench))

    def publish_truth(self, truth: GroundTruth) -> None:
        """Simulators: publish the ground truth."""
        assert self.truth_pub is not None, "publish_truth: not a simulator (info().kind)"
        self.truth_pub.put(truth)

    def publish_clock(self, t: float, step: int, dt: float) -> None:
        """Simulators: publish ``sim.clock`` (after the samples it covers)."""
        assert self.clock_pub is not None, "publish_clock: not a simulator (info().kind)"
        self.clock_pub.put(SimClock(t=t, step=step, dt=dt, lookahead_s=self.gate.lookahead_s,
                                    realtime=self.realtime, lockstep=self.gate.active))

    # ------------------------------------------------------------------ bus set-up
    def _serve(self, info: DriverInfo) -> None:
        s, k, sq, now = self.session, self.keys, self._stream_qos, self.clock
        if info.driver != self.driver:
            raise ValueError(f"info().driver {info.driver!r} is not this driver's name {self.driver!r}")
        self.kind = info.kind
        self.ft_pubs = {x.name: Publisher(s, k.ft(x.name), WrenchBatch, qos_profile=sq) for x in info.sensors}
        self.state_pubs = {a.name: Publisher(s, k.arm_state(a.name), ArmState, qos_profile=sq) for a in info.arms}
        self.truth_pub: Publisher | None = None
        self.clock_pub: Publisher | None = None
        self.servers = [CommandServer(s, k.arm_cmd(a.name), ARM_COMMANDS, self._arm_handler(a.name), clock=now,
                                      info=True)
                        for a in info.arms]
        self.servers += [CommandServer(s, k.ft_cmd(x.name), (FtTare,), self._tare_handler(x.name), clock=now)
                         for x in info.sensors]
        self.servers += [CommandServer(s, k.camera(c.name), (CameraRequest,), self._camera_handler(c.name), clock=now)
                         for c in info.cameras]
        self.servers.append(CommandServer(s, k.hw_info(self.driver), (InfoRequest,), lambda _c: self.info(), clock=now))
        if info.kind == "sim":
            self.truth_pub = Publisher(s, k.sim_truth, GroundTruth, qos_profile=sq)
            self.clock_pub = Publisher(s, k.sim_clock, SimClock, qos_profile=qos.CLOCK)
            self.servers.append(CommandServer(s, k.sim_inject, (InjectRequest,), self.on_inject, clock=now))
            self.servers.append(CommandServer(s, k.sim_reset, (ResetRequest,), self._reset_handler, clock=now))
        self.hb_sub = subscribe(s, k.ctl_heartbeat, Heartbeat, self._on_heartbeat)
        # the halt publication: a safety stop that does not wait for query routing
        self.halt_subs = [subscribe(s, k.arm_halt(a.name), Stop, self._halt_handler(a.name)) for a in info.arms]
        self.ctl_watch = LivelinessWatcher(s, k.alive_controller, self._on_controller)
        self.token = declare_token(s, k.alive_driver(self.driver))  # last: everything is served

    def close(self) -> None:
        """Withdraw the token first (the controller sees the driver go), then everything else."""
        pubs = [*self.ft_pubs.values(), *self.state_pubs.values(), self.truth_pub, self.clock_pub]
        for closer in (self.token.undeclare, self.ctl_watch.close, self.hb_sub.close,
                       *(sub.close for sub in getattr(self, "halt_subs", ())),
                       *(srv.close for srv in self.servers), *(p.close for p in pubs if p is not None)):
            try:
                closer()
            except Exception:  # closing a half-dead session must not hide the real exit reason
                log.debug("close failed", exc_info=True)

    # ------------------------------------------------------------------ the owner thread's queue
    def _wd_now(self) -> float:
        return time.monotonic() if self.realtime else self.clock()

    def schedule(self, fn: Apply, *, immediate: bool = False, wait: bool = False,
                 t_ack: float | None = None) -> Any:
        """Queue ``fn`` for the owner thread (any thread); ``wait``: block for its result.

        Not ``immediate``: applied once driver time reaches the lock-step limit (the next
        boundary when free-running): ``t_ack + lookahead`` with the sender's acknowledged time
        ``t_ack`` when it sent one (never beyond the time this driver has reached: nobody can
        acknowledge more), else as known now. ``immediate``: at the next boundary.
        """
        limit = self.gate.limit()
        if limit is not None and t_ack is not None:
            limit = min(t_ack, self.gate.reached) + self.gate.lookahead_s
        fut: Future | None = Future() if wait else None
        with self._lock:
            self._action_seq += 1
            t = -math.inf if immediate or limit is None else limit
            self._actions.append(_Action(t, self._action_seq, fn, fut, immediate))
        self._wake.set()
        if fut is None:
            return None
        try:
            return fut.result(timeout=REQUEST_TIMEOUT_S)
        except TimeoutError:
            raise CommandRejected("the driver did not get to it in time", code="busy") from None

    def run_due(self) -> None:
        """Apply every queued action whose time has come (owner thread, at a batch boundary)."""
        now = self.clock() + 1e-9
        with self._lock:
            due = sorted(a for a in self._actions if a.t <= now)
            self._actions = [a for a in self._actions if a.t > now]
        for a in due:
            try:
                result = a.fn()
            except Exception as exc:
                if a.future is None:
                    log.exception("applying a command failed")
                else:
                    a.future.set_exception(exc)
                continue
            if a.future is not None:
                a.future.set_result(result)

    def check_watchdog(self) -> None:
        """Call :meth:`on_watchdog` once if the watchdog expired since the last applied command."""
        if self._wd_armed and self.watchdog.expired(self._wd_now()):
            self.on_watchdog()
            self._wd_armed = False

    # ------------------------------------------------------------------ query handlers
    def _arm_handler(self, arm: str) -> Callable[[Any], None]:
        hooks: dict[type, Callable[[str, Any], Apply | None]] = {
            ImpedanceTarget: self.on_impedance, GuardedMove: self.on_guarded,
            Stop: self.on_stop, Gripper: self.on_gripper,
        }

        def handle(cmd: Any, info: CommandInfo | None = None) -> None:
            hook = hooks.get(type(cmd))
            if hook is None:  # pragma: no cover - CommandServer only passes ARM_COMMANDS
                raise CommandRejected(f"{cmd.TYPE}: not an arm command", code="unsupported")
            apply = hook(arm, cmd)  # raises CommandRejected: refused, nothing changed

            def applied() -> None:
                if apply is not None:
                    apply()
                self.watchdog.feed(self._wd_now())
                self._wd_armed = True

            self.schedule(applied, t_ack=info.t_ack if info is not None else None)

        return handle

    def _halt_handler(self, arm: str) -> Callable[[str, Stop], None]:
        """A halt publication: :meth:`on_stop`, applied at the next batch boundary (not at the
        lock-step limit: a safety stop does not wait for determinism). No reply: the same stop
        also arrives as a command, which replies."""

        def handle(_key: str, cmd: Stop) -> None:
            try:
                apply = self.on_stop(arm, cmd)
            except CommandRejected as exc:
                log.warning("halt of %s refused: %s", arm, exc)
                return

            def applied() -> None:
                if apply is not None:
                    apply()
                self.watchdog.feed(self._wd_now())
                self._wd_armed = True

            self.schedule(applied, immediate=True)

        return handle

    def _tare_handler(self, sensor: str) -> Callable[[FtTare], Any]:
        def handle(cmd: FtTare) -> Any:
            apply = self.on_tare(sensor, cmd)
            return None if apply is None else self.schedule(apply, immediate=True, wait=True)

        return handle

    def _camera_handler(self, camera: str) -> Callable[[CameraRequest], CameraSnapshot]:
        def handle(cmd: CameraRequest) -> CameraSnapshot:
            return self.schedule(self.on_camera(camera, cmd), immediate=True, wait=True)

        return handle

    def _reset_handler(self, cmd: ResetRequest) -> ResetDone:
        apply = self.on_reset(cmd)

        def reset() -> ResetDone:
            done = apply()
            self.gate.restart(self.clock())
            self.watchdog.reset()
            self._wd_armed = False
            with self._lock:  # commands for the old cycle die with it
                self._actions = [a for a in self._actions if a.immediate]
            return done

        return self.schedule(reset, immediate=True, wait=True)

    def _on_heartbeat(self, _key: str, hb: Heartbeat) -> None:
        if not self.gate.on_heartbeat(hb):
            return  # stale: sent before a reset, acknowledging the old cycle's time
        if self.realtime:
            self.watchdog.feed(time.monotonic())
        elif self.gate.active:
            self.watchdog.feed(hb.t_ack)
        else:
            self.watchdog.feed(self.clock())
        self._wake.set()

    def _on_controller(self, _key: str, alive: bool) -> None:
        self.gate.controller_present(alive, self.clock())
        self.on_controller(alive)
        self._wake.set()

    def request_stop(self) -> None:
        """End :meth:`run` within one loop pass; safe in a signal handler (takes no lock)."""
        self.stopping.set()

    def wake(self) -> None:
        """Wake the owner loop (any thread; not a signal handler: an Event takes a lock)."""
        self._wake.set()

    # ------------------------------------------------------------------ the loop
    def run(self, parent_pid: int | None = None) -> None:
        """Serve and :meth:`step` until :attr:`stopping` is set (or the parent process dies):
        paced to wall time when ``realtime``, else as fast as lock-step allows."""
        wall0, steps = time.monotonic(), 0
        last = self.clock()
        while not self.stopping.is_set():
            if parent_pid is not None and os.getppid() != parent_pid:
                log.warning("parent process gone: exiting")
                break
            self.run_due()
            self.check_watchdog()
            now = self.clock()
            if now < last - 1e-12:  # the clock restarted (a reset): pace from here
                wall0, steps = time.monotonic(), 0
            last = now
            if not self.ready():
                self._wake.wait(0.005)
                self._wake.clear()
                continue
            if self.realtime:
                ahead = wall0 + steps * self.batch_s - time.monotonic()
                if ahead > 0:
                    self._wake.wait(min(ahead, 0.05))
                    self._wake.clear()
                    continue
                if ahead < -0.5:  # fell behind (e.g. a long reset): do not race to catch up
                    wall0, steps = time.monotonic(), 0
            elif not self.gate.wait_for(self.next_time(), timeout=0.02):
                continue  # waiting for the controller; keep serving requests
            else:
                # A command due now may have arrived while this loop waited for the heartbeat
                # that lets it step on (the controller acknowledges only after the command's
                # reply): apply it at this boundary, as when it arrives sooner, not one later.
                self.run_due()
            self.step()
            steps += 1
            last = self.clock()
