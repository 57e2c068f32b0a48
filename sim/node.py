"""The simulated cell on the Zenoh bus: a driver speaking ``docs/protocol.md`` through ``bus``.

Threads: the main thread owns pybullet and steps the world (:meth:`SimNode.run`); Zenoh
callbacks validate requests and hand them to the main thread. Every arm command is fully
validated in the callback (a refused command changes nothing) and then applied by the main
thread at a batch boundary:

* in lock-step (a controller's token is present, not ``--realtime``) at sim time
  ``t_ack + lookahead`` as known when the command arrived - the earliest time the sim may
  reach - so the same controller behaviour gives the same trajectory whatever the wall-clock
  timing; the watchdog is fed with the heartbeats' ``t_ack`` and the commands' apply times;
* otherwise at the next batch boundary, with the watchdog on sim time (or wall time with
  ``--realtime``).
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from bus import qos
from bus.errors import CommandRejected
from bus.keys import CellKeys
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
    Intrinsics,
    Part,
    ResetDone,
    ResetRequest,
    SensorInfo,
    SimClock,
    Stop,
    WrenchBatch,
)
from bus.pubsub import Publisher, subscribe
from bus.rpc import CommandServer
from sim.arm import FINGER_OPEN, MAX_STIFFNESS, TCP_IN_FLANGE, Guard, PandaArm
from sim.config import CellConfig
from sim.injection import CycleErrors, resolve
from sim.rotations import qnormalize
from sim.world import CellWorld

log = logging.getLogger(__name__)

DRIVER = "sim"
DAMPING_MAX = (2000.0, 2000.0, 2000.0, 100.0, 100.0, 100.0)
WORKSPACE_REACH = 0.855  # m from the arm's shoulder the TCP may be sent to
TRUTH_EVERY_S = 0.01  # ground truth at 100 Hz
REQUEST_TIMEOUT_S = 30.0
JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
SPOKEN = (
    "arm.impedance", "arm.guarded_move", "arm.stop", "arm.gripper", "arm.state", "ft.wrench",
    "ft.tare", "camera.request", "camera.snapshot", "hw.info_request", "hw.info", "ack",
    "error", "heartbeat", "sim.clock", "sim.truth", "sim.injection", "sim.inject",
    "sim.reset", "sim.reset_done",
)


@dataclass(order=True)
class _Action:
    """Work for the main thread: applied once sim time reaches ``t`` (arrival order kept)."""

    t: float
    seq: int
    fn: Callable[[], Any] = field(compare=False)
    future: Future | None = field(default=None, compare=False)
    immediate: bool = field(default=False, compare=False)


class SimNode:
    """Runs a :class:`CellWorld` as the cell's driver on a Zenoh session."""

    def __init__(self, world: CellWorld, session: zenoh.Session, cell_id: str, *,
                 realtime: bool = False, lookahead_s: float = LOOKAHEAD_S) -> None:
        self.world = world
        self.cell: CellConfig = world.cell
        self.session = session
        self.keys = CellKeys(cell_id)
        self.realtime = realtime
        self.dt = world.dt
        self.batch = self.cell.sim.sensor_batch
        self.state_every = max(1, round(1.0 / (self.cell.sim.state_rate * self.dt)))
        self.truth_every = max(1, round(TRUTH_EVERY_S / self.dt))
        self.gate = LockstepGate(lookahead_s, realtime=realtime)
        self.watchdog = Watchdog(WATCHDOG_S)
        self._wd_armed = False  # a command was applied since the last hold
        self._lock = threading.Lock()
        self._actions: list[_Action] = []
        self._seq = 0
        self._wake = threading.Event()
        self.stopping = threading.Event()
        self.cycle = 0
        self.pending_injection: CycleErrors | None = None
        self.total_steps = 0
        self._pub_seq: dict[str, int] = {}
        self._inj_cache: tuple[CycleErrors, Injection] | None = None
        self._declare()

    # ------------------------------------------------------------------ bus set-up
    def _declare(self) -> None:
        s, k, c = self.session, self.keys, self.cell
        # Not real time: block rather than drop, so two runs of one seed see the same samples,
        # and batch (not express): an express put costs ~30 us of this thread's time, a batched
        # one ~1 us. The express sim.clock put that ends every step batch flushes the samples
        # before it, in order, so lock-step loses nothing but the per-sample sends.
        sq = qos.STREAM if self.realtime else {**qos.STREAM_LOCKSTEP, "express": False}
        self.ft_pubs = {x.name: Publisher(s, k.ft(x.name), WrenchBatch, qos_profile=sq) for x in c.sensors}
        self.state_pubs = {a.name: Publisher(s, k.arm_state(a.name), ArmState, qos_profile=sq) for a in c.arms}
        self.truth_pub = Publisher(s, k.sim_truth, GroundTruth, qos_profile=sq)
        self.clock_pub = Publisher(s, k.sim_clock, SimClock, qos_profile=qos.CLOCK)
        now = lambda: self.world.time  # noqa: E731 - the Ack clock is the sim clock
        self.servers = [
            CommandServer(s, k.arm_cmd(a.name), ARM_COMMANDS, self._arm_handler(a.name), clock=now)
            for a in c.arms
        ]
        self.servers += [
            CommandServer(s, k.ft_cmd(x.name), (FtTare,), self._tare_handler(x.name), clock=now)
            for x in c.sensors
        ]
        self.servers.append(CommandServer(s, k.camera(c.camera.name), (CameraRequest,), self._on_camera, clock=now))
        self.servers.append(CommandServer(s, k.hw_info(DRIVER), (InfoRequest,), self._on_info, clock=now))
        self.servers.append(CommandServer(s, k.sim_inject, (InjectRequest,), self._on_inject, clock=now))
        self.servers.append(CommandServer(s, k.sim_reset, (ResetRequest,), self._on_reset, clock=now))
        self.hb_sub = subscribe(s, k.ctl_heartbeat, Heartbeat, self._on_heartbeat)
        self.ctl_watch = LivelinessWatcher(s, k.alive_controller, self._on_controller)
        self.token = declare_token(s, k.alive_driver(DRIVER))

    def close(self) -> None:
        """Withdraw the token first (the controller sees the driver go), then everything else."""
        for closer in (self.token.undeclare, self.ctl_watch.close, self.hb_sub.close,
                       *(srv.close for srv in self.servers),
                       *(p.close for p in (*self.ft_pubs.values(), *self.state_pubs.values(), self.truth_pub, self.clock_pub))):
            try:
                closer()
            except Exception:  # closing a half-dead session must not hide the real exit reason
                log.debug("close failed", exc_info=True)

    # ------------------------------------------------------------------ time helpers
    def _wd_now(self) -> float:
        return time.monotonic() if self.realtime else self.world.time

    def _schedule(self, fn: Callable[[], Any], *, immediate: bool = False, wait: bool = False) -> Any:
        """Queue ``fn`` for the main thread; ``wait``: block for its result (requests)."""
        limit = self.gate.limit()
        fut: Future | None = Future() if wait else None
        with self._lock:
            self._seq += 1
            t = -math.inf if immediate or limit is None else limit
            self._actions.append(_Action(t, self._seq, fn, fut, immediate))
        self._wake.set()
        if fut is None:
            return None
        try:
            return fut.result(timeout=REQUEST_TIMEOUT_S)
        except TimeoutError:
            raise CommandRejected("the sim did not get to it in time", code="busy") from None

    def _run_due(self) -> None:
        """Apply every queued action whose time has come (the main thread)."""
        now = self.world.time + 1e-9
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

    # ------------------------------------------------------------------ arm commands
    def _arm_handler(self, name: str) -> Callable[[Any], Any]:
        arm_cfg = self.cell.arm(name)
        wrist = next((s.name for s in self.cell.sensors if s.arm == name), None)
        shoulder = np.array(arm_cfg.base_position) + np.array([0.0, 0.0, 0.333])

        def check_pose(pose: tuple[float, ...], what: str) -> None:
            p = np.array(pose[:3])
            phys = np.array(self.world.arms[name].to_physical(tuple(p)))
            if np.linalg.norm(phys - shoulder) > WORKSPACE_REACH:
                raise CommandRejected(f"{what}: position {p.round(3).tolist()} out of the arm's reach ({WORKSPACE_REACH} m from its shoulder)")
            if phys[2] < arm_cfg.base_position[2] + 0.01:
                raise CommandRejected(f"{what}: position {p.round(3).tolist()} below the table")

        def check_gains(stiffness: tuple[float, ...] | None, damping: tuple[float, ...] | None) -> None:
            for i, (k, m) in enumerate(zip(stiffness or (), MAX_STIFFNESS, strict=False)):
                if k > m:
                    raise CommandRejected(f"stiffness[{i}]: {k} above this arm's limit {m}")
            for i, (d, m) in enumerate(zip(damping or (), DAMPING_MAX, strict=False)):
                if d > m:
                    raise CommandRejected(f"damping[{i}]: {d} above this arm's limit {m}")

        def handle(cmd: Any) -> None:
            arm: PandaArm = self.world.arms[name]
            if isinstance(cmd, ImpedanceTarget):
                check_pose(cmd.pose, "pose")
                check_gains(cmd.stiffness, cmd.damping)
                pos, orn = tuple(cmd.pose[:3]), qnormalize(cmd.pose[3:])

                def apply() -> None:
                    arm.set_gains(cmd.stiffness, cmd.damping)
                    arm.move_to(pos, orn, self.world.time, cmd.id, duration=cmd.ramp_s)
                    self._note_primitive(cmd.primitive)
            elif isinstance(cmd, GuardedMove):
                check_gains(cmd.stiffness, cmd.damping)
                lin = math.sqrt(sum(v * v for v in cmd.twist[:3]))
                ang = math.sqrt(sum(v * v for v in cmd.twist[3:]))
                if lin > arm.max_speed:
                    raise CommandRejected(f"twist: linear speed {lin:.3g} m/s above this arm's {arm.max_speed} m/s")
                if ang > arm.max_ang:
                    raise CommandRejected(f"twist: angular speed {ang:.3g} rad/s above this arm's {arm.max_ang:.3g} rad/s")
                sensor = cmd.sensor or wrist
                if sensor is None or sensor not in self.world.sensors:
                    raise CommandRejected(f"sensor: no F/T sensor {cmd.sensor!r} (have {', '.join(self.world.sensors)})")
                guard = Guard(sensor, fmax=cmd.f_limit) if cmd.guard == "max" else Guard(sensor, fmin=cmd.f_limit)

                def apply() -> None:
                    if cmd.stiffness is not None or cmd.damping is not None:
                        arm.set_gains(cmd.stiffness or arm.Kl, cmd.damping)
                    arm.move_velocity(cmd.twist, self.world.time, cmd.id, cmd.timeout_s, guard,
                                      cmd.max_distance_m, self.world.sensors[sensor].last_force_norm())
                    self._note_primitive(cmd.primitive)
            elif isinstance(cmd, Stop):
                def apply() -> None:
                    arm.hold_here("stopped", cmd.id)
            elif isinstance(cmd, Gripper):
                if cmd.action == "open" and cmd.width_m is not None and cmd.width_m > 2 * FINGER_OPEN:
                    raise CommandRejected(f"width_m: {cmd.width_m} above the gripper's {2 * FINGER_OPEN} m")

                def apply() -> None:
                    self.world.gripper(name, close=cmd.action == "close")
                    if cmd.action == "open" and cmd.width_m is not None:
                        arm.set_fingers(cmd.width_m)
            else:  # pragma: no cover - CommandServer only passes ARM_COMMANDS
                raise CommandRejected(f"{cmd.TYPE}: not an arm command", code="unsupported")

            def applied() -> None:
                apply()
                self.watchdog.feed(self._wd_now())
                self._wd_armed = True

            self._schedule(applied)

        return handle

    def _note_primitive(self, primitive: str | None) -> None:
        if primitive is not None:
            self.world.primitive = primitive

    # ------------------------------------------------------------------ other requests
    def _tare_handler(self, name: str) -> Callable[[Any], Any]:
        def handle(cmd: FtTare) -> dict:
            n = max(1, round(cmd.duration_s / self.dt))

            def apply() -> dict:
                mean = self._recent_mean(name, n)
                self.world.sensors[name].retare(mean)
                return {"samples": n}

            return self._schedule(apply, immediate=True, wait=True)

        return handle

    def _recent_mean(self, name: str, n: int) -> np.ndarray:
        """Mean of the last ``n`` published samples of sensor ``name`` (zeros if none yet)."""
        rows: list[np.ndarray] = []
        have = 0
        for batch in reversed(self._history[name]):
            rows.append(batch)
            have += len(batch)
            if have >= n:
                break
        if not rows:
            return np.zeros(6)
        return np.vstack(rows[::-1])[-n:].mean(axis=0)

    def _on_camera(self, cmd: CameraRequest) -> CameraSnapshot:
        def apply() -> CameraSnapshot:
            snap = self.world.snapshot()
            cam = self.world.camera
            cfg = self.cell.camera
            return CameraSnapshot(
                t=self.world.time,
                intrinsics=Intrinsics(width=cfg.width, height=cfg.height, fx=snap.fx, fy=snap.fy, cx=snap.cx, cy=snap.cy),
                pose=cam.optical_pose(),
                parts=tuple(Part(id=i, name=n) for i, n in sorted(snap.names.items())),
                rgb=snap.rgb,
                masks=snap.labels,
                depth=snap.depth if cmd.depth else None,
            )

        return self._schedule(apply, immediate=True, wait=True)

    def _on_info(self, cmd: InfoRequest) -> DriverInfo:
        return self.info()

    def info(self) -> DriverInfo:
        """What this driver serves (``hw.info``)."""
        c = self.cell
        arms = []
        for a in c.arms:
            arm = self.world.arms[a.name]
            arms.append(ArmInfo(
                name=a.name, joints=JOINTS,
                wrist_sensor=next((s.name for s in c.sensors if s.arm == a.name), None),
                tcp_in_flange=TCP_IN_FLANGE, stiffness_max=MAX_STIFFNESS, damping_max=DAMPING_MAX,
                speed_max_mps=arm.max_speed, angular_speed_max=arm.max_ang,
                gripper_width_max_m=2 * FINGER_OPEN, state_rate_hz=1.0 / (self.state_every * self.dt),
            ))
        sensors = []
        for s in c.sensors:
            if s.arm is None:
                p = c.sim.hole_part.position
                sensors.append(SensorInfo(name=s.name, attached_to="fixture", frame="world", origin=tuple(p),
                                          rate_hz=1.0 / self.dt, batch=self.batch))
            else:
                sensors.append(SensorInfo(name=s.name, attached_to=s.arm, frame="tcp", origin=(0.0, 0.0, -TCP_IN_FLANGE[2]),
                                          rate_hz=1.0 / self.dt, batch=self.batch))
        cams = (CameraInfo(name=c.camera.name, width=c.camera.width, height=c.camera.height),)
        return DriverInfo(driver=DRIVER, kind="sim", protocol=1, watchdog_s=WATCHDOG_S, arms=tuple(arms),
                          sensors=tuple(sensors), cameras=cams, messages=dict.fromkeys(SPOKEN, 1))

    def _injection(self, e: CycleErrors) -> Injection:
        return Injection(**e.injection_fields())

    def _on_inject(self, cmd: InjectRequest) -> Injection:
        overrides = {
            k: getattr(cmd, k)
            for k in ("hole_offset_m", "grasp_offset_m", "grasp_angle_offset_rad", "bad_part", "friction", "clearance_m", "sensor_bias")
            if getattr(cmd, k) is not None
        }
        seed = self._next_seed() if cmd.seed is None else cmd.seed
        try:
            errors = resolve(self.cell, self.world.errors_spec, seed, overrides)
        except (ValueError, TypeError) as exc:
            raise CommandRejected(str(exc)) from None
        with self._lock:
            self.pending_injection = errors
        return self._injection(errors)

    def _next_seed(self) -> int:
        return (self.cell.sim.seed + self.cycle + 1) % 2**63

    def _on_reset(self, cmd: ResetRequest) -> ResetDone:
        def apply() -> ResetDone:
            with self._lock:
                pending, self.pending_injection = self.pending_injection, None
            if pending is not None and cmd.seed is not None and cmd.seed != pending.seed:
                pending = None  # an explicit other seed wins over a stale injection
            seed = cmd.seed if cmd.seed is not None else (pending.seed if pending else self._next_seed())
            errors = self.world.reset(seed, pending)
            self.cycle += 1
            self._after_reset()
            return ResetDone(id=cmd.id, t=self.world.time, cycle=self.cycle, injection=self._injection(errors))

        return self._schedule(apply, immediate=True, wait=True)

    def _after_reset(self) -> None:
        self.gate.restart(self.world.time)
        self.watchdog.reset()
        self._wd_armed = False
        self._reset_history()
        with self._lock:
            # commands for the old cycle die with it
            self._actions = [a for a in self._actions if a.immediate]

    def _on_heartbeat(self, _key: str, hb: Heartbeat) -> None:
        if not self.gate.on_heartbeat(hb):
            return  # stale: sent before a reset, acknowledging the old cycle's time
        if self.realtime:
            self.watchdog.feed(time.monotonic())
        elif self.gate.active:
            self.watchdog.feed(hb.t_ack)
        else:
            self.watchdog.feed(self.world.time)
        self._wake.set()

    def _on_controller(self, _key: str, alive: bool) -> None:
        self.gate.controller_present(alive, self.world.time)
        self._wake.set()

    # ------------------------------------------------------------------ the loop
    def _reset_history(self) -> None:
        # ft.tare may average up to 5 s: keep that many batches (appending is O(1))
        n = max(1, round(5.0 / (self.dt * self.batch))) + 1
        self._history = {s: deque(maxlen=n) for s in self.world.sensors}

    def _next_seq(self, key: str) -> int:
        v = self._pub_seq.get(key, 0) + 1
        self._pub_seq[key] = v
        return v % 2**32

    def _arm_state(self, name: str, arm: PandaArm) -> ArmState:
        pos, orn = arm.reported_pose()
        spp, spo = arm.reported_setpoint()
        return ArmState(
            t=self.world.time, seq=self._next_seq("state/" + name), cmd_id=arm.motion.command_id,
            status=arm.motion.status, gripper=self.world.gripper_status(name),
            pose=(*pos, *orn), twist=tuple(arm.vel), target=(*spp, *spo),
            gripper_width=min(1.0, max(0.0, arm.gripper_width())),
            q=tuple(arm.q9[:7]), dq=tuple(arm.dq9[:7]), tau=tuple(arm.tau),
        )

    def _check_watchdog(self) -> None:
        if self._wd_armed and self.watchdog.expired(self._wd_now()):
            for arm in self.world.arms.values():
                arm.hold_here("watchdog")
            self._wd_armed = False

    def step_batch(self) -> None:
        """Step one batch of physics and publish what it produced, the clock last."""
        w = self.world
        self._run_due()
        self._check_watchdog()
        states: list[tuple[str, ArmState]] = []
        truth: GroundTruth | None = None
        for _ in range(self.batch):
            w.step()
            self.total_steps += 1
            if w.steps % self.state_every == 0:
                states.extend((n, self._arm_state(n, a)) for n, a in w.arms.items())
            if w.steps % self.truth_every == 0:
                truth = self._truth()
        for name, t0, samples in w.ft_out:
            self._history[name].append(samples)
            t = t0 + self.dt * np.arange(len(samples))
            # read-only, contiguous: the message takes them as they are instead of copying
            t.setflags(write=False)
            samples.setflags(write=False)
            self.ft_pubs[name].put(WrenchBatch(seq=self._next_seq("ft/" + name), t=t, wrench=samples))
        w.ft_out.clear()
        for name, st in states:
            self.state_pubs[name].put(st)
        if truth is not None:
            self.truth_pub.put(truth)
        self.clock_pub.put(SimClock(t=w.time, step=self.total_steps, dt=self.dt, lookahead_s=self.gate.lookahead_s,
                                    realtime=self.realtime, lockstep=self.gate.active))

    def _truth(self) -> GroundTruth:
        tr = self.world.truth(detail=False)
        if self._inj_cache is None or self._inj_cache[0] is not self.world.errors:
            self._inj_cache = (self.world.errors, self._injection(self.world.errors))
        return GroundTruth(
            t=tr["t"], cycle=self.cycle, injection=self._inj_cache[1],
            insertion_depth_m=tr["insertion_depth_m"], inserted=tr["inserted"], contact=tr["contact"],
            primitive=tr["primitive"], peg_pose=tr["peg_pose"], hole_pose=tr["hole_pose"],
        )

    def run(self, parent_pid: int | None = None) -> None:
        """Step and publish until :attr:`stopping` is set (or the parent process dies)."""
        self._reset_history()
        wall0, sim0 = time.monotonic(), self.world.time
        while not self.stopping.is_set():
            if parent_pid is not None and os.getppid() != parent_pid:
                log.warning("parent process gone: exiting")
                break
            self._run_due()
            t_next = self.world.time + self.batch * self.dt
            if self.realtime:
                ahead = (self.world.time - sim0) - (time.monotonic() - wall0)
                if ahead > 0:
                    self._wake.wait(min(ahead, 0.05))
                    self._wake.clear()
                    continue
                if ahead < -0.5:  # fell behind (e.g. a long reset): do not race to catch up
                    wall0, sim0 = time.monotonic(), self.world.time
            elif not self.gate.wait_for(t_next, timeout=0.02):
                continue  # waiting for the controller; keep serving requests
            self.step_batch()
            if self.world.steps == 0:  # a reset happened inside the batch's requests
                wall0, sim0 = time.monotonic(), self.world.time
