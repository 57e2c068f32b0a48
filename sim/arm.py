"""A Franka Panda under Cartesian impedance control, stepped at the physics rate.

The control law needs no matrix inverse in the 1 kHz loop::

    tau = J^T (K (x_d - x) - D xdot + F_ff + F_payload) + g(q) + c(q, qdot) + N (K_n (q_0 - q) - D_n qdot)

``J`` is the Jacobian at the TCP, ``g + c`` comes from pybullet's inverse dynamics, and the
null-space projector ``N = I - J^T (J J^T + lambda I)^-1 J`` (a 6x6 solve) is refreshed every
``NULLSPACE_EVERY`` steps, because it changes slowly. Torques are clipped to the Panda's
limits; pybullet enforces the joint limits. Stiffness, damping and the feed-forward wrench
are in the world frame, rotations as rotation vectors.

The set-point never jumps: pose targets are followed along a smoothstep ramp whose duration
respects the speed limits, velocity commands are reached with bounded acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from sim.rotations import Quat, Vec, integrate, qangle, qconj, qmul, qrotate, rotation_error, slerp

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
ALL_JOINTS = ARM_JOINTS + FINGER_JOINTS
HAND_JOINT = 8  # fixed joint flange -> hand: the wrist F/T sensor
GRASP_LINK = 11  # panda_grasptarget: between the fingertips, 0.105 m from the flange
# The protocol's TCP frame has x along the finger motion axis, which is the hand's y axis:
# TCP = grasp link turned +90 degrees about z. Orientations here are all TCP orientations.
TCP_ROT: Quat = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
TCP_IN_FLANGE = (0.0, 0.0, 0.105, 0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8))  # hand -45 deg, then +90
TORQUE_LIMITS_L = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
FINGER_OPEN = 0.04
FINGER_FORCE = 20.0
NULLSPACE_EVERY = 10
NULLSPACE_STIFFNESS = 2.0  # Nm/rad towards the home posture, projected: no Cartesian effect
NULLSPACE_DAMPING = 0.5  # Nm s/rad
JOINT_DAMPING = 0.05  # Nm s/rad, unprojected: viscous joint friction as on the real arm
DEFAULT_STIFFNESS = (2000.0, 2000.0, 2000.0, 60.0, 60.0, 60.0)
MAX_STIFFNESS = (5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0)
EFFECTIVE_MASS = (2.0, 2.0, 2.0, 0.03, 0.03, 0.03)  # floor of the apparent mass used for damping
MAX_ACCEL = 1.0  # m/s^2 of the velocity set-point
MAX_ANG_ACCEL = 4.0  # rad/s^2
MAX_WRENCH_FF = (60.0, 60.0, 60.0, 5.0, 5.0, 5.0)


# IK start postures tried in order: hand down, hand forward (horizontal), hand forward low
HOME_SEEDS = (
    (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785),
    (0.0, -0.6, 0.0, -2.6, 0.0, 3.5, 0.785),
    (0.0, -0.3, 0.0, -2.0, 0.0, 3.2, 0.785),
    (0.0, 0.0, 0.0, -2.2, 0.0, 3.5, 0.785),
)


def critical_damping(stiffness: tuple[float, ...], mass: tuple[float, ...] = EFFECTIVE_MASS) -> tuple[float, ...]:
    """Damping for a damping ratio of 1 per axis with apparent masses ``mass``."""
    return tuple(2.0 * math.sqrt(k * m) for k, m in zip(stiffness, mass, strict=True))


@dataclass
class Guard:
    """Stop a velocity move when the force norm (eq. 6 of seed 002) crosses a limit.

    ``fmax`` is seed 002's move_max (stop when ``f >= fmax``), ``fmin`` its move_min (stop
    when ``f <= fmin``); checked on every 1 kHz sample as published (tared, noisy).
    """

    sensor: str
    fmax: float | None = None
    fmin: float | None = None

    def holds(self, f: float) -> bool:
        """Whether the stop condition holds for force magnitude ``f``."""
        return (self.fmax is not None and f >= self.fmax) or (self.fmin is not None and f <= self.fmin)


@dataclass
class Motion:
    """What the arm is doing; ``status`` uses the protocol's names (bus.messages.MOTION_STATUS)."""

    kind: str = "hold"  # hold | pose | velocity
    command_id: int = 0
    status: str = "holding"  # holding ramping guarded guard_hit guard_expired stopped watchdog
    started: float = 0.0


