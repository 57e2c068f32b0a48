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

from collections import deque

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
        # a randomisation profile's sensor effects (configure()); all off: the nominal sensor
        self.k = 0  # samples since the reset's tare
        self.dt = 0.0
        self.drift = np.zeros(6)
        self._colored: tuple[np.ndarray, float] | None = None  # (std, a) of an AR(1) process
        self._ar = np.zeros(6)
        self._delay = (0, 0)  # latency steps, jitter steps
        self._raw_hist: deque[tuple[float, ...]] = deque(maxlen=1)
        self._fx_rng: np.random.Generator | None = None
        self._batch_delay = 0

    def configure(self, dt: float, rng: np.random.Generator, *, scale: tuple[float, ...] = (0.0,) * 6,
                  drift: tuple[float, ...] = (0.0,) * 6, colored_std: tuple[float, ...] = (0.0,) * 6,
                  colored_tau_s: float = 0.05, latency_s: float = 0.0, jitter_s: float = 0.0) -> None:
        """A profile's effects: scale error (reading x (1 + e) per axis), bias drift (per s
        since the tare), first-order low-pass noise of std ``colored_std`` and time constant
        ``colored_tau_s``, and samples ``latency_s`` old plus up to ``jitter_s`` (per batch)."""
        self.dt = dt
        self._fx_rng = rng
        self._map = self._map * (1.0 + np.asarray(scale, dtype=float))[None, :]
        self.drift = np.asarray(drift, dtype=float)
        std = np.asarray(colored_std, dtype=float)
        if std.any():
            self._colored = (std, float(np.exp(-dt / max(colored_tau_s, dt))))
            self._ar = rng.standard_normal(6) * std  # stationary from the start
        self._delay = (round(latency_s / dt), round(jitter_s / dt))
        self._raw_hist = deque(maxlen=sum(self._delay) + 1)

    def _reading(self, raw: np.ndarray) -> np.ndarray:
        """Environment wrench on the child at the joint origin, from raw reaction rows."""
        return raw @ self._map

    def sample(self) -> tuple[float, ...]:
        """Record this step's raw reading; returns it (reaction wrench, pybullet's frame)."""
        if self.n == 0:
            # a batch's noise is drawn up front, so guards see exactly the published samples
            self._batch_noise = self._draw(self.batch) if self.noisy else np.zeros((self.batch, 6))
            if self._fx_rng is not None:
                self._profile_batch()
        r = pb.getJointState(self.body, self.joint, physicsClientId=self.c)[2]
        if self._fx_rng is not None:
            self._raw_hist.append(r)
            h = self._raw_hist
            r = h[max(0, len(h) - 1 - self._batch_delay)]  # the sample as old as the delay
            self.k += 1
        self.raw[self.n] = r
        self._last = self.n
        self.n += 1
        return r

    def _profile_batch(self) -> None:
        """Per batch: the jitter's delay, the coloured noise and the drift, into the noise."""
        rng = self._fx_rng
        assert rng is not None
        lat, jit = self._delay
        self._batch_delay = lat + (int(rng.integers(0, jit + 1)) if jit else 0)
        extra = np.zeros((self.batch, 6))
        if self._colored is not None:
            std, a = self._colored
            w = rng.standard_normal((self.batch, 6)) * std * np.sqrt(1.0 - a * a)
            x = self._ar
            for i in range(self.batch):
                x = a * x + w[i]
                extra[i] = x
            self._ar = x
        if self.drift.any():
            t = (self.k + 1 + np.arange(self.batch)) * self.dt  # time since the tare of each sample
            extra += t[:, None] * self.drift[None, :]
        self._batch_noise = self._batch_noise + extra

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
