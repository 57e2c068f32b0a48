"""The simulated cell on the Zenoh bus: a :class:`~bus.driver.DriverNode` over a pybullet world.

The protocol wiring (queryables, publishers, liveliness, watchdog, lock-step, versions) is
:mod:`bus.driver`'s; this module holds the pybullet side only: what the arms accept (reach,
gains, speeds, sensors), how a command moves the world, the sim-only keys (``sim/reset``,
``sim/inject``, ``sim/truth``, ``sim/clock``) and the step batch.

Threads (the :class:`~bus.driver.DriverNode` contract): the main thread owns pybullet and
steps the world (:meth:`SimNode.run`); Zenoh callbacks validate requests and hand them to the
main thread. Every arm command is fully validated in the callback (a refused command changes
nothing) and then applied by the main thread at a batch boundary:

* in lock-step (a controller's token is present, not ``--realtime``) at sim time
  ``t_ack + lookahead`` as known when the command arrived - the earliest time the sim may
  reach - so the same controller behaviour gives the same trajectory whatever the wall-clock
  timing; the watchdog is fed with the heartbeats' ``t_ack`` and the commands' apply times;
* otherwise at the next batch boundary, with the watchdog on sim time (or wall time with
  ``--realtime``).
"""

from __future__ import annotations

import json
import logging
import math
from collections import deque
from collections.abc import Callable

import numpy as np
import zenoh

from bus.driver import DriverNode
from bus.errors import CommandRejected
from bus.lockstep import LOOKAHEAD_S
from bus.messages import (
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
    ImpedanceTarget,
    Injection,
    InjectRequest,
    Intrinsics,
    Part,
    ResetDone,
    ResetRequest,
    SensorInfo,
    Stop,
)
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
JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


