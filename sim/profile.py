"""Randomisation profiles: per-episode draws of physics, grasp and sensor parameters.

A profile (``hardware.sim.profiles.NAME``, picked by ``cell run/collect --profile NAME``) is a
set of ranges ``[low, high]``; each episode draws every one of them uniformly from its own
generator, ``numpy.random.default_rng([seed, 2])`` (the camera's light from
``default_rng([seed, 5])``), so the draws are a function of the
episode seed alone and never shift the streams the nominal cell draws from (errors from
``default_rng(seed)``, noise from ``default_rng([seed, 1])``): the nominal profile (no ranges)
gives exactly the cell without profiles. Keys, units and where each range comes from:
docs/sim.md "Randomisation profiles".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: key -> how many values one episode draws (per sensor for the ``ft_`` keys), in draw order
KEYS: dict[str, int] = {
    "friction": 1,
    "restitution": 1,
    "clearance_m": 1,
    "fixture_offset_m": 2,  # in the hole's error plane (u, v)
    "grasp_offset_m": 3,  # TCP frame
    "grasp_angle_deg": 3,  # rotation vector, TCP frame
    "slip_force_n": 1,  # axial force on the peg above which the grasp slips
    "slip_compliance_m_per_n": 1,  # slip per newton above that force (irreversible)
    "stiffness_scale": 1,  # real / commanded Cartesian stiffness
    "damping_scale": 1,
    "camera_rgb_std": 1,  # grey levels
    "camera_depth_std_m": 1,
    # the camera's light (pybullet's TinyRenderer): drawn from a generator of their own
    "light_azimuth_deg": 1,  # direction toward the light, about the world z from +x
    "light_elevation_deg": 1,  # above the horizontal plane
    "light_ambient": 1,
    "light_diffuse": 1,
}
#: the keys of :data:`KEYS` drawn from ``default_rng([seed, 5])``: added after the others
#: existed, so they do not shift the draws of the physics and sensor keys
LIGHT_KEYS: tuple[str, ...] = ("light_azimuth_deg", "light_elevation_deg", "light_ambient", "light_diffuse")
SENSOR_KEYS: dict[str, int] = {
    "ft_bias_force_n": 3,
    "ft_bias_torque_nm": 3,
    "ft_drift_force_n_per_s": 3,
    "ft_drift_torque_nm_per_s": 3,
    "ft_scale_error": 6,  # reading = (1 + e) x true, per axis
    "ft_colored_force_n": 1,  # std of first-order low-pass (coloured) noise
    "ft_colored_torque_nm": 1,
    "ft_colored_tau_s": 1,  # its time constant
    "ft_latency_s": 1,  # the samples are this old when published
    "ft_jitter_s": 1,  # plus up to this much, drawn per batch
}
SLIP_MAX_M = 0.005  # the peg cannot slip further into the hand than this


@dataclass(frozen=True)
class Profile:
    """A profile's ranges (key -> (low, high)); empty: the nominal cell."""

    name: str = "nominal"
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, name: str, data: Mapping[str, Any] | None) -> Profile:
        """From the config's ``profiles[name]`` (None-valued keys are not drawn)."""
        known = KEYS.keys() | SENSOR_KEYS.keys()
        ranges = {}
        for k, v in (data or {}).items():
            if k not in known:
                raise ValueError(f"unknown profile key {k!r}")
            if v is not None:
                lo, hi = (float(x) for x in v)
                if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                    raise ValueError(f"{k}: must be a finite range [low, high], got {list(v)}")
                ranges[k] = (lo, hi)
        return cls(name, ranges)

    def draw(self, seed: int, sensors: list[str]) -> Draw:
        """The episode's values, from ``seed`` (every key in a fixed order, drawn or not, so
        adding a key to a profile does not change the others' draws)."""
        rng = np.random.default_rng([int(seed), 2])
        values: dict[str, tuple[float, ...]] = {}
        for k, n in KEYS.items():
            if k in LIGHT_KEYS:
                continue
            u = rng.random(n)
            if k in self.ranges:
                lo, hi = self.ranges[k]
                values[k] = tuple(float(lo + (hi - lo) * x) for x in u)
        per_sensor: dict[str, dict[str, tuple[float, ...]]] = {}
        for s in sensors:
            per_sensor[s] = {}
            for k, n in SENSOR_KEYS.items():
                u = rng.random(n)
                if k in self.ranges:
                    lo, hi = self.ranges[k]
                    per_sensor[s][k] = tuple(float(lo + (hi - lo) * x) for x in u)
        light = np.random.default_rng([int(seed), 5])
        for k in LIGHT_KEYS:
            u = light.random(KEYS[k])
            if k in self.ranges:
                lo, hi = self.ranges[k]
                values[k] = tuple(float(lo + (hi - lo) * x) for x in u)
        return Draw(self.name, int(seed), values, per_sensor)


@dataclass(frozen=True)
class Draw:
    """One episode's drawn parameters (part of its ground truth)."""

    profile: str
    seed: int
    values: Mapping[str, tuple[float, ...]]
    sensors: Mapping[str, Mapping[str, tuple[float, ...]]]

    def get(self, key: str, default: float | None = None) -> float | None:
        """A scalar key's value (``default`` if not drawn)."""
        v = self.values.get(key)
        return default if v is None else v[0]

    def vec(self, key: str, n: int) -> tuple[float, ...]:
        """A vector key's values (zeros if not drawn)."""
        return tuple(self.values.get(key, (0.0,) * n))

    def sensor(self, name: str, key: str, n: int, default: float = 0.0) -> tuple[float, ...]:
        """A sensor key's values for sensor ``name`` (``default`` each if not drawn)."""
        return tuple(self.sensors.get(name, {}).get(key, (default,) * n))

    @property
    def empty(self) -> bool:
        return not self.values and not any(self.sensors.values())

    def flat(self) -> dict[str, tuple[float, ...]]:
        """The protocol's form (``sim.injection.profile``): ``KEY`` and ``SENSOR.KEY`` -> values."""
        out = {k: tuple(v) for k, v in self.values.items()}
        for s, d in self.sensors.items():
            out.update({f"{s}.{k}": tuple(v) for k, v in d.items()})
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"profile", "seed", key: [...], "sensors": {name: {key: [...]}}}``."""
        out: dict[str, Any] = {"profile": self.profile, "seed": self.seed}
        out.update({k: list(v) for k, v in self.values.items()})
        out["sensors"] = {s: {k: list(v) for k, v in d.items()} for s, d in self.sensors.items() if d}
        return out


NOMINAL = Profile()
