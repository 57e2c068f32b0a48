"""Directions and orientations in the world frame (z up; insertion along -z).

The error classes of seed 002 are 8 directions in the plane orthogonal to the insertion axis,
``i * 45`` degrees from world +x: class ``i`` means the hole lies 4 mm from the peg in that
direction (Table 5's angle for the predicted class).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

AXES = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}


def direction(value: str | Sequence[float]) -> np.ndarray:
    """A unit vector from ``"+x"``... ``"-z"`` or three numbers."""
    if isinstance(value, str):
        if value not in AXES:
            raise ValueError(f"direction {value!r}: expected one of {', '.join(AXES)} or [x, y, z]")
        return np.array(AXES[value])
    v = np.asarray(value, dtype=float)
    n = float(np.linalg.norm(v))
    if v.shape != (3,) or not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"direction {list(value)!r}: expected a non-zero [x, y, z]")
    return v / n


def class_angle(cls: int, classes: int = 8) -> float:
    """The angle (rad, from world +x) of error class ``cls`` (Table 5: ``cls * 45`` degrees)."""
    return 2.0 * math.pi * (int(cls) % classes) / classes


def planar(angle: float) -> np.ndarray:
    """The unit vector in the x/y plane at ``angle`` rad from +x."""
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def tilted(quat: Sequence[float], toward: float, tilt: float) -> np.ndarray:
    """``quat`` (xyzw) rotated by ``tilt`` rad about the horizontal axis that makes the tool's
    tip (its +z, pointing down) swing toward the direction ``toward`` (rad from +x)."""
    # Rotating about a = d x z moves a downward-pointing tip toward d (right-hand rule).
    d = planar(toward)
    axis = np.cross(d, [0.0, 0.0, 1.0])
    rot = Rotation.from_rotvec(axis * tilt) * Rotation.from_quat(quat)
    return rot.as_quat()


def upright(quat: Sequence[float]) -> np.ndarray:
    """``quat`` with its tool z axis turned back to point straight down, keeping its yaw."""
    r = Rotation.from_quat(quat)
    z = r.apply([0.0, 0.0, 1.0])
    fix, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [z])
    return (fix * r).as_quat()


def tilt_of(quat: Sequence[float]) -> float:
    """Angle (rad) between the tool z axis and straight down."""
    z = Rotation.from_quat(quat).apply([0.0, 0.0, 1.0])
    return float(math.acos(max(-1.0, min(1.0, -z[2]))))
