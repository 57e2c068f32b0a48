"""Directions and orientations in a skill's task frame.

A task frame says how an insertion is laid out in the world: ``approach`` is the direction the
peg moves to go into the hole (world -z for the single-arm cell, +y for the dual-arm cell of
seed 002) and ``plane_x`` one axis of the plane orthogonal to it; ``plane_y = plane_x x
approach``. The error classes of seed 002 are 8 directions in that plane, ``i * 45`` degrees
from ``plane_x`` toward ``plane_y``: class ``i`` means the hole lies 4 mm from the peg in that
direction (Table 5's angle for the predicted class).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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
    n = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"direction {list(value)!r}: expected a non-zero [x, y, z]")
    return v / n


def class_angle(cls: int, classes: int = 8) -> float:
    """The angle (rad, from ``plane_x``) of error class ``cls`` (``cls * 360 / classes`` deg)."""
    return 2.0 * math.pi * (int(cls) % classes) / classes


@dataclass(frozen=True)
class TaskFrame:
    """The insertion axis and the error plane, in world coordinates."""

    approach: np.ndarray
    plane_x: np.ndarray

    @classmethod
    def of(cls, approach: str | Sequence[float] = "-z", plane_x: str | Sequence[float] = "+x") -> TaskFrame:
        a, x = direction(approach), direction(plane_x)
        x = x - a * float(np.dot(x, a))
        if np.linalg.norm(x) < 1e-6:
            raise ValueError("plane_x must not be parallel to approach")
        return cls(a, x / np.linalg.norm(x))

    @property
    def plane_y(self) -> np.ndarray:
        return np.cross(self.plane_x, self.approach)

    def planar(self, angle: float) -> np.ndarray:
        """The unit vector in the error plane at ``angle`` rad from ``plane_x``."""
        return math.cos(angle) * self.plane_x + math.sin(angle) * self.plane_y

    def axis(self, name: str) -> np.ndarray:
        """``+x``/``-x``/``+y``/``-y`` of the error plane, ``+z``: along approach."""
        sign = -1.0 if name[0] == "-" else 1.0
        base = {"x": self.plane_x, "y": self.plane_y, "z": self.approach}[name[1]]
        return sign * base

    def tilted(self, quat: Sequence[float], toward: float, tilt: float) -> np.ndarray:
        """``quat`` (xyzw) rotated by ``tilt`` rad so the tool tip (its +z, along approach)
        swings toward the in-plane direction at ``toward`` rad."""
        d = self.planar(toward)
        # Rotating about d x (-approach) moves a tip pointing along approach toward d.
        axis = np.cross(d, -self.approach)
        return (Rotation.from_rotvec(axis * tilt) * Rotation.from_quat(quat)).as_quat()

    def aligned(self, quat: Sequence[float]) -> np.ndarray:
        """``quat`` turned so the tool z axis points along approach, keeping its twist."""
        r = Rotation.from_quat(quat)
        z = r.apply([0.0, 0.0, 1.0])
        fix, _ = Rotation.align_vectors([self.approach], [z])
        return (fix * r).as_quat()

    def tilt_of(self, quat: Sequence[float]) -> float:
        """Angle (rad) between the tool z axis and approach."""
        z = Rotation.from_quat(quat).apply([0.0, 0.0, 1.0])
        return float(math.acos(max(-1.0, min(1.0, float(np.dot(z, self.approach))))))
