"""Unit-quaternion arithmetic on arrays, w-first ``(w, x, y, z)``, vectorised over leading axes.

The DMP and its generalisation need a handful of operations (product, conjugate, the logarithm
of seed 001's eq. 3 and its inverse) on whole trajectories at once; they are written here in
numpy so that the generalisation does not loop over samples in Python. ``rotvec`` is twice the
logarithm of eq. 3 (the rotation vector, angle times axis, of the shortest rotation), which is
the convention of movement_primitives' ``compact_axis_angle_from_quaternion``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["canonical", "conj", "exp_rotvec", "mul", "rotvec"]


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of w-first quaternions (broadcast over leading axes)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1:] *= -1.0
    return out


def canonical(q: np.ndarray) -> np.ndarray:
    """The same rotations with ``w >= 0`` (q and -q are one orientation)."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0.0, -q, q)


def rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (angle * axis, angle in [0, pi]) of unit quaternions: ``2 log(q)``."""
    q = np.asarray(q, dtype=float)
    w, v = q[..., 0], q[..., 1:]
    s = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2 + v[..., 2] ** 2)
    # -q is q: with w < 0 the shortest rotation is that of -q, angle 2 atan2(s, |w|), axis -v/s;
    # angle / s -> 2 as s -> 0 (first-order series of 2 atan(s)/s): no division by zero
    angle = 2.0 * np.arctan2(s, np.abs(w))
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0) * np.where(w < 0.0, -1.0, 1.0)
    return v * scale[..., None]


def exp_rotvec(r: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (inverse of :func:`rotvec`)."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate((np.cos(half)[..., None], r * scale[..., None]), axis=-1)
