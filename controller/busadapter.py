"""The bus adapter: connects a :class:`~controller.runtime.CellRuntime` to Zenoh.

It is the runtime's :class:`~controller.ports.Outputs` (``ctl`` publishers, one command
client per arm) and feeds the runtime's inputs from one ordered subscription to the cell's
streams (F/T batches, arm states, and a simulator's clock), the ``ctl/cmd`` queryable and the
driver's liveliness token. It also owns what keeps a simulator in lock-step with the
controller (the heartbeat) and the filter that drops stream samples of an earlier clock epoch.
Nothing here decides anything about the cell: that is the runtime's job.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from bus import keys as bus_keys
from bus import qos
from bus.errors import BusError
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
    Marking,
    SimClock,
    Stop,
    TeachCommand,
    WrenchBatch,
)
from bus.pubsub import Publisher, StatePublisher, subscribe_ordered
from bus.rpc import CommandClient
from controller.runtime import CellRuntime
from controller.security.gate import AuditedCommandServer, CommandGate

log = logging.getLogger(__name__)

#: a stream sample this far (s) past the newest one seen is from an earlier clock epoch
EPOCH_GAP_S = 0.25
#: ... unless this many come in a row: then the driver clock really jumped
RESYNC = 1000
#: clock ticks kept while a reset is in flight (a lock-step sim sends two before it waits)
HELD_TICKS = 64


class EpochFilter:
    """Tells whether a stream sample belongs to the driver clock's current epoch.

    The streams arrive in order, a batch period apart, so a time far past the newest one seen
    is a sample from before a reset that Zenoh delivered after the reset's reply
    (acknowledging it would let the sim run that far ahead, or deadlock its lock-step). A
    driver clock that really jumped is followed after :data:`RESYNC` such samples.

    A simulator's clock ticks are told apart exactly: their physics step count never goes
    back, and the reset's reply says at which step its epoch began. From :meth:`restart` (sent
    before the reset) to :meth:`begin` (its reply) a tick cannot be placed, so it is held
    (:meth:`hold`); :meth:`begin` hands back those of the new epoch. A small time is not
    enough: an old epoch that had only just begun (the sim's start, a reset sent again) has
    times as small as the new one's.
    """

    def __init__(self) -> None:
        self.seen: float | None = None  #: newest driver time of the epoch (None: none yet)
        self._rejected = 0
        self.live = threading.Event()  #: a clock tick of the current epoch arrived
        #: the physics step the epoch began after (a tick at or before it is older)
        self.first_step: int | None = None
        self._awaiting = False
        self._held: list[SimClock] = []

    def restart(self, t: float) -> None:
        """A new epoch begins at driver time ``t`` (a reset is about to be sent): clock ticks
        are held until :meth:`begin`."""
        self.seen = t
        self._rejected = 0
        self.live.clear()
        self._awaiting = True
        self._held = []
        self.first_step = None

    def hold(self, tick: SimClock) -> bool:
        """Keep a clock tick that arrived while the reset is in flight; False when none is."""
        if not self._awaiting:
            return False
        if len(self._held) < HELD_TICKS:
            self._held.append(tick)
        return True

    def begin(self, step: int | None) -> list[SimClock]:
        """The reset's reply: its epoch began after physics step ``step`` (None: the driver
        did not say; times alone decide). The held ticks of the new epoch, in order."""
        self._awaiting = False
        self.first_step = step
        held, self._held = self._held, []
        return [tick for tick in held if self.tick_fresh(tick)]

    def tick_fresh(self, tick: SimClock) -> bool:
        """Whether a clock tick is of the current epoch (it then becomes the newest time)."""
        if self.first_step is not None and tick.step <= self.first_step:
            return False
        return self.fresh(float(tick.t), advance=True)

    def fresh(self, t: float, advance: bool = False) -> bool:
        """Whether ``t`` is of the current epoch; ``advance`` makes it the newest time seen."""
        if self.seen is None:  # the first sample this controller sees starts its epoch
            self.seen = t
        if t <= self.seen + EPOCH_GAP_S:
            if advance and t > self.seen:
                self.seen = t
            self._rejected = 0
            return True
        self._rejected += 1
        if self._rejected > RESYNC:
            self.seen, self._rejected = t, 0
            return True
        return False


class ArmChannel:
    """One arm's port on the bus: its command client, and its halt publisher."""

    def __init__(self, session: zenoh.Session, keys: bus_keys.CellKeys, arm: str,
                 ack_time: Callable[[], float | None] | None = None,
                 on_settled: Callable[[], None] | None = None) -> None:
        self.client = CommandClient(session, keys.arm_cmd(arm))
        self._halt = Publisher(session, keys.arm_halt(arm), Stop, qos_profile=qos.HALT)
        self._ack_time = ack_time
        self._on_settled = on_settled
        self._lock = threading.Lock()
        self._inflight: dict[int, float] = {}  # command id -> the t_ack it was sent with

    def send(self, cmd: Any, on_reply: Callable[[Any], None] | None = None) -> int:
        # the driver time the command was decided at goes with it: a lock-stepped driver times
        # it by that, whatever order it hears the command and the heartbeats in (bus.rpc)
        t_ack = self._ack_time() if self._ack_time is not None else None
        cmd = self.client.with_id(cmd)
        cid = int(cmd.id)
        if t_ack is not None:
            with self._lock:
                self._inflight[cid] = t_ack

        def replied(result: Any) -> None:
            with self._lock:
                self._inflight.pop(cid, None)
            if self._on_settled is not None:
                self._on_settled()
            if on_reply is not None:
                on_reply(result)

        return self.client.send(cmd, replied, t_ack=t_ack)

    def inflight_floor(self) -> float | None:
        """The lowest ``t_ack`` of the commands sent and not yet answered (None: none)."""
        with self._lock:
            return min(self._inflight.values(), default=None)

    def halt(self, cmd: Any) -> Any:
        """Publish the stop on the halt key (the driver holds at once) and return it with its
        id; the caller sends it as a command next (the reply, and drivers that do not
        subscribe to halt)."""
        cmd = self.client.with_id(cmd)
        try:
            self._halt.put(cmd)
        except Exception as exc:  # the command still goes
            log.warning("halt not published: %s", exc)
        return cmd

    def close(self) -> None:
        self.client.close()
        self._halt.close()


