"""The ``hardware:`` block of a cell file (arms, sensors, camera) and its ``sim:`` physics block.

Every value is checked when the file is read; a bad one is reported as
``FILE:LINE: hardware.sim.peg.size: <reason>`` (:class:`~sim.yamlload.SimConfigError`).
Lengths are in metres, angles in degrees in the file and radians in memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sim.yamlload import LineDict, SimConfigError, load_yaml

PEG_SHAPES = ("square", "round")
BAD_PARTS = ("none", "oversize", "bent")


@dataclass(frozen=True)
class HomePose:
    """A TCP pose given as a position and the world directions of the TCP z and x axes."""

    position: tuple[float, float, float]
    z_axis: tuple[float, float, float]
    x_axis: tuple[float, float, float]


@dataclass(frozen=True)
class ArmConfig:
    """One Panda: where it stands, what it holds, and its home TCP pose."""

    name: str
    base_position: tuple[float, float, float]
    base_yaw: float
    holds: str  # "peg" or "hole_part"
    home: HomePose


@dataclass(frozen=True)
class SensorConfig:
    """A 6-axis F/T sensor: at the wrist of ``arm`` or under the fixture (``arm`` is None)."""

    name: str
    arm: str | None


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera looking at the parts."""

    name: str
    width: int
    height: int
    fov: float
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    near: float = 0.05
    far: float = 3.0


@dataclass(frozen=True)
class PegConfig:
    """The peg: ``size`` is the side (square) or the diameter (round)."""

    shape: str
    size: float
    length: float
    mass: float
    grasp_from_top: float


@dataclass(frozen=True)
class HoleConfig:
    """The hole: total clearance (hole size minus peg size), rim chamfer and depth."""

    clearance: float
    chamfer: float
    depth: float


@dataclass(frozen=True)
class HolePartConfig:
    """The part with the hole: a plate on the fixture, or a block held by an arm."""

    mount: str  # "fixture" or an arm name
    size: tuple[float, float]
    thickness: float
    mass: float
    position: tuple[float, float, float]  # fixture only: bottom centre of the plate
    standoff: float  # held only: distance from the holding TCP to the part's back face


@dataclass(frozen=True)
class NoiseConfig:
    """White Gaussian sensor noise (standard deviations) added to each 1 kHz sample."""

    force_std: float
    torque_std: float


@dataclass(frozen=True)
class Randomize:
    """Per-cycle randomisation ranges, drawn from the cycle's seed (uniform unless stated)."""

    hole_offset_m: tuple[float, float] | None = None  # each of x, y uniform in [lo, hi]
    friction: tuple[float, float] | None = None
    clearance_m: tuple[float, float] | None = None
    sensor_bias_force_std: float = 0.0  # N, Gaussian per axis
    sensor_bias_torque_std: float = 0.0  # Nm, Gaussian per axis


@dataclass(frozen=True)
class ErrorConfig:
    """Injected errors of the seeds' experiments (all zero: a nominal cycle).

    ``hole_offset_m`` is the hole's position error in its plane: world [x, y] when the hole
    faces up (the fixture cell); ``error_position`` (0..7), when set, replaces it with seed
    002's peg error ``e`` of ``error_radius_m`` at ``error_position * 45`` degrees (the hole
    is then at ``-e``). Grasp errors are in the TCP
    frame: an offset (m) and a rotation vector (rad).
    """

    hole_offset_m: tuple[float, float] = (0.0, 0.0)
    error_position: int | None = None
    error_radius_m: float = 0.004
    grasp_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grasp_angle_offset_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bad_part: str = "none"
    bad_part_amount_m: float = 0.0
    randomize: Randomize = field(default_factory=Randomize)


@dataclass(frozen=True)
class SimConfig:
    """Physics and publishing parameters of the simulated cell."""

    timestep: float
    solver_iterations: int
    gravity: float
    seed: int
    friction: float
    peg: PegConfig
    hole: HoleConfig
    hole_part: HolePartConfig
    noise: NoiseConfig
    sensor_batch: int
    state_rate: float
    max_speed: float
    max_angular_speed: float
    errors: ErrorConfig


@dataclass(frozen=True)
class CellConfig:
    """A whole simulated cell: hardware plus its physics."""

    name: str
    path: Path | None
    arms: tuple[ArmConfig, ...]
    sensors: tuple[SensorConfig, ...]
    camera: CameraConfig
    sim: SimConfig

    def arm(self, name: str) -> ArmConfig:
        """The arm called ``name``."""
        for a in self.arms:
            if a.name == name:
                return a
        raise KeyError(name)

    def with_errors(self, errors: ErrorConfig) -> CellConfig:
        """A copy of this cell with other injected errors."""
        return replace(self, sim=replace(self.sim, errors=errors))


