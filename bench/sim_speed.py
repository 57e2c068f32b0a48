"""Simulated seconds per wall second of each cell, arm in contact, sensors publishing on Zenoh.

Ours: the sim's node stepping its world and publishing F/T batches, arm states, ground truth
and the clock to a subscriber in another process (real Zenoh, loopback). Peer, in the same run
on the same contact: a naive Python impedance loop (numpy on every step, ``np.linalg.pinv``
for the null-space projector, both sensors read every step, nothing published).

    python bench/sim_speed.py [--seconds 2] [--rounds 3]

prints ``{"single_arm": {"realtime_factor": ..., "naive_pinv_realtime_factor": ..., "ratio":
...}, "dual_arm": {...}}``; ``physics_only_realtime_factor`` is our world without the bus (the
same work as the naive loop), so ``physics_only_ratio`` compares like with like;
``raw_step_realtime_factor`` is ``stepSimulation`` alone on the same scene (the limit), with
``bus_vs_physics_only`` and ``physics_only_vs_raw`` the ratios of issue 14's goals.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet as pb

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bus.session import loopback, open_session  # noqa: E402
from bus.testing import free_port  # noqa: E402
from sim.arm import (  # noqa: E402
    ARM_JOINTS,
    GRASP_LINK,
    NULLSPACE_DAMPING,
    NULLSPACE_STIFFNESS,
    TCP_ROT,
    PandaArm,
)
from sim.config import CellConfig, from_dict  # noqa: E402
from sim.node import SimNode  # noqa: E402
from sim.rotations import qmul, qrotate, rotation_error  # noqa: E402
from sim.world import CellWorld  # noqa: E402

SUBSCRIBER = """
import sys, time, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("connect/endpoints", '["tcp/127.0.0.1:%s"]' % sys.argv[1])
cfg.insert_json5("listen/endpoints", "[]")
cfg.insert_json5("scouting/multicast/enabled", "false")
n = [0]
with zenoh.open(cfg) as s:
    sub = s.declare_subscriber("petricell/v1/bench/**", lambda sample: n.__setitem__(0, n[0] + 1))
    print("ready", flush=True)
    sys.stdin.read()
    print(n[0], flush=True)