class HeldAck:
    """The controller's acknowledgement, held behind its arm commands in flight.

    ``processed(t)`` acknowledges driver time ``t`` through ``heartbeat``, but never past the
    ``t_ack`` an unanswered arm command was sent with (``floor()``): a heartbeat that overtook
    the command would let a lock-stepped driver step beyond the command's time before it
    arrives. ``release()``, on each reply (sent once the driver has scheduled the command),
    acknowledges what was held back.
    """

    def __init__(self, heartbeat: HeartbeatSender, floor: Callable[[], float | None]) -> None:
        self.heartbeat = heartbeat
        self._floor = floor
        self.wanted = 0.0  #: the driver time processed
        self.ceiling: float | None = None  #: nothing past this is acknowledged (:meth:`hold`)

    def restart(self, t: float) -> None:
        """The driver clock restarted at ``t``."""
        self.wanted = t

    def hold(self, t: float) -> None:
        """Acknowledge nothing past ``t`` until :meth:`unhold`: a lock-stepped driver waits at
        ``t`` + its lookahead (how a cycle starts at the same driver time every run)."""
        self.ceiling = t

    def unhold(self) -> None:
        """Acknowledge what :meth:`hold` held back."""
        self.ceiling = None
        self.release()

    def processed(self, t: float) -> None:
        self.wanted = max(self.wanted, t)
        self.release()

    def release(self) -> None:
        floor = self._floor()
        t = self.wanted if floor is None else min(self.wanted, floor)
        if self.ceiling is not None:
            t = min(t, self.ceiling)
        if t > self.heartbeat.t_ack:
            self.heartbeat.processed(t)


