"""Injected errors of one cycle, made concrete from the cell's error spec and the cycle's seed."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from sim.config import CellConfig, ErrorConfig


@dataclass(frozen=True)
class CycleErrors:
    """The errors actually present in a cycle (what ground truth reports)."""

    seed: int
    target_offset: tuple[float, float]  # in the hole plane (u, v), m
    error_position: int | None
    grasp_offset: tuple[float, float]  # in the hand's x/y, m
    grasp_angle: float  # rad, about grasp_angle_axis of the hand
    grasp_angle_axis: str
    bad_part: str
    bad_part_amount: float
    friction: float
    clearance: float
    sensor_bias: dict[str, tuple[float, ...]]

    def to_dict(self) -> dict:
        """Plain values for the bus (angles in degrees, as in the cell file)."""
        d = asdict(self)
        d["grasp_angle_deg"] = math.degrees(d.pop("grasp_angle"))
        d["target_offset"] = list(self.target_offset)
        d["grasp_offset"] = list(self.grasp_offset)
        d["sensor_bias"] = {k: list(v) for k, v in self.sensor_bias.items()}
        return d


def resolve(cell: CellConfig, errors: ErrorConfig, seed: int) -> tuple[CycleErrors, np.random.Generator]:
    """Draw the cycle's random values; the returned generator then feeds the sensor noise."""
    rng = np.random.default_rng(seed)
    r = errors.randomize
    friction = float(rng.uniform(*r.friction)) if r.friction else cell.sim.friction
    clearance = float(rng.uniform(*r.clearance)) if r.clearance else cell.sim.hole.clearance
    bias = {}
    for s in cell.sensors:
        b = np.zeros(6)
        if r.sensor_bias_force_std > 0 or r.sensor_bias_torque_std > 0:
            b = rng.standard_normal(6) * np.array([r.sensor_bias_force_std] * 3 + [r.sensor_bias_torque_std] * 3)
        bias[s.name] = tuple(float(x) for x in b)
    offset = errors.target_offset
    if errors.error_position is not None:
        th = math.radians(45.0 * errors.error_position)
        offset = (errors.error_radius * math.cos(th), errors.error_radius * math.sin(th))
    out = CycleErrors(
        seed=seed,
        target_offset=(float(offset[0]), float(offset[1])),
        error_position=errors.error_position,
        grasp_offset=tuple(errors.grasp_offset),  # type: ignore[arg-type]
        grasp_angle=errors.grasp_angle,
        grasp_angle_axis=errors.grasp_angle_axis,
        bad_part=errors.bad_part,
        bad_part_amount=errors.bad_part_amount,
        friction=friction,
        clearance=clearance,
        sensor_bias=bias,
    )
    return out, rng