"""


def _press(world: CellWorld) -> None:
    """Bring the peg down onto the plate 4 mm off target and keep pressing (about 10 N)."""
    arm = world.peg_arm
    z = qrotate(world.nominal_hole[1], (0.0, 0.0, 1.0))
    p, q = arm.reported_pose()
    travel = 0.045  # peg tip 40 mm above the hole at home; 5 mm further = ~10 N at 2000 N/m
    arm.move_to(tuple(p[i] - travel * z[i] for i in range(3)), q, world.time, 1, speed=0.1)
    world.run(1.5)
    world.ft_out.clear()


def load_cell(path: Path) -> CellConfig:
    """The sim's cell as the controller hands it over (the sim reads no YAML; a bench does
    not import the controller: ``cell sim --print-config`` gives the validated JSON)."""
    out = subprocess.run([sys.executable, "-m", "controller.cli.main", "sim", str(path), "--print-config"],
                         capture_output=True, text=True, check=True)
    return from_dict(json.loads(out.stdout), str(path))


def _cell(name: str) -> CellConfig:
    cell = load_cell(ROOT / "cells" / f"{name}.yaml")
    return cell.with_errors(replace(cell.sim.errors, hole_offset_m=(0.004, 0.0)))


def measure_ours(name: str, seconds: float, port: int) -> dict:
    cell = _cell(name)
    world = CellWorld(cell)
    session = open_session(loopback(port, listen=True))
    node = SimNode(world, session, "bench")
    node._reset_history()
    deadline = time.monotonic() + 20
    while not list(session.info.peers_zid()) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)  # let the subscriber's declaration arrive
    try:
        _press(world)
        node.step_batch()
        contact = world.truth()["contact"]
        batches = round(seconds / (node.batch * world.dt))
        t0, s0 = time.perf_counter(), world.time
        for _ in range(batches):
            node.step_batch()
        wall = time.perf_counter() - t0
        return {"realtime_factor": (world.time - s0) / wall, "sim_s": world.time - s0, "wall_s": wall,
                "contact": contact, "us_per_step": wall / (world.time - s0) * world.dt * 1e6}
    finally:
        node.close()
        session.close()
        world.close()


def _naive_control(arm: PandaArm, c: int) -> None:
    """The straightforward loop: numpy everywhere, a pseudo-inverse every step."""
    js = pb.getJointStates(arm.body, (*ARM_JOINTS, 9, 10), physicsClientId=c)
    q9 = [s[0] for s in js]
    dq9 = [s[1] for s in js]
    q, dq = np.array(q9[:7]), np.array(dq9[:7])
    ls = pb.getLinkState(arm.body, GRASP_LINK, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c)
    x, v, w = np.array(ls[4]), np.array(ls[6]), np.array(ls[7])
    orn = qmul(ls[5], TCP_ROT)
    jt, jr = pb.calculateJacobian(arm.body, GRASP_LINK, (0.0, 0.0, 0.0), q9, [0.0] * 9, [0.0] * 9, physicsClientId=c)
    J = np.vstack([np.array(jt)[:, :7], np.array(jr)[:, :7]])
    if arm._jac_rot is not None:
        J = arm._jac_rot @ J
    err = np.concatenate([np.array(arm.sp_pos) - x, np.array(rotation_error(arm.sp_orn, orn))])
    F = np.array(arm.Kl) * err - np.array(arm.Dl) * np.concatenate([v, w])
    F[2] += arm.payload_mass * arm.gravity
    g = np.array(pb.calculateInverseDynamics(arm.body, q9, dq9, [0.0] * 9, physicsClientId=c)[:7])
    null = np.eye(7) - J.T @ np.linalg.pinv(J).T
    tau = J.T @ F + g + null @ (NULLSPACE_STIFFNESS * (arm.q_home - q) - NULLSPACE_DAMPING * dq)
    tau = np.clip(tau, -np.array([87.0] * 4 + [12.0] * 3), np.array([87.0] * 4 + [12.0] * 3))
    pb.setJointMotorControlArray(arm.body, ARM_JOINTS, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c)


def measure_physics(name: str, seconds: float) -> dict:
    """Our world stepping alone (impedance control, sensors sampled and batched, no bus)."""
    world = CellWorld(_cell(name))
    try:
        _press(world)
        steps = round(seconds / world.dt)
        t0 = time.perf_counter()
        for _ in range(steps):
            world.step()
            if len(world.ft_out) > 64:
                world.ft_out.clear()
        wall = time.perf_counter() - t0
        return {"realtime_factor": steps * world.dt / wall}
    finally:
        world.close()


def measure_raw(name: str, seconds: float) -> dict:
    """The limit: the same scene in contact, ``stepSimulation`` alone (no control, no sensors,
    no bus; the arms hold their last torques)."""
    world = CellWorld(_cell(name))
    try:
        _press(world)
        c = world.c
        steps = round(seconds / world.dt)
        t0 = time.perf_counter()
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=c)
        wall = time.perf_counter() - t0
        return {"realtime_factor": steps * world.dt / wall}
    finally:
        world.close()


def measure_naive(name: str, seconds: float) -> dict:
    world = CellWorld(_cell(name))
    try:
        _press(world)
        c = world.c
        sensors = [(s.body, s.joint) for s in world.sensors.values()]
        steps = round(seconds / world.dt)
        log = np.zeros((steps, 6 * len(sensors)))
        t0 = time.perf_counter()
        for k in range(steps):
            for arm in world.arms.values():
                _naive_control(arm, c)
            pb.stepSimulation(physicsClientId=c)
            for i, (body, joint) in enumerate(sensors):
                log[k, 6 * i:6 * i + 6] = pb.getJointState(body, joint, physicsClientId=c)[2]
        wall = time.perf_counter() - t0
        return {"realtime_factor": steps * world.dt / wall, "contact": world.truth()["contact"]}
    finally:
        world.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per measurement")
    ap.add_argument("--rounds", type=int, default=3, help="rounds (ours, physics only, naive) per cell; best kept")
    args = ap.parse_args()
    out: dict = {}
    for key, name in (("single_arm", "pih_single_arm"), ("dual_arm", "pih_dual_arm")):
        best: dict[str, float] = {"ours": 0.0, "physics": 0.0, "naive": 0.0, "raw": 0.0}
        received = None
        contact = ""
        for _ in range(args.rounds):
            # other engineers share these 2 cores: interleave the three and keep each one's best
            port = free_port()
            sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(port)], stdin=subprocess.PIPE,
                                   stdout=subprocess.PIPE, text=True)
            try:
                ours = measure_ours(name, args.seconds, port)  # the subscriber retries until we listen
                sub.stdin.close()
                received = int(sub.stdout.read().split()[-1]) if sub.wait(20) == 0 else None
            finally:
                if sub.poll() is None:
                    sub.kill()
            contact = ours["contact"]
            best["ours"] = max(best["ours"], ours["realtime_factor"])
            best["physics"] = max(best["physics"], measure_physics(name, args.seconds)["realtime_factor"])
            best["naive"] = max(best["naive"], measure_naive(name, args.seconds)["realtime_factor"])
            best["raw"] = max(best["raw"], measure_raw(name, args.seconds)["realtime_factor"])
        out[key] = {
            "realtime_factor": round(best["ours"], 2),
            "physics_only_realtime_factor": round(best["physics"], 2),
            "naive_pinv_realtime_factor": round(best["naive"], 2),
            "ratio": round(best["ours"] / best["naive"], 2),
            "physics_only_ratio": round(best["physics"] / best["naive"], 2),
            # issue 14's goals: the bus node >= 0.8 x physics_only, physics_only >= 0.7 x raw
            "raw_step_realtime_factor": round(best["raw"], 2),
            "bus_vs_physics_only": round(best["ours"] / best["physics"], 3),
            "physics_only_vs_raw": round(best["physics"] / best["raw"], 3),
            "us_per_step": round(1e3 / best["ours"], 1),
            "contact": contact,
            "messages_received_by_subscriber": received,
            "simulated_s_per_run": args.seconds,
            "rounds": args.rounds,
        }
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