class _Node:
    """A located view on one YAML mapping, for reading typed values with one-line errors."""

    def __init__(self, data: Any, where: str, src: str, line: int | None) -> None:
        self.where, self.src, self.line = where, src, line
        if not isinstance(data, dict):
            self.fail(self.where, f"must be a mapping, got {type(data).__name__}")
        self.data = data
        self.used: set[str] = set()

    def fail(self, key: str, message: str, line: int | None = None) -> None:
        ln = line if line is not None else self.line
        loc = f"{self.src}:{ln}" if ln is not None else self.src
        raise SimConfigError(f"{loc}: {key}: {message}")

    def key_line(self, key: str) -> int | None:
        lines = getattr(self.data, "lines", None) if isinstance(self.data, LineDict) else None
        return (lines or {}).get(key, self.line)

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ..., required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required or default is ...:
                self.fail(self.path(key), "missing")
            return default
        return self.data[key]

    def child(self, key: str, default: Any = ...) -> _Node:
        value = self.raw(key, default)
        return _Node(value if value is not None else {}, self.path(key), self.src, self.key_line(key))

    def number(self, key: str, default: Any = ..., lo: float = -math.inf, hi: float = math.inf) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            self.fail(self.path(key), f"must be a number, got {value!r}", self.key_line(key))
        if not lo <= value <= hi:
            self.fail(self.path(key), f"must be in [{lo}, {hi}], got {value}", self.key_line(key))
        return float(value)

    def integer(self, key: str, default: Any = ..., lo: int = -(2**63), hi: int = 2**63 - 1) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(self.path(key), f"must be an integer, got {value!r}", self.key_line(key))
        if not lo <= value <= hi:
            self.fail(self.path(key), f"must be in [{lo}, {hi}], got {value}", self.key_line(key))
        return int(value)

    def vector(self, key: str, n: int, default: Any = ..., lo: float = -math.inf, hi: float = math.inf) -> tuple[float, ...]:
        value = self.raw(key, default)
        ok = isinstance(value, list | tuple) and len(value) == n and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi
            for v in value
        )
        if not ok:
            self.fail(self.path(key), f"must be a list of {n} numbers in [{lo}, {hi}], got {value!r}", self.key_line(key))
        return tuple(float(v) for v in value)

    def choice(self, key: str, options: tuple[str, ...], default: Any = ...) -> str:
        value = self.raw(key, default)
        if value not in options:
            self.fail(self.path(key), f"must be one of {', '.join(options)}, got {value!r}", self.key_line(key))
        return str(value)

    def name(self, key: str, default: Any = ...) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str) or not value.isidentifier():
            self.fail(self.path(key), f"must be a name of letters, digits and _, got {value!r}", self.key_line(key))
        return value

    def range_(self, key: str, lo: float, hi: float) -> tuple[float, float] | None:
        if self.raw(key, None) is None:
            return None
        a, b = self.vector(key, 2, lo=lo, hi=hi)
        if a > b:
            self.fail(self.path(key), f"range must be [low, high], got [{a}, {b}]", self.key_line(key))
        return (a, b)

    def done(self) -> None:
        extra = [k for k in self.data if k not in self.used]
        if extra:
            k = str(extra[0])
            self.fail(self.path(k), "unknown key", self.key_line(k))


def _unit(node: _Node, key: str) -> tuple[float, float, float]:
    v = node.vector(key, 3, lo=-1.0, hi=1.0)
    norm = math.sqrt(sum(c * c for c in v))
    if abs(norm - 1.0) > 1e-3:
        node.fail(node.path(key), f"must be a unit vector, got length {norm:.4f}", node.key_line(key))
    return v  # type: ignore[return-value]


def parse_errors(node: _Node) -> ErrorConfig:
    """Read an ``errors:`` mapping of a cell file."""
    rnd = node.child("randomize", {})
    randomize = Randomize(
        hole_offset_m=rnd.range_("hole_offset_m", -0.05, 0.05),
        friction=rnd.range_("friction", 0.0, 5.0),
        clearance_m=rnd.range_("clearance_m", 0.0, 0.002),
        sensor_bias_force_std=rnd.number("sensor_bias_force_std", 0.0, 0.0, 50.0),
        sensor_bias_torque_std=rnd.number("sensor_bias_torque_std", 0.0, 0.0, 5.0),
    )
    rnd.done()
    pos = node.raw("error_position", None)
    if pos is not None:
        pos = node.integer("error_position", lo=0, hi=7)
    angle = node.vector("grasp_angle_offset_deg", 3, (0.0, 0.0, 0.0), lo=-28.0, hi=28.0)
    out = ErrorConfig(
        hole_offset_m=node.vector("hole_offset_m", 2, (0.0, 0.0), lo=-0.05, hi=0.05),  # type: ignore[arg-type]
        error_position=pos,
        error_radius_m=node.number("error_radius_m", 0.004, 0.0, 0.035),
        grasp_offset_m=node.vector("grasp_offset_m", 3, (0.0, 0.0, 0.0), lo=-0.02, hi=0.02),  # type: ignore[arg-type]
        grasp_angle_offset_rad=tuple(math.radians(a) for a in angle),  # type: ignore[arg-type]
        bad_part=node.choice("bad_part", BAD_PARTS, "none"),
        bad_part_amount_m=node.number("bad_part_amount_m", 0.0, 0.0, 0.02),
        randomize=randomize,
    )
    node.done()
    return out


