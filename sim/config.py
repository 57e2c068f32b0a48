"""The simulated cell's configuration: dataclasses built from the controller's validated JSON.

The cell file is read and checked by the controller's schema (``controller.cellschema``, with
``FILE:LINE:COL`` errors); the controller hands the simulator the result as JSON::

    {"format": "petricell.sim/1", "cell": NAME, "cell_id": ID, "source": CELL.yaml,
     "bus": {...the cell's bus: block...},
     "hardware": {"arms": [...], "ft_sensors": [...], "camera": {...}, "sim": {...}}}

with every default filled in (``cell sim CELL.yaml --print-config`` shows it). This module only
builds dataclasses from it, checking lightly that each key is there with the right kind of
value; a bad one is one line ``FILE: hardware.sim.peg.size: message``
(:class:`SimConfigError`). Lengths are in metres, angles in degrees in the file and radians
in memory.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sim.profile import NOMINAL, Profile

FORMAT = "petricell.sim/1"
PEG_SHAPES = ("square", "round", "ring")
BAD_PARTS = ("none", "oversize", "bent")


class SimConfigError(ValueError):
    """A bad simulator configuration: one line naming the file and the key."""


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
class LugConfig:
    """A ring's two lugs, on opposite sides (:func:`sim.parts.build_peg` says where): width
    (tangential), reach (radial, beyond the ring's surface), height, and their lower face's
    height above the ring's tip."""

    width: float
    reach: float
    height: float
    from_tip: float


@dataclass(frozen=True)
class PegConfig:
    """The peg: ``size`` is the side (square) or the diameter (round, ring); a ring has lugs."""

    shape: str
    size: float
    length: float
    mass: float
    grasp_from_top: float
    lugs: LugConfig | None = None


@dataclass(frozen=True)
class HoleConfig:
    """The hole: total clearance (hole size minus peg size), rim chamfer and depth."""

    clearance: float
    chamfer: float
    depth: float
    notch_depth: float = 0.0  # a ring's lug notches, below the rim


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
    bad_part_kind: str = "oversize"  # the bad part an injection asks for when bad_part is none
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
    profile: Profile = NOMINAL  # the randomisation profile in use (sim/profile.py)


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


class _Reader:
    """Typed reads from one mapping of the JSON config, each failure one located line."""

    def __init__(self, data: Any, where: str, src: str) -> None:
        self.where, self.src = where, src
        if not isinstance(data, Mapping):
            self.fail("", f"must be a mapping, got {type(data).__name__}")
        self.data = data

    def fail(self, key: str, message: str) -> None:
        raise SimConfigError(f"{self.src}: {self.path(key) or '(top level)'}: {message}")

    def path(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.where}[{key}]"
        return f"{self.where}.{key}" if self.where and key else self.where or key

    def raw(self, key: str) -> Any:
        if key not in self.data:
            self.fail(key, "missing")
        return self.data[key]

    def child(self, key: str) -> _Reader:
        return _Reader(self.raw(key), self.path(key), self.src)

    def items(self, key: str) -> list[_Reader]:
        value = self.raw(key)
        if not isinstance(value, list):
            self.fail(key, f"must be a list, got {type(value).__name__}")
        return [_Reader(v, f"{self.path(key)}[{i}]", self.src) for i, v in enumerate(value)]

    def number(self, key: str) -> float:
        value = self.raw(key)
        if not _is_number(value):
            self.fail(key, f"must be a finite number, got {value!r}")
        return float(value)

    def positive(self, key: str) -> float:
        value = self.number(key)
        if value <= 0:
            self.fail(key, f"must be positive, got {value}")
        return value

    def integer(self, key: str, lo: int = 0) -> int:
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            self.fail(key, f"must be an integer >= {lo}, got {value!r}")
        return int(value)

    def vector(self, key: str, n: int) -> tuple[float, ...]:
        value = self.raw(key)
        if not (isinstance(value, list | tuple) and len(value) == n and all(_is_number(v) for v in value)):
            self.fail(key, f"must be a list of {n} finite numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def range_(self, key: str) -> tuple[float, float] | None:
        if self.raw(key) is None:
            return None
        return self.vector(key, 2)  # type: ignore[return-value]

    def choice(self, key: str, options: tuple[str, ...]) -> str:
        value = self.raw(key)
        if value not in options:
            self.fail(key, f"must be one of {', '.join(options)}, got {value!r}")
        return str(value)

    def text(self, key: str) -> str:
        value = self.raw(key)
        if not isinstance(value, str) or not value:
            self.fail(key, f"must be a non-empty string, got {value!r}")
        return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _errors(r: _Reader) -> ErrorConfig:
    rnd = r.child("randomize")
    pos = r.raw("error_position")
    return ErrorConfig(
        hole_offset_m=r.vector("hole_offset_m", 2),  # type: ignore[arg-type]
        error_position=None if pos is None else r.integer("error_position"),
        error_radius_m=r.number("error_radius_m"),
        grasp_offset_m=r.vector("grasp_offset_m", 3),  # type: ignore[arg-type]
        grasp_angle_offset_rad=tuple(math.radians(a) for a in r.vector("grasp_angle_offset_deg", 3)),  # type: ignore[arg-type]
        bad_part=r.choice("bad_part", BAD_PARTS),
        bad_part_amount_m=r.number("bad_part_amount_m"),
        bad_part_kind=r.choice("bad_part_kind", BAD_PARTS[1:]) if "bad_part_kind" in r.data else "oversize",
        randomize=Randomize(
            hole_offset_m=rnd.range_("hole_offset_m"),
            friction=rnd.range_("friction"),
            clearance_m=rnd.range_("clearance_m"),
            sensor_bias_force_std=rnd.number("sensor_bias_force_std"),
            sensor_bias_torque_std=rnd.number("sensor_bias_torque_std"),
        ),
    )


def _peg(peg: _Reader) -> PegConfig:
    shape = peg.choice("shape", PEG_SHAPES)
    lugs = None
    if shape == "ring":
        lug = peg.child("lugs")
        lugs = LugConfig(width=lug.positive("width"), reach=lug.positive("reach"), height=lug.positive("height"),
                         from_tip=lug.positive("from_tip"))
    return PegConfig(shape=shape, size=peg.positive("size"), length=peg.positive("length"), mass=peg.positive("mass"),
                     grasp_from_top=peg.number("grasp_from_top"), lugs=lugs)


def _hole(hole: _Reader) -> HoleConfig:
    # the checks across keys (a ring's notches against its lugs) are the cell schema's
    # (controller.cellschema.hardware.sim_problems), like every other one of this block
    return HoleConfig(clearance=hole.number("clearance"), chamfer=hole.number("chamfer"), depth=hole.positive("depth"),
                      notch_depth=hole.number("notch_depth") if "notch_depth" in hole.data else 0.0)


def _sim(r: _Reader) -> SimConfig:
    peg, hole, part, noise = r.child("peg"), r.child("hole"), r.child("hole_part"), r.child("noise")
    return SimConfig(
        timestep=r.positive("timestep"),
        solver_iterations=r.integer("solver_iterations", 1),
        gravity=r.number("gravity"),
        seed=r.integer("seed"),
        friction=r.number("friction"),
        peg=_peg(peg),
        hole=_hole(hole),
        hole_part=HolePartConfig(mount=part.text("mount"), size=part.vector("size", 2),  # type: ignore[arg-type]
                                 thickness=part.positive("thickness"), mass=part.positive("mass"),
                                 position=part.vector("position", 3),  # type: ignore[arg-type]
                                 standoff=part.number("standoff")),
        noise=NoiseConfig(force_std=noise.number("force_std"), torque_std=noise.number("torque_std")),
        sensor_batch=r.integer("sensor_batch", 1),
        state_rate=r.positive("state_rate_hz"),
        max_speed=r.positive("max_speed"),
        max_angular_speed=math.radians(r.positive("max_angular_speed_deg")),
        errors=_errors(r.child("errors")),
        profile=_profile(r),
    )


def _profile(r: _Reader) -> Profile:
    """The profile named by ``profile`` in ``profiles`` (configs without them: nominal)."""
    name = r.data.get("profile", "nominal")
    profiles = r.data.get("profiles") or {}
    if not isinstance(profiles, Mapping):
        r.fail("profiles", f"must be a mapping, got {type(profiles).__name__}")
    if name == "nominal" and name not in profiles:
        return NOMINAL
    if name not in profiles:
        r.fail("profile", f"no profile {name!r} in profiles (have {', '.join(sorted(profiles)) or 'none'})")
    try:
        return Profile.from_dict(str(name), profiles[name])
    except (ValueError, TypeError) as exc:
        r.fail(f"profiles.{name}", str(exc))
        raise


def from_dict(data: Any, src: str = "<config>") -> CellConfig:
    """Build a :class:`CellConfig` from the controller's validated JSON (see the module doc)."""
    top = _Reader(data, "", src)
    fmt = top.raw("format")
    if fmt != FORMAT:
        top.fail("format", f"must be {FORMAT!r} (a config from another petricell version?), got {fmt!r}")
    hw = top.child("hardware")
    arms = []
    for a in hw.items("arms"):
        home = a.child("home")
        arms.append(ArmConfig(
            name=a.text("name"),
            base_position=a.vector("base_position", 3),  # type: ignore[arg-type]
            base_yaw=math.radians(a.number("base_yaw_deg")),
            holds=a.choice("holds", ("peg", "hole_part")),
            home=HomePose(position=home.vector("position", 3), z_axis=home.vector("z_axis", 3),  # type: ignore[arg-type]
                          x_axis=home.vector("x_axis", 3)),  # type: ignore[arg-type]
        ))
    if not arms:
        hw.fail("arms", "must not be empty")
    names = {a.name for a in arms}
    sensors = []
    for s in hw.items("ft_sensors"):
        mount = s.text("mount")
        if mount != "fixture" and mount not in names:
            s.fail("mount", f"must be 'fixture' or an arm name, got {mount!r}")
        sensors.append(SensorConfig(name=s.text("name"), arm=None if mount == "fixture" else mount))
    cam = hw.child("camera")
    camera = CameraConfig(
        name=cam.text("name"),
        width=cam.integer("width", 1),
        height=cam.integer("height", 1),
        fov=math.radians(cam.positive("fov_deg")),
        eye=cam.vector("eye", 3),  # type: ignore[arg-type]
        target=cam.vector("target", 3),  # type: ignore[arg-type]
        up=cam.vector("up", 3),  # type: ignore[arg-type]
    )
    source = data.get("source")
    return CellConfig(name=top.text("cell"), path=Path(source) if isinstance(source, str) else None,
                      arms=tuple(arms), sensors=tuple(sensors), camera=camera, sim=_sim(hw.child("sim")))


def read_config(path: str | Path) -> dict[str, Any]:
    """The JSON config at ``path`` (``-``: standard input) as a mapping; one-line errors."""
    src = "<stdin>" if str(path) == "-" else str(path)
    try:
        if str(path) == "-":
            import sys

            text = sys.stdin.read()
        else:
            text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise SimConfigError(f"{src}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SimConfigError(f"{src}: not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SimConfigError(f"{src}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise SimConfigError(f"{src}: (top level): must be a mapping, got {type(data).__name__}")
    return data


def load_config(path: str | Path) -> CellConfig:
    """Read a JSON config file (see the module doc) into a :class:`CellConfig`."""
    src = "<stdin>" if str(path) == "-" else str(path)
    return from_dict(read_config(path), src)
