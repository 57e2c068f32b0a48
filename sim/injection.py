"""Injected errors of one cycle, made concrete from the cell's error spec and the cycle's seed.

The values are drawn in a fixed order from ``numpy.random.default_rng(seed)``: hole offset
(if randomised), friction, clearance, then each sensor's bias; the same generator then feeds
the sensor noise. Overrides (a runtime ``sim.inject``) replace drawn values after drawing,
so they never shift the random stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from sim.config import CellConfig, ErrorConfig
from sim.profile import Draw


@dataclass(frozen=True)
class CycleErrors:
    """The errors actually present in a cycle (what ground truth reports)."""

    seed: int
    hole_offset_m: tuple[float, float]  # in the hole plane (world x, y for the fixture cell)
    grasp_offset_m: tuple[float, float, float]  # TCP frame
    grasp_angle_offset_rad: tuple[float, float, float]  # rotation vector, TCP frame
    bad_part: str  # none | oversize | bent
    bad_part_amount_m: float
    friction: float
    clearance_m: float
    sensor_bias: dict[str, tuple[float, ...]]
    #: the randomisation profile's draws (None: nominal); their offsets, friction, clearance
    #: and bias are already in the fields above
    draw: Draw | None = None

    def injection_fields(self) -> dict[str, Any]:
        """The fields of the protocol's ``sim.injection`` message."""
        return {
            "seed": self.seed,
            "hole_offset_m": tuple(self.hole_offset_m),
            "grasp_offset_m": tuple(self.grasp_offset_m),
            "grasp_angle_offset_rad": tuple(self.grasp_angle_offset_rad),
            "bad_part": self.bad_part != "none",
            "friction": self.friction,
            "clearance_m": self.clearance_m,
            "sensor_bias": {k: tuple(v) for k, v in self.sensor_bias.items()},
            "profile": self.draw.flat() if self.draw is not None else {},
        }


def resolve(cell: CellConfig, errors: ErrorConfig, seed: int, overrides: dict[str, Any] | None = None) -> CycleErrors:
    """Draw the cycle's random values from ``seed``, then apply ``overrides`` (protocol names)."""
    rng = np.random.default_rng(seed)
    r = errors.randomize
    offset = errors.hole_offset_m
    if errors.error_position is not None:
        # seed 002's e (eq. 1-3) is the peg's error: the peg ends up at e from the hole, so
        # the hole is at -e from where the controller believes it is
        th = math.radians(45.0 * errors.error_position)
        offset = (-errors.error_radius_m * math.cos(th), -errors.error_radius_m * math.sin(th))
    if r.hole_offset_m:
        offset = (float(rng.uniform(*r.hole_offset_m)), float(rng.uniform(*r.hole_offset_m)))
    friction = float(rng.uniform(*r.friction)) if r.friction else cell.sim.friction
    clearance = float(rng.uniform(*r.clearance_m)) if r.clearance_m else cell.sim.hole.clearance
    bias = {}
    scale = np.array([r.sensor_bias_force_std] * 3 + [r.sensor_bias_torque_std] * 3)
    for s in cell.sensors:
        b = rng.standard_normal(6) * scale if scale.any() else np.zeros(6)
        bias[s.name] = tuple(float(x) for x in b)
    out = CycleErrors(
        seed=seed,
        hole_offset_m=(float(offset[0]), float(offset[1])),
        grasp_offset_m=tuple(float(x) for x in errors.grasp_offset_m),  # type: ignore[arg-type]
        grasp_angle_offset_rad=tuple(float(x) for x in errors.grasp_angle_offset_rad),  # type: ignore[arg-type]
        bad_part=errors.bad_part,
        bad_part_amount_m=errors.bad_part_amount_m,
        friction=friction,
        clearance_m=clearance,
        sensor_bias=bias,
    )
    if overrides:
        ov = dict(overrides)
        if "bad_part" in ov:
            want = ov.pop("bad_part")
            kind = errors.bad_part if errors.bad_part != "none" else errors.bad_part_kind
            ov["bad_part"] = kind if want else "none"
        if "sensor_bias" in ov:
            unknown = sorted(set(ov["sensor_bias"]) - set(bias))
            if unknown:
                raise ValueError(f"sensor_bias.{unknown[0]}: no such sensor (have {', '.join(sorted(bias))})")
            ov["sensor_bias"] = {**bias, **{k: tuple(v) for k, v in ov["sensor_bias"].items()}}
        for k in ("hole_offset_m", "grasp_offset_m", "grasp_angle_offset_rad"):
            if k in ov:
                ov[k] = tuple(float(x) for x in ov[k])
        if "clearance_m" in ov and ov["clearance_m"] > 0.002:
            raise ValueError(f"clearance_m: at most 0.002 m in this sim, got {ov['clearance_m']}")
        out = replace(out, **ov)
    return _with_profile(cell, out, overrides or {})


def _with_profile(cell: CellConfig, e: CycleErrors, overrides: dict[str, Any]) -> CycleErrors:
    """Add the profile's draws: fixture and grasp pose errors on top of the injected ones (an
    override states the injected error, the profile's is beyond it), friction and clearance
    unless overridden, F/T bias on top of the cycle's."""
    d = cell.sim.profile.draw(e.seed, [s.name for s in cell.sensors])
    if d.empty:
        return e
    fx, g, a = d.vec("fixture_offset_m", 2), d.vec("grasp_offset_m", 3), d.vec("grasp_angle_deg", 3)
    bias = {}
    for name, b in e.sensor_bias.items():
        extra = d.sensor(name, "ft_bias_force_n", 3) + d.sensor(name, "ft_bias_torque_nm", 3)
        bias[name] = tuple(float(x + y) for x, y in zip(b, extra, strict=True))
    upd: dict[str, Any] = {
        "hole_offset_m": (e.hole_offset_m[0] + fx[0], e.hole_offset_m[1] + fx[1]),
        "grasp_offset_m": tuple(x + y for x, y in zip(e.grasp_offset_m, g, strict=True)),
        "grasp_angle_offset_rad": tuple(x + math.radians(y) for x, y in zip(e.grasp_angle_offset_rad, a, strict=True)),
        "sensor_bias": bias,
        "draw": d,
    }
    if "friction" not in overrides and "friction" in d.values:
        upd["friction"] = d.get("friction")
    if "clearance_m" not in overrides and "clearance_m" in d.values:
        upd["clearance_m"] = d.get("clearance_m")
    return replace(e, **upd)


def noise_rng(seed: int) -> np.random.Generator:
    """The generator of a cycle's sensor noise (independent of what the errors drew)."""
    return np.random.default_rng([seed, 1])