def _parse_sim(node: _Node, arm_names: set[str]) -> SimConfig:
    peg_n = node.child("peg")
    peg = PegConfig(
        shape=peg_n.choice("shape", PEG_SHAPES, "square"),
        size=peg_n.number("size", 0.03, 0.005, 0.08),
        length=peg_n.number("length", 0.06, 0.02, 0.15),
        mass=peg_n.number("mass", 0.1, 0.001, 2.0),
        grasp_from_top=peg_n.number("grasp_from_top", 0.015, 0.0, 0.1),
    )
    peg_n.done()
    if peg.grasp_from_top >= peg.length:
        peg_n.fail(peg_n.path("grasp_from_top"), "must be less than the peg length", peg_n.key_line("grasp_from_top"))
    hole_n = node.child("hole")
    hole = HoleConfig(
        clearance=hole_n.number("clearance", 0.0003, 0.0, 0.002),
        chamfer=hole_n.number("chamfer", 0.0015, 0.0, 0.005),
        depth=hole_n.number("depth", 0.02, 0.005, 0.1),
    )
    hole_n.done()
    part_n = node.child("hole_part")
    mount = part_n.name("mount", "fixture")
    if mount != "fixture" and mount not in arm_names:
        part_n.fail(part_n.path("mount"), f"must be 'fixture' or an arm name ({', '.join(sorted(arm_names))})", part_n.key_line("mount"))
    part = HolePartConfig(
        mount=mount,
        size=part_n.vector("size", 2, (0.2, 0.2), lo=0.02, hi=1.0),  # type: ignore[arg-type]
        thickness=part_n.number("thickness", 0.03, 0.006, 0.2),
        mass=part_n.number("mass", 2.0, 0.01, 50.0),
        position=part_n.vector("position", 3, (0.5, 0.0, 0.0), lo=-3.0, hi=3.0),  # type: ignore[arg-type]
        standoff=part_n.number("standoff", 0.01, 0.0, 0.2),
    )
    part_n.done()
    if hole.depth > part.thickness - 0.002:
        hole_n.fail(hole_n.path("depth"), f"must leave a 2 mm floor in the {part.thickness} m thick part", hole_n.key_line("depth"))
    opening = peg.size + hole.clearance + 2 * hole.chamfer
    if opening > min(part.size) - 0.01:
        part_n.fail(part_n.path("size"), "too small for the hole (5 mm of wall needed)", part_n.key_line("size"))
    noise_n = node.child("noise", {})
    noise = NoiseConfig(
        force_std=noise_n.number("force_std", 0.4, 0.0, 50.0),
        torque_std=noise_n.number("torque_std", 0.0067, 0.0, 5.0),
    )
    noise_n.done()
    errors = parse_errors(node.child("errors", {}))
    out = SimConfig(
        timestep=node.number("timestep", 0.001, 1e-4, 0.01),
        solver_iterations=node.integer("solver_iterations", 30, 1, 500),
        gravity=node.number("gravity", 9.81, 0.0, 20.0),
        seed=node.integer("seed", 0, 0, 2**32 - 1),
        friction=node.number("friction", 0.5, 0.0, 2.0),
        peg=peg,
        hole=hole,
        hole_part=part,
        noise=noise,
        sensor_batch=node.integer("sensor_batch", 10, 1, 1000),
        state_rate=node.number("state_rate_hz", 100.0, 1.0, 1000.0),
        max_speed=node.number("max_speed", 0.1, 0.001, 1.0),
        max_angular_speed=math.radians(node.number("max_angular_speed_deg", 45.0, 1.0, 360.0)),
        errors=errors,
    )
    node.done()
    return out


