"""A realistic corrective motion for the DMP and LWR tests: an approach with a rotation.

1.5 s from rest to rest (minimum-jerk timing), 30 mm lateral, -50 mm down, a 10 mm sideways
bow, and a 15 degree turn about a tilted axis of a tool that points down, sampled at ``hz``.
"""

from __future__ import annotations

import numpy as np

from skills.learning import quaternion as quat
from skills.learning.dmp import CartesianDemo

TOOL_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # w-first: 180 degrees about x


def corrective_motion(hz: float = 100.0, duration: float = 1.5, offset=(0.0, 0.0, 0.0),
                      turn_deg: float = 15.0, lateral=(0.03, -0.02, -0.05)) -> CartesianDemo:
    """The motion, its start shifted by ``offset`` (m) and its end by ``lateral`` from the start."""
    n = round(duration * hz) + 1
    t = np.linspace(0.0, duration, n)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    start = np.array([0.4, 0.0, 0.3]) + np.asarray(offset, dtype=float)
    bow = np.outer(np.sin(np.pi * mj) * 0.01, [0.0, 1.0, 0.0])
    positions = start + mj[:, None] * np.asarray(lateral, dtype=float) + bow
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    turns = quat.exp_rotvec(np.outer(np.deg2rad(turn_deg) * mj, axis))
    return CartesianDemo(times=t, positions=positions, quaternions=quat.mul(turns, TOOL_DOWN))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between orientations, row by row."""
    return np.linalg.norm(quat.rotvec(quat.mul(a, quat.conj(b))), axis=-1)
