"""6-axis force/torque sensors on pybullet fixed joints, read at every physics step.

pybullet reports, for a joint with the F/T sensor enabled, the wrench the parent applies to
the child, expressed in the child link's centre-of-mass frame. A sensor here reports what a
real one does after zeroing: the wrench the environment applies to the mounted side (the
tool, or the plate), in the sensor frame (origin at the joint, axes of the child link), with
the reading at tare time removed (so the tool's weight is gone), plus a bias and white noise.
Pressing the peg down on the plate with 10 N therefore reads Fz = -10 N at the wrist (its z
axis points out of the flange, towards the plate) and Fz = -10 N at the fixture (z up).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

NOISE_BLOCK = 1000  # noise is drawn this many samples at a time (deterministic per seed)


class FTSensor:
    """One sensor; samples are collected per step and turned into wrenches per batch."""

    def __init__(self, client: int, name: str, body: int, joint: int, batch: int,
                 force_std: float, torque_std: float, rng: np.random.Generator,
                 axes: np.ndarray | None = None) -> None:
        self.c, self.name, self.body, self.joint = client, name, body, joint
        pb.enableJointForceTorqueSensor(body, joint, 1, physicsClientId=client)
        # moments come about the child's centre of mass; move them to the joint origin
        self.com = np.array(pb.getDynamicsInfo(body, joint, physicsClientId=client)[3])
        # rows: the sensor frame's axes in the child link frame (identity: the link's own axes)
        rot = np.eye(3) if axes is None else np.asarray(axes, dtype=float)
        cx, cy, cz = self.com
        skew = np.array([[0.0, -cz, cy], [cz, 0.0, -cx], [-cy, cx, 0.0]])  # skew @ f = com x f
        # one 6x6 map from pybullet's reaction (parent on child, at the COM) to our reading:
        # negate (environment on child), move the moment to the joint origin, rotate the axes
        t = np.zeros((6, 6))
        t[:3, :3] = rot
        t[3:, :3] = rot @ skew
        t[3:, 3:] = rot
        self._map = -t.T
        self.batch = batch
        self.raw = np.zeros((batch, 6))
        self.n = 0
        self.tare_value = np.zeros(6)
        self.bias = np.zeros(6)
        self.std = np.array([force_std] * 3 + [torque_std] * 3)
        self.rng = rng
        self._noise = np.zeros((0, 6))
        self._noise_i = 0
        self._batch_noise = np.zeros((batch, 6))
        self.noisy = True
        self._last = 0

    def _reading(self, raw: np.ndarray) -> np.ndarray:
        """Environment wrench on the child at the joint origin, from raw reaction rows."""
        return raw @ self._map

    def sample(self) -> tuple[float, ...]:
        """Record this step's raw reading; returns it (reaction wrench, pybullet's frame)."""
        if self.n == 0:
            # a batch's noise is drawn up front, so guards see exactly the published samples
            self._batch_noise = self._draw(self.batch) if self.noisy else np.zeros((self.batch, 6))
        r = pb.getJointState(self.body, self.joint, physicsClientId=self.c)[2]
        self.raw[self.n] = r
        self._last = self.n
        self.n += 1
        return r

    def last_force_norm(self) -> float:
        """Force magnitude of the latest sample as published (tared, bias and noise), for guards."""
        i = self._last
        w = self._reading(self.raw[i]) - self.tare_value + self.bias + self._batch_noise[i]
        return float(np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2))

    def _draw(self, n: int) -> np.ndarray:
        out = np.empty((n, 6))
        i = 0
        while i < n:
            if self._noise_i >= len(self._noise):
                self._noise = self.rng.standard_normal((NOISE_BLOCK, 6)) * self.std
                self._noise_i = 0
            k = min(n - i, len(self._noise) - self._noise_i)
            out[i:i + k] = self._noise[self._noise_i:self._noise_i + k]
            self._noise_i += k
            i += k
        return out

    def full(self) -> bool:
        """True when a batch is complete."""
        return self.n >= self.batch

    def take(self) -> np.ndarray:
        """The collected samples as published wrenches (n x 6), emptying the buffer."""
        w = self._reading(self.raw[: self.n]) - self.tare_value + self.bias + self._batch_noise[: self.n]
        self.n = 0
        return w

    def clean_now(self) -> np.ndarray:
        """The current tared wrench without noise (for ground truth and tests)."""
        r = np.asarray(pb.getJointState(self.body, self.joint, physicsClientId=self.c)[2])
        return self._reading(r) - self.tare_value

    def retare(self, published_mean: np.ndarray) -> None:
        """Zero the sensor so that readings averaging ``published_mean`` now read zero."""
        self.tare_value = self.tare_value + np.asarray(published_mean, dtype=float)

    def tare(self) -> None:
        """Zero the sensor at its present reading, as a real sensor's tare does (bias included)."""
        r = np.asarray(pb.getJointState(self.body, self.joint, physicsClientId=self.c)[2])
        self.tare_value = self._reading(r) + self.bias
