"""The simulated cell: pybullet world, arms, parts, sensors, camera, errors and ground truth.

Nothing here knows about the bus; :mod:`sim.node` puts a :class:`CellWorld` on Zenoh.
A world is a pure function of its cell file, its seed and the commands it receives at given
steps: :meth:`CellWorld.reset` rebuilds everything from scratch (``resetSimulation``), so the
same seed and the same commands give the same trajectory, bit for bit, in DIRECT mode.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb

from sim.arm import FINGER_OPEN, GRASP_LINK, HAND_JOINT, TCP_ROT, PandaArm
from sim.camera import Camera, Snapshot
from sim.config import CellConfig, ErrorConfig
from sim.ftsensor import FTSensor
from sim.injection import CycleErrors, noise_rng, resolve
from sim.parts import HoleGeometry, PegGeometry, build_hole_part, build_peg
from sim.profile import SLIP_MAX_M, Draw
from sim.rotations import Quat, Vec, qconj, qmul, qrotate, quat_from_axes

HAND_LINKS = (8, 9, 10, 11)  # hand, fingers, grasp target
SETTLE_STEPS = 300  # physics steps at reset before taring and t = 0
FULL_DEPTH_TOL = 0.001  # m short of the hole's depth still counts as full insertion
GRASP_REACH = 0.015  # m: closing the gripper grasps a part whose grasp point is this close
# the wrist sensor's axes are the TCP's: x_tcp = y_hand, y_tcp = -x_hand (rows in hand coordinates)
WRIST_AXES = ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
FLIP_X: Quat = (1.0, 0.0, 0.0, 0.0)  # rotation by pi about x: the peg points out of the hand


def compose(pa: Vec, qa: Quat, pb_: Vec, qb: Quat) -> tuple[Vec, Quat]:
    """Frame b given in a, expressed in the world (a given in the world)."""
    r = qrotate(qa, pb_)
    return (pa[0] + r[0], pa[1] + r[1], pa[2] + r[2]), qmul(qa, qb)


def invert(p: Vec, q: Quat) -> tuple[Vec, Quat]:
    """Inverse of a rigid transform."""
    qi = qconj(q)
    r = qrotate(qi, p)
    return (-r[0], -r[1], -r[2]), qi


def _rotvec_quat(r: Vec) -> Quat:
    ang = math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2)
    if ang < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    k = math.sin(ang / 2) / ang
    return (r[0] * k, r[1] * k, r[2] * k, math.cos(ang / 2))


#: the light's direction when the profile draws only one of azimuth and elevation (deg)
LIGHT_AZIMUTH_DEG, LIGHT_ELEVATION_DEG = 0.0, 60.0


def camera_light(d: Draw) -> dict[str, object]:
    """The profile's light as ``getCameraImage`` arguments: the direction toward the light
    from ``light_azimuth_deg`` (about the world z, from +x) and ``light_elevation_deg`` (above
    the horizontal), ``light_ambient``, ``light_diffuse``; only what the profile draws (none:
    pybullet's default light, the nominal image)."""
    out: dict[str, object] = {}
    az, el = d.get("light_azimuth_deg"), d.get("light_elevation_deg")
    if az is not None or el is not None:
        a = math.radians(LIGHT_AZIMUTH_DEG if az is None else az)
        e = math.radians(LIGHT_ELEVATION_DEG if el is None else el)
        out["lightDirection"] = [math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]
    if d.get("light_ambient") is not None:
        out["lightAmbientCoeff"] = d.get("light_ambient")
    if d.get("light_diffuse") is not None:
        out["lightDiffuseCoeff"] = d.get("light_diffuse")
    return out


@dataclass
class Held:
    """A part rigidly held by an arm (a fixed constraint stands in for the fingers' grip)."""

    body: int
    constraint: int | None
    grasp_local: Vec  # grasp point in the part's COM frame
    mass: float
    width: float  # finger opening when holding it


class CellWorld:
    """One simulated cell, stepped by the caller at the physics rate."""

    def __init__(self, cell: CellConfig, gui: bool = False) -> None:
        self.cell = cell
        self.gui = gui
        self.dt = cell.sim.timestep
        self.c = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.c < 0:
            raise RuntimeError("cannot connect to pybullet" + (" (no display for --gui?)" if gui else ""))
        self._tmp = Path(tempfile.mkdtemp(prefix="petricell-sim-"))
        # removed by close(), or at exit / garbage collection if nobody closed the world
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self._tmp), True)
        self.errors_spec: ErrorConfig = cell.sim.errors
        self.steps = 0
        self.ft_out: list[tuple[str, float, np.ndarray]] = []
        self._home_q: dict[tuple, tuple[float, ...]] = {}  # IK solutions, reused by resets
        self.reset(cell.sim.seed)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Disconnect pybullet and remove the generated models."""
        if self.c >= 0:
            with contextlib.suppress(pb.error):
                pb.disconnect(self.c)
            self.c = -1
        self._cleanup()

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return self.steps * self.dt

    def reset(self, seed: int | None = None, errors: ErrorConfig | CycleErrors | None = None) -> CycleErrors:
        """Rebuild the cell for a new cycle (same process); returns the cycle's errors.

        ``errors``: a new error spec (drawn from ``seed``), or already resolved errors.
        """
        cell, c = self.cell, self.c
        self.seed = cell.sim.seed if seed is None else int(seed)
        if isinstance(errors, CycleErrors):
            self.errors = errors
            self.seed = errors.seed
        else:
            if errors is not None:
                self.errors_spec = errors
            self.errors = resolve(cell, self.errors_spec, self.seed)
        self.rng = noise_rng(self.seed)
        e = self.errors
        pb.resetSimulation(physicsClientId=c)
        if self.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_RENDERING, 0, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSolverIterations=cell.sim.solver_iterations,
            deterministicOverlappingPairs=1, numSubSteps=0, physicsClientId=c,
        )
        pb.setGravity(0, 0, -cell.sim.gravity, physicsClientId=c)
        self.steps = 0
        self.ft_out = []
        self.primitive = "unknown"  # of the latest motion command that carried one
        cycle_dir = self._tmp / f"cycle{self.seed}"
        shutil.rmtree(cycle_dir, ignore_errors=True)
        peg_cfg = cell.sim.peg
        self.peg_geo: PegGeometry = build_peg(cycle_dir, peg_cfg, e.bad_part, e.bad_part_amount_m)
        part_cfg = cell.sim.hole_part
        fixture = part_cfg.mount == "fixture"
        self.hole_geo: HoleGeometry = build_hole_part(
            cycle_dir, part_cfg, cell.sim.hole, peg_cfg.shape, peg_cfg.size, e.clearance_m, fixture, peg_cfg.lugs
        )
        # arms
        self.arms: dict[str, PandaArm] = {}
        for a in cell.arms:
            arm = PandaArm(c, a.name, a.base_position, a.base_yaw, 0.0, self.dt, cell.sim.max_speed, cell.sim.max_angular_speed)
            arm.gravity = cell.sim.gravity
            if e.draw is not None:
                arm.gain_scale = (e.draw.get("stiffness_scale", 1.0), e.draw.get("damping_scale", 1.0))
            self.arms[a.name] = arm
        self.peg_arm = next(self.arms[a.name] for a in cell.arms if a.holds == "peg")
        holder = next((a for a in cell.arms if a.holds == "hole_part"), None)
        self.hole_arm = self.arms[holder.name] if holder else None
        # home poses (physical); the hole arm first, since the hole frame may follow it
        homes = {a.name: (a.home.position, quat_from_axes(a.home.z_axis, a.home.x_axis)) for a in cell.arms}
        if self.hole_arm is not None:
            p, q = homes[self.hole_arm.name]
            self._home(self.hole_arm, p, q, FINGER_OPEN)
            hole_pos, hole_orn = compose(p, q, (0.0, 0.0, part_cfg.standoff + part_cfg.thickness), (0, 0, 0, 1))
        else:
            bp = part_cfg.position
            hole_pos, hole_orn = (bp[0], bp[1], bp[2] + part_cfg.thickness), (0.0, 0.0, 0.0, 1.0)
        self.nominal_hole = (hole_pos, hole_orn)
        # the error plane: world x, y for the plate; the holding TCP's x, y for a held part
        u = qrotate(hole_orn, (1.0, 0.0, 0.0))
        v = qrotate(hole_orn, (0.0, 1.0, 0.0))
        self.error_plane = (u, v)
        du, dv = e.hole_offset_m
        # The hole sits hole_offset_m away from where the controller believes it is: a
        # controller aiming at the nominal hole ends up -hole_offset_m from the real one.
        self.peg_arm.frame_offset = tuple(-(du * u[i] + dv * v[i]) for i in range(3))  # type: ignore[assignment]
        p, q = homes[self.peg_arm.name]
        self._home(self.peg_arm, self.peg_arm.to_physical(p), q, peg_cfg.size / 2)
        # the hole part
        com = self.hole_geo.com
        if fixture:
            bp = part_cfg.position
            self.part_body = pb.loadURDF(str(self.hole_geo.urdf), bp, useFixedBase=True, physicsClientId=c)
            self.part_link = 0
            self.part_held: Held | None = None
        else:
            self.part_body = pb.loadURDF(str(self.hole_geo.urdf), hole_pos, physicsClientId=c)
            self.part_link = -1
            grasp_local = (-com[0], -com[1], -part_cfg.standoff - com[2])
            self.part_held = self._attach(self.hole_arm, self.part_body, (0.0, 0.0, 0.0), (0, 0, 0, 1), grasp_local, part_cfg.mass, FINGER_OPEN * 2)
        pb.changeDynamics(self.part_body, self.part_link, lateralFriction=e.friction, physicsClientId=c)
        restitution = e.draw.get("restitution") if e.draw is not None else None
        if restitution is not None:
            pb.changeDynamics(self.part_body, self.part_link, restitution=restitution, physicsClientId=c)
        # The hand and fingers never reach the part (the peg sticks out 45 mm past the
        # fingertips, the hole is 20 mm deep); skipping their mesh-vs-part tests saves ~20%
        # of a contact step. The arm's links keep colliding with it.
        for arm in self.arms.values():
            for link in HAND_LINKS:
                pb.setCollisionFilterPair(arm.body, self.part_body, link, self.part_link, 0, physicsClientId=c)
        # the peg, with the grasp error between the hand and the peg
        # an implicit cylinder: by default pybullet makes a 1 mm-inflated hull of a round peg
        self.peg_body = pb.loadURDF(str(self.peg_geo.urdf), (0, 0, 1), flags=pb.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=c)
        pb.changeDynamics(self.peg_body, -1, lateralFriction=1.0, physicsClientId=c)  # bullet multiplies frictions
        if restitution is not None:
            pb.changeDynamics(self.peg_body, -1, restitution=1.0, physicsClientId=c)  # bullet multiplies these too
        # grasp errors are given in the TCP frame; the constraint lives in the grasp link frame
        g_link = qrotate(TCP_ROT, e.grasp_offset_m)
        r_link = qrotate(TCP_ROT, e.grasp_angle_offset_rad)
        rel_q = qmul(_rotvec_quat(r_link), FLIP_X)
        peg_grasp_local = (0.0, 0.0, peg_cfg.length / 2 - peg_cfg.grasp_from_top)  # COM at mid-length
        self.peg_held: Held | None = self._attach(self.peg_arm, self.peg_body, g_link, rel_q, peg_grasp_local, peg_cfg.mass, peg_cfg.size)
        # sensors
        self.sensors: dict[str, FTSensor] = {}
        for s in cell.sensors:
            if s.arm is None:
                body, joint, axes = self.part_body, 0, None
            else:
                body, joint, axes = self.arms[s.arm].body, HAND_JOINT, WRIST_AXES
            self.sensors[s.name] = FTSensor(c, s.name, body, joint, cell.sim.sensor_batch, cell.sim.noise.force_std, cell.sim.noise.torque_std, self.rng, axes)
        self._configure_profile(e.draw)
        self.camera = Camera(c, cell.camera, self.gui)
        self.part_names = {self.peg_body: "peg", self.part_body: "plate"}
        for arm in self.arms.values():
            self.part_names[arm.body] = arm.name
        # settle, zero the sensors (tool weight removed), then add the cycle's sensor bias
        for _ in range(SETTLE_STEPS):
            self.step()
        for s in self.sensors.values():
            s.tare()
            s.bias = np.array(e.sensor_bias[s.name])
            s.n = 0
            s.k = 0  # drift counts from the tare
        for arm in self.arms.values():
            arm.stop("holding")
        self.steps = 0
        self.ft_out = []
        if self.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_RENDERING, 1, physicsClientId=c)
        return self.errors

    def _configure_profile(self, d: Draw | None) -> None:
        """The profile's sensor effects, grasp slip, camera noise and light (nothing when nominal)."""
        self.slip_m = 0.0
        self._slip: tuple[float, float] | None = None
        self._slip_sensor: FTSensor | None = None
        self._cam_noise = (0.0, 0.0)
        self.light: dict[str, object] = {}
        if d is None or d.empty:
            return
        for i, (name, s) in enumerate(self.sensors.items()):
            g = d.sensor
            s.configure(
                self.dt, np.random.default_rng([self.seed, 3, i]),
                scale=g(name, "ft_scale_error", 6),
                drift=g(name, "ft_drift_force_n_per_s", 3) + g(name, "ft_drift_torque_nm_per_s", 3),
                colored_std=g(name, "ft_colored_force_n", 1) * 3 + g(name, "ft_colored_torque_nm", 1) * 3,
                colored_tau_s=g(name, "ft_colored_tau_s", 1, 0.05)[0],
                latency_s=g(name, "ft_latency_s", 1)[0], jitter_s=g(name, "ft_jitter_s", 1)[0],
            )
        if "slip_force_n" in d.values:
            self._slip = (d.get("slip_force_n") or 0.0, d.get("slip_compliance_m_per_n", 2e-5) or 0.0)
            wrist = next((s.name for s in self.cell.sensors if s.arm == self.peg_arm.name), None)
            self._slip_sensor = self.sensors.get(wrist) if wrist else None
        self._cam_noise = (d.get("camera_rgb_std", 0.0) or 0.0, d.get("camera_depth_std_m", 0.0) or 0.0)
        self._cam_rng = np.random.default_rng([self.seed, 4])
        self.light = camera_light(d)

    def _update_slip(self) -> None:
        """Grasp slip under load: an axial force on the peg above the drawn threshold pushes it
        into the hand by compliance x excess (irreversibly, like a real grip that gave way)."""
        held, s = self.peg_held, self._slip_sensor
        if held is None or held.constraint is None or s is None or self._slip is None:
            return
        thr, compliance = self._slip
        axial = -float(s.clean_now()[2])  # the wrist's z points along the peg: pressing reads -z
        want = min(SLIP_MAX_M, max(0.0, axial - thr) * compliance)
        if want > self.slip_m + 1e-5:
            self.slip_m = want
            gl = held.grasp_local
            pb.changeConstraint(held.constraint, jointChildPivot=(gl[0], gl[1], gl[2] - want), maxForce=1e5,
                                physicsClientId=self.c)

    def _home(self, arm: PandaArm, pos: Vec, orn: Quat, fingers: float) -> None:
        key = (arm.name, tuple(round(x, 6) for x in (*pos, *orn)))
        arm.home(pos, orn, fingers, self._home_q.get(key))
        self._home_q[key] = tuple(arm.q9[:7])

    def _attach(self, arm: PandaArm, body: int, rel_p: Vec, rel_q: Quat, grasp_local: Vec, mass: float, width: float) -> Held:
        """Place ``body`` so its grasp point sits at ``rel_p, rel_q`` in the grasp link, and fix it."""
        c = self.c
        ls = pb.getLinkState(arm.body, GRASP_LINK, computeForwardKinematics=1, physicsClientId=c)
        gp, gq = compose(ls[4], ls[5], rel_p, rel_q)  # the part's grasp frame in the world
        ip, iq = invert(grasp_local, (0, 0, 0, 1))
        pos, orn = compose(gp, gq, ip, iq)
        pb.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)
        for link in (6, 7, 8, 9, 10, 11):
            pb.setCollisionFilterPair(arm.body, body, link, -1, 0, physicsClientId=c)
        cid = pb.createConstraint(
            arm.body, GRASP_LINK, body, -1, pb.JOINT_FIXED, (0, 0, 0), rel_p, grasp_local,
            parentFrameOrientation=rel_q, childFrameOrientation=(0, 0, 0, 1), physicsClientId=c,
        )
        pb.changeConstraint(cid, maxForce=1e5, physicsClientId=c)
        arm.payload_mass = mass
        # the payload's centre of mass in the grasp link frame
        com_p, _ = compose(rel_p, rel_q, invert(grasp_local, (0, 0, 0, 1))[0], (0, 0, 0, 1))
        arm.payload_com = com_p
        arm.set_fingers(width)
        return Held(body, cid, grasp_local, mass, width)

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance one physics step: control every arm, step, sample every sensor."""
        t = self.steps * self.dt
        for arm in self.arms.values():
            g = arm.guard
            arm.control(t, self.sensors[g.sensor].last_force_norm() if g is not None else None)
        pb.stepSimulation(physicsClientId=self.c)
        self.steps += 1
        if self._slip is not None and self.steps % 10 == 0:
            self._update_slip()
        t_now = self.steps * self.dt
        for s in self.sensors.values():
            s.sample()
            if s.n >= s.batch:
                self.ft_out.append((s.name, t_now - (s.n - 1) * self.dt, s.take()))

    def run(self, seconds: float) -> None:
        """Step for ``seconds`` of simulated time."""
        for _ in range(round(seconds / self.dt)):
            self.step()

    # ------------------------------------------------------------------ gripper
    def gripper(self, arm_name: str, close: bool) -> str:
        """Open (releasing what the arm holds) or close (grasping a part within reach)."""
        arm = self.arms[arm_name]
        held_attr = "peg_held" if arm is self.peg_arm else "part_held"
        held: Held | None = getattr(self, held_attr)
        if not close:
            if held is not None and held.constraint is not None:
                pb.removeConstraint(held.constraint, physicsClientId=self.c)
                held.constraint = None
                arm.payload_mass = 0.0
            arm.set_fingers(2 * FINGER_OPEN)
            return "opened"
        if held is not None and held.constraint is not None:
            return "already holding"
        body = self.peg_body if arm is self.peg_arm else self.part_body
        if held is not None and body is not None:
            ls = pb.getLinkState(arm.body, GRASP_LINK, computeForwardKinematics=1, physicsClientId=self.c)
            bp, bq = pb.getBasePositionAndOrientation(body, physicsClientId=self.c)
            gp, gq = compose(bp, bq, held.grasp_local, (0, 0, 0, 1))
            if math.dist(gp, ls[4]) <= GRASP_REACH:
                # grasp it where it is: the relative pose becomes the new grasp error
                ip, iq = invert(ls[4], ls[5])
                rel_p, rel_q = compose(ip, iq, gp, gq)
                cid = pb.createConstraint(
                    arm.body, GRASP_LINK, body, -1, pb.JOINT_FIXED, (0, 0, 0), rel_p, held.grasp_local,
                    parentFrameOrientation=rel_q, childFrameOrientation=(0, 0, 0, 1), physicsClientId=self.c,
                )
                pb.changeConstraint(cid, maxForce=1e5, physicsClientId=self.c)
                held.constraint = cid
                arm.payload_mass = held.mass
                arm.set_fingers(held.width)
                return "grasped"
        arm.set_fingers(0.0)
        return "closed empty"

    def gripper_status(self, arm_name: str) -> str:
        """The protocol's gripper status: open, moving, holding or closed."""
        arm = self.arms[arm_name]
        if self.holding(arm_name):
            return "holding"
        if abs(arm.fingers[0] - arm.finger_target) > 0.001 or abs(arm.fingers[1] - arm.finger_target) > 0.001:
            return "moving"
        return "closed" if arm.finger_target < 0.001 else "open"

    def holding(self, arm_name: str) -> bool:
        """Whether the arm holds its part."""
        arm = self.arms[arm_name]
        held = self.peg_held if arm is self.peg_arm else self.part_held
        return held is not None and held.constraint is not None

    # ------------------------------------------------------------------ observation
    def hole_frame(self) -> tuple[Vec, Quat]:
        """Where the hole's opening is now (origin at its centre, z out of the hole)."""
        if self.part_link == 0:
            return self.nominal_hole
        p, q = pb.getBasePositionAndOrientation(self.part_body, physicsClientId=self.c)
        com = self.hole_geo.com
        return compose(p, q, (-com[0], -com[1], self.hole_geo.thickness - com[2]), (0, 0, 0, 1))

    def peg_tip(self) -> tuple[Vec, Quat]:
        """Physical tip of the peg and the peg's orientation (z from tip to top)."""
        p, q = pb.getBasePositionAndOrientation(self.peg_body, physicsClientId=self.c)
        t = self.peg_geo.tip
        return compose(p, q, (t[0], t[1], t[2] - self.peg_geo.length / 2), (0, 0, 0, 1))

    def snapshot(self) -> Snapshot:
        """Camera image with instance masks (does not advance time)."""
        snap = self.camera.snapshot(self.part_names, self.light)
        rgb_std, depth_std = self._cam_noise
        if rgb_std > 0.0:
            noisy = snap.rgb.astype(np.float64) + self._cam_rng.normal(0.0, rgb_std, snap.rgb.shape)
            snap.rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        if depth_std > 0.0:
            snap.depth = (snap.depth + self._cam_rng.normal(0.0, depth_std, snap.depth.shape)).astype(np.float32)
        return snap

    def truth(self, detail: bool = True) -> dict:
        """Ground truth for evaluation: errors, depth, contact state, peg and hole poses.

        ``contact`` uses seed 004's states: ``none`` (peg and part apart), ``chamfer`` (touching
        the part but not yet below the chamfer: the chamfer itself, the rim, or the surface
        around the hole when the peg is off target), ``insertion`` (the tip below the chamfer),
        ``full_insertion`` (within 1 mm of the hole's bottom).
        """
        c = self.c
        hp, hq = self.hole_frame()
        tp, _ = self.peg_tip()
        hi = qconj(hq)
        d = qrotate(hi, (tp[0] - hp[0], tp[1] - hp[1], tp[2] - hp[2]))
        depth = -d[2]
        contacts = pb.getContactPoints(self.peg_body, self.part_body, physicsClientId=c)
        g = self.hole_geo
        lateral = max(abs(d[0]), abs(d[1])) if self.cell.sim.peg.shape == "square" else math.hypot(d[0], d[1])
        if depth >= g.depth - FULL_DEPTH_TOL:
            state = "full_insertion"
        elif depth > g.chamfer and lateral < g.half_opening:
            state = "insertion"
        elif contacts:
            state = "chamfer"
        else:
            state = "none"
        pp, pq = pb.getBasePositionAndOrientation(self.peg_body, physicsClientId=c)
        peg_pose = compose(pp, pq, (0.0, 0.0, -self.peg_geo.length / 2), (0, 0, 0, 1))
        out = {
            "t": self.time,
            "insertion_depth_m": min(1.0, max(0.0, depth)) if lateral < g.half_opening + g.chamfer else 0.0,
            "inserted": state == "full_insertion",
            "contact": state,
            "primitive": self.primitive,
            "peg_pose": (*peg_pose[0], *peg_pose[1]),
            "hole_pose": (*hp, *hq),
            "tip_in_hole": d,
        }
        if detail:  # beyond the protocol's message, for tests and tools in this process
            out["contact_normal_force"] = sum(cp[9] for cp in contacts)
            out["true_wrench"] = {n: s.clean_now().tolist() for n, s in self.sensors.items()}
            out["slip_m"] = self.slip_m
            out["profile"] = self.errors.draw.to_dict() if self.errors.draw is not None else None
        return out