class PandaArm:
    """One Panda in a pybullet world, torque-controlled by a Cartesian impedance law.

    ``frame_offset`` is the error between the controller's belief and the world: targets
    are shifted by it before use and reported poses are shifted back, so a controller that
    aims at the nominal hole ends up ``frame_offset`` away from it (seed 000's target error).
    """

    def __init__(self, client: int, name: str, base_pos: Vec, base_yaw: float, tcp_offset: float,
                 timestep: float, max_speed: float, max_angular_speed: float) -> None:
        import pybullet_data

        self.c = client
        self.name = name
        self.dt = timestep
        self.max_speed = max_speed
        self.max_ang = max_angular_speed
        base_orn = pb.getQuaternionFromEuler((0, 0, base_yaw))
        self.body = pb.loadURDF(
            f"{pybullet_data.getDataPath()}/franka_panda/panda.urdf", base_pos, base_orn,
            useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client,
        )
        self.tcp_local = (0.0, 0.0, tcp_offset)
        # pybullet's calculateJacobian is expressed in the base frame: rotate it to the world
        cy, sy = math.cos(base_yaw), math.sin(base_yaw)
        rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        self._jac_rot = None if abs(base_yaw) < 1e-12 else np.kron(np.eye(2), rot)
        self._base_rot = None if abs(base_yaw) < 1e-12 else tuple(tuple(row) for row in rot.tolist())
        self.frame_offset: Vec = (0.0, 0.0, 0.0)
        self.q_home = np.zeros(7)
        self.zeros9 = [0.0] * 9
        self._null = np.eye(7)
        self._steps = 0
        self.payload_mass = 0.0
        self.payload_com: Vec = (0.0, 0.0, 0.0)  # in the grasp link frame
        # real / commanded stiffness and damping (a profile's draw): a real arm's impedance
        # is never exactly the commanded one
        self.gain_scale: tuple[float, float] = (1.0, 1.0)
        self.gravity = 9.81
        self.tau = [0.0] * 7
        self._null_tau = [0.0] * 7
        self.finger_target = FINGER_OPEN
        self.eff_mass = EFFECTIVE_MASS
        self.set_gains(DEFAULT_STIFFNESS, None)
        self.wrench_ff = (0.0,) * 6
        self.motion = Motion()
        # set-point state (world frame, physical)
        self.sp_pos: Vec = (0.0, 0.0, 0.0)
        self.sp_orn: Quat = (0.0, 0.0, 0.0, 1.0)
        self._ramp: tuple | None = None
        self._vel_cmd = (0.0,) * 6
        self._vel_cur = [0.0] * 6
        self._vel_deadline = math.inf
        self._vel_start: Vec = (0.0, 0.0, 0.0)
        self._vel_max_dist: float | None = None
        self.guard: Guard | None = None
        # cached per-step state
        self.q9 = [0.0] * 9
        self.dq9 = [0.0] * 9
        self.fingers = (0.0, 0.0)
        self.pos: Vec = (0.0, 0.0, 0.0)
        self.orn: Quat = (0.0, 0.0, 0.0, 1.0)
        self.link_pos: Vec = (0.0, 0.0, 0.0)
        self.link_orn: Quat = (0.0, 0.0, 0.0, 1.0)
        self.vel = (0.0,) * 6

    # ----------------------------------------------------------------- set-up
    def _solve_ik(self, pos: Vec, orn: Quat, rest: list[float], lower: list[float], upper: list[float]) -> float:
        """Damped least-squares IK from the posture ``rest``; returns the remaining error.

        Our own solver: pybullet's IK, like its Jacobian, assumes an unrotated base.
        """
        c, body = self.c, self.body
        for j, q in zip(ALL_JOINTS, rest, strict=True):
            pb.resetJointState(body, j, q, physicsClientId=c)
        lo, hi = np.array(lower[:7]) + 1e-3, np.array(upper[:7]) - 1e-3
        lam = 1e-2
        for _ in range(400):
            self.read(fk=True)
            eo = rotation_error(orn, self.orn)
            e = np.array([pos[0] - self.pos[0], pos[1] - self.pos[1], pos[2] - self.pos[2], *eo])
            if np.abs(e).max() < 1e-8:
                break
            if np.abs(e).max() < 1e-3:
                lam = 1e-6
            jt, jr = pb.calculateJacobian(body, GRASP_LINK, self.tcp_local, self.q9, self.zeros9, self.zeros9, physicsClientId=c)
            J = self._world_jacobian(jt, jr)
            dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
            dq *= min(1.0, 0.2 / max(1e-12, float(np.abs(dq).max())))
            qn = np.clip(self.q + dq, lo, hi)
            for j, q in zip(ARM_JOINTS, qn, strict=True):
                pb.resetJointState(body, j, float(q), physicsClientId=c)
        self.read(fk=True)
        return math.dist(self.pos, pos) + qangle(self.orn, orn) * 0.1

    def _world_jacobian(self, jt: tuple, jr: tuple) -> np.ndarray:
        J = np.array(jt + jr)[:, :7]
        return J if self._jac_rot is None else self._jac_rot @ J

    def home(self, pos: Vec, orn: Quat, fingers: float, first_seed: tuple[float, ...] | None = None) -> None:
        """Put the arm at the TCP pose ``pos, orn`` (physical) by IK, with the motors off.

        ``first_seed``: a posture to try first (the previous cycle's solution makes resets fast).
        """
        c, body = self.c, self.body
        lower = [pb.getJointInfo(body, j, physicsClientId=c)[8] for j in ALL_JOINTS]
        upper = [pb.getJointInfo(body, j, physicsClientId=c)[9] for j in ALL_JOINTS]
        best: tuple[float, list[float]] | None = None
        for rest7 in ((first_seed,) if first_seed is not None else ()) + HOME_SEEDS:
            err = self._solve_ik(pos, orn, [*rest7, fingers, fingers], lower, upper)
            if best is None or err < best[0]:
                best = (err, list(self.q9[:7]))
            if err < 1e-5:
                break
        assert best is not None
        for j, q in zip(ARM_JOINTS, best[1], strict=True):
            pb.resetJointState(body, j, q, physicsClientId=c)
        for j in FINGER_JOINTS:
            pb.resetJointState(body, j, fingers, physicsClientId=c)
        pb.setJointMotorControlArray(body, ARM_JOINTS, pb.VELOCITY_CONTROL, forces=[0.0] * 7, physicsClientId=c)
        self.finger_target = fingers
        self._drive_fingers()
        self.read(fk=True)
        err = math.dist(self.pos, pos)
        if err > 1e-3 or qangle(self.orn, orn) > 0.01:
            raise ValueError(f"arm {self.name}: home pose out of reach ({err * 1000:.1f} mm off)")
        self.q_home = self.q.copy()
        self.sp_pos, self.sp_orn = self.pos, self.orn
        # the default damping is critical for the arm's apparent (operational-space) mass here
        m = np.array(pb.calculateMassMatrix(body, self.q9, physicsClientId=c))[:7, :7]
        jt, jr = pb.calculateJacobian(body, GRASP_LINK, self.tcp_local, self.q9, self.zeros9, self.zeros9, physicsClientId=c)
        J = self._world_jacobian(jt, jr)
        lam = np.linalg.inv(J @ np.linalg.solve(m, J.T))
        self.eff_mass = tuple(max(float(x), lo) for x, lo in zip(np.diag(lam), EFFECTIVE_MASS, strict=True))
        self.set_gains(self.Kl, None)
        self._ramp = None
        self.motion = Motion()

    def _drive_fingers(self) -> None:
        pb.setJointMotorControlArray(
            self.body, FINGER_JOINTS, pb.POSITION_CONTROL, targetPositions=[self.finger_target] * 2,
            forces=[FINGER_FORCE] * 2, physicsClientId=self.c,
        )

    # ----------------------------------------------------------------- commands
    def set_gains(self, stiffness: tuple[float, ...], damping: tuple[float, ...] | None) -> None:
        """Per-axis stiffness (N/m x3, Nm/rad x3) and damping (None: critical)."""
        self.Kl = tuple(float(k) for k in stiffness)
        self.Dl = tuple(float(d) for d in (damping if damping is not None else critical_damping(tuple(stiffness), self.eff_mass)))
        ks, ds = self.gain_scale
        self._Ke = self.Kl if ks == 1.0 else tuple(k * ks for k in self.Kl)
        self._De = self.Dl if ds == 1.0 else tuple(d * ds for d in self.Dl)

    @property
    def wrench_ff(self) -> tuple[float, ...]:
        """Feed-forward wrench added to the impedance force (world frame, N and Nm)."""
        return self.ffl

    @wrench_ff.setter
    def wrench_ff(self, w: tuple[float, ...]) -> None:
        self.ffl = tuple(float(x) for x in w)

    def to_physical(self, pos: Vec) -> Vec:
        """A position in the controller's frame, in the world."""
        o = self.frame_offset
        return (pos[0] + o[0], pos[1] + o[1], pos[2] + o[2])

    def to_reported(self, pos: Vec) -> Vec:
        """A world position, in the controller's frame."""
        o = self.frame_offset
        return (pos[0] - o[0], pos[1] - o[1], pos[2] - o[2])

    def move_to(self, pos: Vec, orn: Quat, t: float, command_id: int, speed: float | None = None,
                duration: float | None = None) -> None:
        """Ramp the set-point to a pose (controller frame) at most at ``speed`` (m/s)."""
        goal = self.to_physical(pos)
        v = min(speed or self.max_speed, self.max_speed)
        dist = math.dist(goal, self.sp_pos)
        ang = qangle(orn, self.sp_orn)
        # smoothstep peaks at 1.5x its mean speed
        t_min = 1.5 * max(dist / v, ang / self.max_ang, 0.02)
        T = max(t_min, duration or 0.0)
        self._ramp = (self.sp_pos, self.sp_orn, goal, orn, t, T)
        self._vel_cmd, self._vel_cur = (0.0,) * 6, [0.0] * 6
        self.guard = None
        self.motion = Motion("pose", command_id, "ramping", t)

    def move_velocity(self, vel: tuple[float, ...], t: float, command_id: int, timeout: float,
                      guard: Guard | None, max_distance: float | None = None,
                      force_now: float | None = None) -> None:
        """Move the set-point at a Cartesian twist until ``guard`` trips, ``timeout`` passes or
        the TCP travelled ``max_distance``. If the guard already holds (``force_now``), stay."""
        self._ramp = None
        self._vel_cmd, self._vel_cur = (0.0,) * 6, [0.0] * 6
        self.guard = None
        if guard is not None and force_now is not None and guard.holds(force_now):
            self.motion = Motion("hold", command_id, "guard_hit", t)
            return
        self._vel_cmd = tuple(vel)
        self._vel_deadline = t + timeout
        self._vel_start = self.pos
        self._vel_max_dist = max_distance
        self.guard = guard
        self.motion = Motion("velocity", command_id, "guarded", t)

    def stop(self, status: str = "stopped", command_id: int | None = None) -> None:
        """Freeze the set-point where it is now (the contact force it holds stays)."""
        self._ramp = None
        self._vel_cmd, self._vel_cur = (0.0,) * 6, [0.0] * 6
        self.guard = None
        self.motion.status = status
        if command_id is not None:
            self.motion.command_id = command_id
        self.motion.kind = "hold"

    def hold_here(self, status: str, command_id: int | None = None) -> None:
        """Stop and make the measured pose the target (``arm.stop``, the watchdog)."""
        self.stop(status, command_id)
        self.read(fk=True)
        self.sp_pos, self.sp_orn = self.pos, self.orn

    def set_fingers(self, width: float) -> None:
        """Drive both fingers to a total opening of ``width`` (m)."""
        self.finger_target = max(0.0, min(FINGER_OPEN, width / 2))
        self._drive_fingers()

    # ----------------------------------------------------------------- 1 kHz loop
    def read(self, fk: bool = False) -> None:
        """Refresh joint and TCP state from pybullet (``fk``: after resetJointState, not a step)."""
        c, body = self.c, self.body
        js = pb.getJointStates(body, ALL_JOINTS, physicsClientId=c)
        self.q9 = [s[0] for s in js]
        self.dq9 = [s[1] for s in js]
        self.fingers = (self.q9[7], self.q9[8])
        ls = pb.getLinkState(body, GRASP_LINK, computeLinkVelocity=1, computeForwardKinematics=int(fk), physicsClientId=c)
        lpos, orn, v, w = ls[4], ls[5], ls[6], ls[7]
        r = qrotate(orn, self.tcp_local)
        self.link_pos, self.link_orn = lpos, orn
        self.pos = (lpos[0] + r[0], lpos[1] + r[1], lpos[2] + r[2])
        self.orn = qmul(orn, TCP_ROT)
        # v_tcp = v_link + w x r
        self.vel = (v[0] + w[1] * r[2] - w[2] * r[1], v[1] + w[2] * r[0] - w[0] * r[2],
                    v[2] + w[0] * r[1] - w[1] * r[0], w[0], w[1], w[2])

    @property
    def q(self) -> np.ndarray:
        """Arm joint positions (rad)."""
        return np.array(self.q9[:7])

    @property
    def dq(self) -> np.ndarray:
        """Arm joint velocities (rad/s)."""
        return np.array(self.dq9[:7])

    def _advance_setpoint(self, t: float, guard_force: float | None) -> None:
        if self._ramp is not None:
            p0, q0, pg, qg, t0, T = self._ramp
            tau = min(1.0, (t - t0) / T)
            s = tau * tau * (3.0 - 2.0 * tau)
            self.sp_pos = (p0[0] + s * (pg[0] - p0[0]), p0[1] + s * (pg[1] - p0[1]), p0[2] + s * (pg[2] - p0[2]))
            self.sp_orn = slerp(q0, qg, s)
            if tau >= 1.0:
                self._ramp = None
                self.motion.status = "holding"
                self.motion.kind = "hold"
            return
        if self.motion.kind != "velocity":
            return
        g = self.guard
        if g is not None and guard_force is not None and g.holds(guard_force):
            self.stop("guard_hit")
            return
        if t >= self._vel_deadline or (
            self._vel_max_dist is not None and math.dist(self.pos, self._vel_start) >= self._vel_max_dist
        ):
            self.stop("guard_expired")
            return
        cur, cmd, dt = self._vel_cur, self._vel_cmd, self.dt
        for i in range(6):
            lim = (MAX_ACCEL if i < 3 else MAX_ANG_ACCEL) * dt
            cur[i] += max(-lim, min(lim, cmd[i] - cur[i]))
        p = self.sp_pos
        self.sp_pos = (p[0] + cur[0] * dt, p[1] + cur[1] * dt, p[2] + cur[2] * dt)
        self.sp_orn = integrate(self.sp_orn, (cur[3], cur[4], cur[5]), dt)

    def control(self, t: float, guard_force: float | None = None) -> None:
        """Read the state, advance the set-point and apply the impedance torques for one step.

        Written with plain floats where numpy's per-call overhead would dominate (6- and
        7-vectors): this is most of the sim's time budget besides ``stepSimulation``.
        """
        self.read()
        self._advance_setpoint(t, guard_force)
        c, body = self.c, self.body
        sp, x, o, v = self.sp_pos, self.pos, self.orn, self.vel
        eo = rotation_error(self.sp_orn, o)
        K, D, ff = self._Ke, self._De, self.ffl
        F = [
            K[0] * (sp[0] - x[0]) - D[0] * v[0] + ff[0],
            K[1] * (sp[1] - x[1]) - D[1] * v[1] + ff[1],
            K[2] * (sp[2] - x[2]) - D[2] * v[2] + ff[2],
            K[3] * eo[0] - D[3] * v[3] + ff[3],
            K[4] * eo[1] - D[4] * v[4] + ff[4],
            K[5] * eo[2] - D[5] * v[5] + ff[5],
        ]
        if self.payload_mass > 0.0:
            # hold the payload's weight, as the real arm does with its load configured
            com = qrotate(self.link_orn, self.payload_com)
            lp = self.link_pos
            rx, ry = lp[0] + com[0] - x[0], lp[1] + com[1] - x[1]
            fz = self.payload_mass * self.gravity
            F[2] += fz
            F[3] += ry * fz
            F[4] -= rx * fz
        q9, dq9 = self.q9, self.dq9
        jt, jr = pb.calculateJacobian(body, GRASP_LINK, self.tcp_local, q9, self.zeros9, self.zeros9, physicsClientId=c)
        if self._steps % NULLSPACE_EVERY == 0:
            # refreshed at 100 Hz: the projector and the posture torque change slowly
            # (J in the base frame is fine: N is invariant under rotating J's rows)
            J = np.array(jt + jr)[:, :7]
            self._null = np.eye(7) - J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), J)
            q, dq = np.array(q9[:7]), np.array(dq9[:7])
            tau0 = NULLSPACE_STIFFNESS * (self.q_home - q) - NULLSPACE_DAMPING * dq
            self._null_tau = (self._null @ tau0).tolist()
        self._steps += 1
        # J_world^T F_world = J_base^T F_base: rotate the 6-vector, not the 6x7 matrix
        r = self._base_rot
        if r is not None:
            (a, b, _), (d, e, _), _ = r
            f0, f1, f3, f4 = F[0], F[1], F[3], F[4]
            F[0], F[1] = a * f0 + d * f1, b * f0 + e * f1
            F[3], F[4] = a * f3 + d * f4, b * f3 + e * f4
        f0, f1, f2, f3, f4, f5 = F
        t0, t1, t2 = jt
        r0, r1, r2 = jr
        bias = pb.calculateInverseDynamics(body, q9, dq9, self.zeros9, physicsClientId=c)
        nt, lim = self._null_tau, TORQUE_LIMITS_L
        tau = [0.0] * 7
        for i in range(7):
            u = (t0[i] * f0 + t1[i] * f1 + t2[i] * f2 + r0[i] * f3 + r1[i] * f4 + r2[i] * f5
                 + bias[i] + nt[i] - JOINT_DAMPING * dq9[i])
            tau[i] = lim[i] if u > lim[i] else (-lim[i] if u < -lim[i] else u)
        self.tau = tau
        pb.setJointMotorControlArray(body, ARM_JOINTS, pb.TORQUE_CONTROL, forces=tau, physicsClientId=c)

    # ----------------------------------------------------------------- reporting
    def reported_pose(self) -> tuple[Vec, Quat]:
        """TCP pose in the controller's frame."""
        return self.to_reported(self.pos), self.orn

    def reported_setpoint(self) -> tuple[Vec, Quat]:
        """Set-point in the controller's frame."""
        return self.to_reported(self.sp_pos), self.sp_orn

    def gripper_width(self) -> float:
        """Current total finger opening (m)."""
        return self.fingers[0] + self.fingers[1]


def relative_pose(pos_a: Vec, orn_a: Quat, pos_b: Vec, orn_b: Quat) -> tuple[Vec, Quat]:
    """Pose of frame b expressed in frame a."""
    inv = qconj(orn_a)
    d = (pos_b[0] - pos_a[0], pos_b[1] - pos_a[1], pos_b[2] - pos_a[2])
    return qrotate(inv, d), qmul(inv, orn_b)