class SimNode(DriverNode):
    """Runs a :class:`CellWorld` as the cell's driver on a Zenoh session."""

    def __init__(self, world: CellWorld, session: zenoh.Session, cell_id: str, *,
                 realtime: bool = False, lookahead_s: float = LOOKAHEAD_S) -> None:
        self.world = world
        self.cell: CellConfig = world.cell
        self.dt = world.dt
        self.batch = self.cell.sim.sensor_batch
        self.state_every = max(1, round(1.0 / (self.cell.sim.state_rate * self.dt)))
        self.truth_every = max(1, round(TRUTH_EVERY_S / self.dt))
        self.cycle = 0
        self.pending_injection: CycleErrors | None = None
        self.total_steps = 0
        self._inj_cache: tuple[CycleErrors, Injection] | None = None
        self._checks = {a.name: self._arm_checks(a.name) for a in self.cell.arms}
        self._reset_history()
        super().__init__(session, cell_id, driver=DRIVER, realtime=realtime, lookahead_s=lookahead_s,
                         batch_s=self.batch * self.dt)

    def clock(self) -> float:
        """Sim time (s since start or since the last reset)."""
        return self.world.time

    # ------------------------------------------------------------------ what the sim serves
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
        return self.driver_info(kind="sim", arms=tuple(arms), sensors=tuple(sensors), cameras=cams)

    # ------------------------------------------------------------------ arm commands
    def _arm_checks(self, name: str) -> tuple[Callable[..., None], Callable[..., None], str | None]:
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

        return check_pose, check_gains, wrist

    def on_impedance(self, arm: str, cmd: ImpedanceTarget) -> Callable[[], None]:
        """Reach and gains checked here; the ramp starts at the apply time."""
        check_pose, check_gains, _ = self._checks[arm]
        check_pose(cmd.pose, "pose")
        check_gains(cmd.stiffness, cmd.damping)
        a: PandaArm = self.world.arms[arm]
        pos, orn = tuple(cmd.pose[:3]), qnormalize(cmd.pose[3:])

        def apply() -> None:
            a.set_gains(cmd.stiffness, cmd.damping)
            a.move_to(pos, orn, self.world.time, cmd.id, duration=cmd.ramp_s)
            self._note_primitive(cmd.primitive)

        return apply

    def on_guarded(self, arm: str, cmd: GuardedMove) -> Callable[[], None]:
        """Gains, speeds and the guarded sensor checked here; the guard runs every physics step."""
        _, check_gains, wrist = self._checks[arm]
        a: PandaArm = self.world.arms[arm]
        check_gains(cmd.stiffness, cmd.damping)
        lin = math.sqrt(sum(v * v for v in cmd.twist[:3]))
        ang = math.sqrt(sum(v * v for v in cmd.twist[3:]))
        if lin > a.max_speed:
            raise CommandRejected(f"twist: linear speed {lin:.3g} m/s above this arm's {a.max_speed} m/s")
        if ang > a.max_ang:
            raise CommandRejected(f"twist: angular speed {ang:.3g} rad/s above this arm's {a.max_ang:.3g} rad/s")
        sensor = cmd.sensor or wrist
        if sensor is None or sensor not in self.world.sensors:
            raise CommandRejected(f"sensor: no F/T sensor {cmd.sensor!r} (have {', '.join(self.world.sensors)})")
        guard = Guard(sensor, fmax=cmd.f_limit) if cmd.guard == "max" else Guard(sensor, fmin=cmd.f_limit)

        def apply() -> None:
            if cmd.stiffness is not None or cmd.damping is not None:
                a.set_gains(cmd.stiffness or a.Kl, cmd.damping)
            a.move_velocity(cmd.twist, self.world.time, cmd.id, cmd.timeout_s, guard,
                            cmd.max_distance_m, self.world.sensors[sensor].last_force_norm())
            self._note_primitive(cmd.primitive)

        return apply

    def on_stop(self, arm: str, cmd: Stop) -> Callable[[], None]:
        """Hold the measured pose."""
        a: PandaArm = self.world.arms[arm]
        return lambda: a.hold_here("stopped", cmd.id)

    def on_gripper(self, arm: str, cmd: Gripper) -> Callable[[], None]:
        """Open (to a width) or close the fingers."""
        if cmd.action == "open" and cmd.width_m is not None and cmd.width_m > 2 * FINGER_OPEN:
            raise CommandRejected(f"width_m: {cmd.width_m} above the gripper's {2 * FINGER_OPEN} m")
        a: PandaArm = self.world.arms[arm]

        def apply() -> None:
            self.world.gripper(arm, close=cmd.action == "close")
            if cmd.action == "open" and cmd.width_m is not None:
                a.set_fingers(cmd.width_m)

        return apply

    def on_watchdog(self) -> None:
        """Every arm holds where it is."""
        for arm in self.world.arms.values():
            arm.hold_here("watchdog")

    def _note_primitive(self, primitive: str | None) -> None:
        if primitive is not None:
            self.world.primitive = primitive

    # ------------------------------------------------------------------ other requests
    def on_tare(self, sensor: str, cmd: FtTare) -> Callable[[], dict]:
        """Average the last ``duration_s`` of published samples and subtract that from now on."""
        n = max(1, round(cmd.duration_s / self.dt))

        def apply() -> dict:
            self.world.sensors[sensor].retare(self._recent_mean(sensor, n))
            return {"samples": n}

        return apply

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

    def on_camera(self, camera: str, cmd: CameraRequest) -> Callable[[], CameraSnapshot]:
        """Render the camera (RGB, instance masks, optionally depth)."""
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

        return apply

    def _injection(self, e: CycleErrors) -> Injection:
        return Injection(**e.injection_fields())

    def on_inject(self, cmd: InjectRequest) -> Injection:
        """Resolve the next reset's injection from its seed and overrides."""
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

    def on_reset(self, cmd: ResetRequest) -> Callable[[], ResetDone]:
        """A new cycle: the pending injection (or one drawn from ``seed``), sim time from 0."""
        def apply() -> ResetDone:
            with self._lock:
                pending, self.pending_injection = self.pending_injection, None
            if pending is not None and cmd.seed is not None and cmd.seed != pending.seed:
                pending = None  # an explicit other seed wins over a stale injection
            seed = cmd.seed if cmd.seed is not None else (pending.seed if pending else self._next_seed())
            errors = self.world.reset(seed, pending)
            self.cycle += 1
            if errors.draw is not None:  # the profile's draws beyond the injection's fields, in sim.log
                log.info("cycle %d profile draw: %s", self.cycle, json.dumps(errors.draw.to_dict()))
            self._reset_history()
            return ResetDone(id=cmd.id, t=self.world.time, cycle=self.cycle, injection=self._injection(errors),
                             step=self.total_steps)

        return apply

    # ------------------------------------------------------------------ the loop
    def _reset_history(self) -> None:
        # ft.tare may average up to 5 s: keep that many batches (appending is O(1))
        n = max(1, round(5.0 / (self.dt * self.batch))) + 1
        self._history = {s: deque(maxlen=n) for s in self.world.sensors}

    def _arm_state(self, name: str, arm: PandaArm) -> ArmState:
        pos, orn = arm.reported_pose()
        spp, spo = arm.reported_setpoint()
        return self.arm_state(
            name, t=self.world.time, cmd_id=arm.motion.command_id,
            status=arm.motion.status, gripper=self.world.gripper_status(name),
            pose=(*pos, *orn), twist=tuple(arm.vel), target=(*spp, *spo),
            gripper_width=min(1.0, max(0.0, arm.gripper_width())),
            q=tuple(arm.q9[:7]), dq=tuple(arm.dq9[:7]), tau=tuple(arm.tau),
        )

    def step_batch(self) -> None:
        """Apply what is due, then step one batch of physics and publish it (the bench's entry)."""
        self.run_due()
        self.check_watchdog()
        self.step()

    def step(self) -> None:
        """Step one batch of physics and publish what it produced, the clock last."""
        w = self.world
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
            self.publish_wrench(name, t, samples)
        w.ft_out.clear()
        for name, st in states:
            self.publish_arm_state(name, st)
        if truth is not None:
            self.publish_truth(truth)
        self.publish_clock(w.time, self.total_steps, self.dt)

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
        super().run(parent_pid)