class BusOutputs:
    """The runtime's outputs on Zenoh: ``ctl`` state publishers and one command client per
    arm. Built before the runtime (which asks for its arm ports while it is built)."""

    def __init__(self, session: zenoh.Session, keys: bus_keys.CellKeys) -> None:
        self.session = session
        self.keys = keys
        self._closed = False
        self._pubs = {
            "state": StatePublisher(session, keys.ctl_state, ControllerState),
            "marking": StatePublisher(session, keys.ctl_marking, Marking),
            "skills": StatePublisher(session, keys.ctl_skills, ActiveSkills),
            "events": StatePublisher(session, keys.ctl_events, Event, history=256),
        }
        self._clients: dict[str, ArmChannel] = {}
        self._cameras: dict[str, CommandClient] = {}
        self._lock = threading.Lock()
        #: the acknowledged driver time sent with each arm command, and what to do when one
        #: is answered (set by the BusAdapter, whose heartbeat knows it); None: nothing
        self.ack_time: Callable[[], float | None] | None = None
        self.on_settled: Callable[[], None] | None = None

    def arm(self, name: str) -> ArmChannel:
        if name not in self._clients:
            self._clients[name] = ArmChannel(self.session, self.keys, name, self._ack, self._settled)
        return self._clients[name]

    def camera(self, name: str) -> CommandClient:
        """The command client of camera ``name``'s snapshots (``observe``; 10 s: a large image
        renders and travels in well under that)."""
        if name not in self._cameras:
            self._cameras[name] = CommandClient(self.session, self.keys.camera(name), timeout=10.0)
        return self._cameras[name]

    def _ack(self) -> float | None:
        return self.ack_time() if self.ack_time is not None else None

    def _settled(self) -> None:
        if self.on_settled is not None:
            self.on_settled()

    def inflight_floor(self) -> float | None:
        """The lowest ``t_ack`` any arm command still in flight was sent with (None: none)."""
        floors = [f for c in list(self._clients.values()) if (f := c.inflight_floor()) is not None]
        return min(floors, default=None)

    def publish(self, channel: str, msg: Any) -> None:
        # one thread at a time per publisher, and never one that is being undeclared
        with self._lock:
            if self._closed:
                return
            try:
                self._pubs[channel].put(msg)
            except (BusError, ValueError) as exc:
                log.warning("%s not published: %s", channel, exc)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            for pub in self._pubs.values():
                pub.close()
            for c in self._clients.values():
                c.close()
            for cam in self._cameras.values():
                cam.close()


