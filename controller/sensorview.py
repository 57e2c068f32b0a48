"""What guards see of a sensor: ``wrist.force.norm``, ``fixture.torque.z``, ``wrist.fz``.

A guard reads a sensor through a variable of the same name; the controller builds one
:class:`SensorView` per sensor per snapshot (variables are read once per firing step), over
the mean of the last few samples so that one noisy sample does not decide a guard.
"""

from __future__ import annotations

import math

import numpy as np


class Vec3:
    """Three components with their norm."""

    __slots__ = ("norm", "x", "y", "z")

    def __init__(self, v: np.ndarray) -> None:
        self.x, self.y, self.z = float(v[0]), float(v[1]), float(v[2])
        self.norm = math.sqrt(self.x * self.x + self.y * self.y + self.z * self.z)

    def __repr__(self) -> str:
        return f"Vec3({self.x:.3g}, {self.y:.3g}, {self.z:.3g})"


class SensorView:
    """One F/T sensor's (smoothed) wrench: ``force``, ``torque`` and ``fx``..``mz``."""

    __slots__ = ("force", "fx", "fy", "fz", "mx", "my", "mz", "torque", "wrench")

    def __init__(self, wrench: np.ndarray) -> None:
        self.wrench = [float(v) for v in wrench]
        self.fx, self.fy, self.fz, self.mx, self.my, self.mz = self.wrench
        self.force = Vec3(wrench[:3])
        self.torque = Vec3(wrench[3:])

    def __repr__(self) -> str:
        return f"SensorView(force={self.force!r}, torque={self.torque!r})"