def parse_cell(data: Any, src: str, path: Path | None = None) -> CellConfig:
    """Build a :class:`CellConfig` from the loaded YAML of a cell file (only ``hardware:`` is read)."""
    top = _Node(data, "", src, 1)
    if not top.has("hardware"):
        top.fail("hardware", "missing")
    name = Path(src).stem
    hw = top.child("hardware")
    arms_raw = hw.raw("arms")
    if not isinstance(arms_raw, list) or not 1 <= len(arms_raw) <= 2:
        hw.fail(hw.path("arms"), "must be a list of one or two arms", hw.key_line("arms"))
    arms = []
    for i, a in enumerate(arms_raw):
        an = _Node(a, f"hardware.arms[{i}]", src, hw.key_line("arms"))
        home_n = an.child("home")
        home = HomePose(
            position=home_n.vector("position", 3, lo=-3.0, hi=3.0),  # type: ignore[arg-type]
            z_axis=_unit(home_n, "z_axis"),
            x_axis=_unit(home_n, "x_axis"),
        )
        if abs(sum(p * q for p, q in zip(home.z_axis, home.x_axis, strict=True))) > 1e-3:
            home_n.fail(home_n.path("x_axis"), "must be orthogonal to z_axis", home_n.key_line("x_axis"))
        home_n.done()
        arms.append(
            ArmConfig(
                name=an.name("name"),
                base_position=an.vector("base_position", 3, (0.0, 0.0, 0.0), lo=-3.0, hi=3.0),  # type: ignore[arg-type]
                base_yaw=math.radians(an.number("base_yaw_deg", 0.0, -360.0, 360.0)),
                holds=an.choice("holds", ("peg", "hole_part")),
                home=home,
            )
        )
        an.done()
    names = [a.name for a in arms]
    if len(set(names)) != len(names):
        hw.fail(hw.path("arms"), "arm names must be unique", hw.key_line("arms"))
    if sum(a.holds == "peg" for a in arms) != 1:
        hw.fail(hw.path("arms"), "exactly one arm must hold the peg", hw.key_line("arms"))
    sensors_raw = hw.raw("ft_sensors")
    if not isinstance(sensors_raw, list) or not sensors_raw:
        hw.fail(hw.path("ft_sensors"), "must be a non-empty list", hw.key_line("ft_sensors"))
    sensors = []
    for i, s in enumerate(sensors_raw):
        sn = _Node(s, f"hardware.ft_sensors[{i}]", src, hw.key_line("ft_sensors"))
        mount = sn.name("mount")
        if mount != "fixture" and mount not in names:
            sn.fail(sn.path("mount"), f"must be 'fixture' or an arm name ({', '.join(names)})")
        sensors.append(SensorConfig(name=sn.name("name"), arm=None if mount == "fixture" else mount))
        sn.done()
    if len({s.name for s in sensors}) != len(sensors):
        hw.fail(hw.path("ft_sensors"), "sensor names must be unique", hw.key_line("ft_sensors"))
    cam_n = hw.child("camera")
    camera = CameraConfig(
        name=cam_n.name("name", "camera"),
        width=cam_n.integer("width", 320, 16, 1920),
        height=cam_n.integer("height", 240, 16, 1080),
        fov=math.radians(cam_n.number("fov_deg", 45.0, 5.0, 150.0)),
        eye=cam_n.vector("eye", 3, lo=-5.0, hi=5.0),  # type: ignore[arg-type]
        target=cam_n.vector("target", 3, lo=-5.0, hi=5.0),  # type: ignore[arg-type]
        up=cam_n.vector("up", 3, (0.0, 0.0, 1.0), lo=-1.0, hi=1.0),  # type: ignore[arg-type]
    )
    cam_n.done()
    sim = _parse_sim(hw.child("sim"), set(names))
    fixture_sensors = [s for s in sensors if s.arm is None]
    if fixture_sensors and sim.hole_part.mount != "fixture":
        hw.fail(hw.path("ft_sensors"), "a fixture sensor needs hardware.sim.hole_part.mount: fixture", hw.key_line("ft_sensors"))
    holders = [a for a in arms if a.holds == "hole_part"]
    if sim.hole_part.mount == "fixture" and holders:
        hw.fail(hw.path("arms"), "an arm holds the hole part but hole_part.mount is fixture", hw.key_line("arms"))
    if sim.hole_part.mount != "fixture" and (not holders or holders[0].name != sim.hole_part.mount):
        hw.fail(hw.path("arms"), f"arm {sim.hole_part.mount} must have holds: hole_part", hw.key_line("arms"))
    hw.done()
    return CellConfig(name=name, path=path, arms=tuple(arms), sensors=tuple(sensors), camera=camera, sim=sim)


def load_cell(path: str | Path) -> CellConfig:
    """Read a cell file; a bad file raises one-line :class:`SimConfigError` naming file, line, key."""
    path = Path(path)
    return parse_cell(load_yaml(path), str(path), path)