class BusAdapter:
    """Feeds ``runtime`` from the bus (see the module doc); :meth:`close` undeclares it all.

    ``on_truth(msg)`` receives a simulator's ground truth (the sim episode keeps it).
    """

    def __init__(
        self,
        runtime: CellRuntime,
        session: zenoh.Session,
        outputs: BusOutputs,
        *,
        simulated: bool,
        on_truth: Callable[[GroundTruth], None] | None = None,
    ) -> None:
        self.runtime = runtime
        self.session = session
        self.outputs = outputs
        self.keys = outputs.keys
        self.simulated = simulated
        self._on_truth = on_truth
        self.epoch = EpochFilter()
        self._clock: SimClock | None = None  #: the newest sim clock tick of this epoch
        self._closing = False
        spec = runtime.spec
        self.heartbeat = HeartbeatSender(session, self.keys)
        # A command's t_ack is the driver time of the tick that decided it (never behind what
        # was acknowledged): the heartbeat's own value at the moment of sending depends on
        # whether the previous command's reply came back yet, so two runs of a seed differed.
        outputs.ack_time = lambda: runtime.t
        self.ack = HeldAck(self.heartbeat, outputs.inflight_floor)
        outputs.on_settled = self.ack.release
        # One ordered subscription for the streams: the sim publishes a batch's samples before
        # the clock tick that covers them, and separate subscribers would race on threads.
        routes: dict[str, Any] = {self.keys.ft(s): (WrenchBatch, self._wrench_handler(s)) for s in runtime.sensors}
        routes.update({self.keys.arm_state(a): (ArmState, self._arm_handler(a)) for a in runtime.links})
        if simulated:
            routes[self.keys.sim_clock] = (SimClock, self._on_sim_clock)
            routes[self.keys.sim_truth] = (GroundTruth, self._on_truth_msg)
        self._subs = [subscribe_ordered(session, self.keys.prefix + "/**", routes)]
        self._tare_clients = {s: CommandClient(session, self.keys.ft_cmd(s), timeout=5.0) for s in runtime.sensors}
        self.driver_key = self.keys.alive_driver(spec.hardware.driver)
        self._driver = LivelinessWatcher(session, self.driver_key, self._on_liveliness)
        # who sent a command (the ACL-authenticated ctl/cmd/<role>/<name> key when the cell is
        # secure), may they, not too often, and an audit event for each (controller.security.gate)
        self.gate = CommandGate(runtime.on_command, runtime.emit, runtime.lock)
        self._commands = AuditedCommandServer(session, self.keys, (ControllerCommand, TeachCommand), self.gate,
                                              secure=spec.bus.security is not None,
                                              clock=lambda: runtime.t)
        self._token = declare_token(session, self.keys.alive_controller)
        self.heartbeat.start()

    def close(self) -> None:
        """Undeclare inputs first, then (under the runtime's lock, so no input is half-way
        through) the outputs: a Zenoh object must not be used by two threads while it is
        undeclared."""
        with self.runtime.lock:
            self._closing = True  # no input handler acknowledges (beats) from here on
        self.heartbeat.close()
        for sub in self._subs:
            sub.close()
        self._commands.close()
        self._driver.close()
        with self.runtime.lock:
            self._token.undeclare()
            for c in self._tare_clients.values():
                c.close()
            self.outputs.close()

    # -- services the cycle sequencer uses ---------------------------------------------------

    def wait_for_driver(self, timeout: float) -> bool:
        """Whether the cell's driver is on the bus (its liveliness token), waiting up to
        ``timeout`` s."""
        return self._driver.wait(self.driver_key, alive=True, timeout=timeout)

    def tare(self) -> None:
        """Zero every F/T sensor (a failed tare is logged; the cycle goes on)."""
        for s, client in self._tare_clients.items():
            try:
                client.call(FtTare(id=0, duration_s=0.02))
            except BusError as exc:
                log.warning("tare of %s failed: %s", s, exc)

    def restart_epoch(self, t: float) -> None:
        """The driver clock restarts at ``t``: acknowledge from ``t`` (call under the
        runtime's lock, before asking a simulator for the reset, so a heartbeat still carrying
        the old epoch's time cannot let the reset sim run that far ahead)."""
        self.epoch.restart(t)
        self._clock = None
        self.ack.restart(t)
        self.heartbeat.restart(t)
        self.heartbeat.beat()

    def begin_epoch(self, step: int | None) -> None:
        """The reset's reply came: its epoch began after physics ``step`` (``ResetDone.step``);
        the clock ticks held since :meth:`restart_epoch` that are of it are processed now
        (call under the runtime's lock)."""
        for tick in self.epoch.begin(step):
            self._tick(tick)

    def hold_at(self, t: float) -> None:
        """Acknowledge nothing past driver time ``t`` until :meth:`release_hold` (call under
        the runtime's lock)."""
        self.ack.hold(t)

    def release_hold(self) -> None:
        """Acknowledge what :meth:`hold_at` held back (call under the runtime's lock)."""
        self.ack.unhold()
        self.heartbeat.beat()

    def wait_held(self, timeout: float) -> bool:
        """Wait until a lock-stepped driver stands where :meth:`hold_at` stops it (its clock at
        the hold plus its lookahead, processed): from there what happens next is the same every
        run, whatever the wall-clock timing. True at once without a hold or lock-step."""
        deadline = time.monotonic() + timeout
        while True:
            with self.runtime.lock:
                ceiling, clock = self.ack.ceiling, self._clock
                if ceiling is None or clock is None or not clock.lockstep:
                    return True
                if self.runtime.t >= ceiling + clock.lookahead_s - 1e-9:
                    return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.002)

    def acknowledge(self, t: float) -> None:
        """Everything up to driver time ``t`` is processed (call under the runtime's lock)."""
        self.epoch.seen = max(self.epoch.seen or 0.0, t)
        self.ack.processed(t)
        self.heartbeat.beat()

    # -- inputs (Zenoh threads) ----------------------------------------------------------------

    def _wrench_handler(self, sensor: str) -> Callable[[str, WrenchBatch], None]:
        rt = self.runtime

        def on_batch(_key: str, msg: WrenchBatch) -> None:
            # without a sim clock the F/T samples are the clock
            if self.epoch.fresh(float(msg.t[-1]), advance=not self.simulated):
                rt.on_wrench(sensor, msg.t, msg.wrench, msg.seq)
            else:
                rt.on_batch_seq(sensor, msg.seq)  # counted, so no gap is taken for a loss
        return on_batch

    def _arm_handler(self, arm: str) -> Callable[[str, ArmState], None]:
        rt = self.runtime

        def on_state(_key: str, msg: ArmState) -> None:
            rt.on_arm_state(arm, msg)
        return on_state

    def _on_sim_clock(self, _key: str, msg: SimClock) -> None:
        # checked, processed and acknowledged under the lock, so that a reset (which restarts
        # the acknowledgement under the same lock) never sees an old epoch's time acknowledged
        with self.runtime.lock:
            if self._closing or self.epoch.hold(msg) or not self.epoch.tick_fresh(msg):
                return
            self._tick(msg)

    def _tick(self, msg: SimClock) -> None:
        self.epoch.live.set()
        self._clock = msg
        self.runtime.on_clock(float(msg.t))
        self.ack.processed(float(msg.t))

    def _on_truth_msg(self, _key: str, msg: GroundTruth) -> None:
        if self.epoch.fresh(float(msg.t)) and self._on_truth is not None:
            self._on_truth(msg)

    def _on_liveliness(self, key: str, alive: bool) -> None:
        self.runtime.emit("log", "liveliness", {"key": key, "alive": alive})
        if not alive and key == self.driver_key:
            self.runtime.on_driver_lost(self.runtime.spec.hardware.driver)
