"""The cell file's ``hardware:`` block, with the ``sim:`` block the simulator runs from.

Arms, sensors and the camera are read by whichever driver serves the cell; with a ``sim:``
block that driver is the simulator (``python -m sim``), which takes this block, validated and
with every default filled in, as JSON (:mod:`controller.simproc`). Its keys and ranges are
those of the simulated cell (docs/sim.md). Lengths are in metres, masses in kilograms,
angles in degrees. :func:`sim_problems` checks what one key cannot check alone (exactly one
arm holds the peg, the hole fits in its part, ...), each problem naming its key path.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$"


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def Num(lo: float, hi: float) -> Any:
    """A finite number (an int is taken too, a bool or a string is not) in ``[lo, hi]``."""
    return Annotated[float, Field(strict=True, ge=lo, le=hi, allow_inf_nan=False)]


def Int(lo: int, hi: int) -> Any:
    """An integer (not a bool) in ``[lo, hi]``."""
    return Annotated[int, Field(strict=True, ge=lo, le=hi)]


def _range(value: tuple[float, float]) -> tuple[float, float]:
    if value[0] > value[1]:
        raise ValueError(f"range must be [low, high], got [{value[0]}, {value[1]}]")
    return value


def _unit(value: tuple[float, float, float]) -> tuple[float, float, float]:
    norm = math.sqrt(sum(c * c for c in value))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"must be a unit vector, got length {norm:.4f}")
    return value


def Vec2(lo: float, hi: float) -> Any:
    n = Num(lo, hi)
    return tuple[n, n]


def Vec3(lo: float, hi: float) -> Any:
    n = Num(lo, hi)
    return tuple[n, n, n]


def Range(lo: float, hi: float) -> Any:
    return Annotated[Vec2(lo, hi), AfterValidator(_range)]


UnitVec = Annotated[Vec3(-1.0, 1.0), AfterValidator(_unit)]


# -- hardware ----------------------------------------------------------------------------------


class HomeSpec(Strict):
    """An arm's home TCP pose: a position and the world directions of the TCP z and x axes."""

    position: Vec3(-3.0, 3.0)
    z_axis: UnitVec
    x_axis: UnitVec


class ArmSpec(BaseModel):
    """An arm of the cell. The simulator reads the keys below; a real arm's driver may read
    keys of its own (allowed only without a ``sim:`` block)."""

    model_config = ConfigDict(extra="allow")
    name: str = Field(pattern=NAME_PATTERN)
    base_position: Vec3(-3.0, 3.0) = (0.0, 0.0, 0.0)
    base_yaw_deg: Num(-360.0, 360.0) = 0.0
    holds: Literal["peg", "hole_part"] | None = Field(default=None, description="sim: what the gripper holds")
    home: HomeSpec | None = None


class SensorSpec(BaseModel):
    """A 6-axis F/T sensor: ``mount`` is an arm name or ``fixture``."""

    model_config = ConfigDict(extra="allow")
    name: str = Field(pattern=NAME_PATTERN)
    mount: str = Field(pattern=NAME_PATTERN)


class CameraSpec(BaseModel):
    """A pinhole camera looking at the parts (``eye`` and ``target`` are needed by the sim)."""

    model_config = ConfigDict(extra="allow")
    name: str = Field(default="camera", pattern=NAME_PATTERN)
    width: Int(16, 1920) = 320
    height: Int(16, 1080) = 240
    fov_deg: Num(5.0, 150.0) = 45.0
    eye: Vec3(-5.0, 5.0) | None = None
    target: Vec3(-5.0, 5.0) | None = None
    up: Vec3(-1.0, 1.0) = (0.0, 0.0, 1.0)


# -- hardware.sim ------------------------------------------------------------------------------


class LugSpec(Strict):
    """A ring's two lugs (seed 000's copper sliding ring): boxes standing out of the ring on
    opposite sides (world +y and -y with the cells' home pose: docs/sim.md, "The ring"),
    ``reach`` beyond its surface, their lower face ``from_tip`` above the ring's tip; the hole
    part has a notch for each (``hole.notch_depth``)."""

    width: Num(0.001, 0.03) = 0.006
    reach: Num(0.001, 0.02) = 0.003
    height: Num(0.001, 0.03) = 0.005
    from_tip: Num(0.0, 0.1) = 0.0125


class PegSpec(Strict):
    """The peg: ``size`` is the side (square) or the diameter (round, ring). A ``ring`` is a
    round part with two lugs (``lugs``) that must enter their notches too: a multiple
    peg-in-hole."""

    shape: Literal["square", "round", "ring"] = "square"
    size: Num(0.005, 0.08) = 0.03
    length: Num(0.02, 0.15) = 0.06
    mass: Num(0.001, 2.0) = 0.1
    grasp_from_top: Num(0.0, 0.1) = 0.015
    lugs: LugSpec | None = Field(default=None, description="ring only: its two lugs")

    @model_validator(mode="after")
    def _lugs_of_a_ring(self) -> PegSpec:
        if self.shape == "ring" and self.lugs is None:
            raise ValueError("a ring needs its lugs: {width, reach, height, from_tip}")
        if self.shape != "ring" and self.lugs is not None:
            raise ValueError(f"lugs: only a ring has lugs (this peg is {self.shape})")
        return self


class HoleSpec(Strict):
    """The hole: total clearance (hole size minus peg size), rim chamfer and depth."""

    clearance: Num(0.0, 0.002) = 0.0003
    chamfer: Num(0.0, 0.005) = 0.0015
    depth: Num(0.005, 0.1) = 0.02
    notch_depth: Num(0.0, 0.1) = Field(default=0.0, description="ring: depth of the lugs' notches below the rim")


class HolePartSpec(Strict):
    """The part with the hole: a plate on the fixture, or a block held by an arm."""

    mount: str = Field(default="fixture", pattern=NAME_PATTERN)
    size: Vec2(0.02, 1.0) = (0.2, 0.2)
    thickness: Num(0.006, 0.2) = 0.03
    mass: Num(0.01, 50.0) = 2.0
    position: Vec3(-3.0, 3.0) = Field(default=(0.5, 0.0, 0.0), description="fixture: bottom centre of the plate")
    standoff: Num(0.0, 0.2) = Field(default=0.01, description="held: TCP to the part's back face")


class NoiseSpec(Strict):
    """White Gaussian sensor noise (standard deviations) added to each 1 kHz sample."""

    force_std: Num(0.0, 50.0) = 0.4
    torque_std: Num(0.0, 5.0) = 0.0067


class RandomizeSpec(Strict):
    """Per-cycle randomisation ranges ``[low, high]``, drawn from the cycle's seed."""

    hole_offset_m: Range(-0.05, 0.05) | None = None
    friction: Range(0.0, 5.0) | None = None
    clearance_m: Range(0.0, 0.002) | None = None
    sensor_bias_force_std: Num(0.0, 50.0) = 0.0
    sensor_bias_torque_std: Num(0.0, 5.0) = 0.0


class SimErrorsSpec(Strict):
    """Injected errors of the seeds' experiments (all zero: a nominal cycle)."""

    hole_offset_m: Vec2(-0.05, 0.05) = (0.0, 0.0)
    error_position: Int(0, 7) | None = None
    error_radius_m: Num(0.0, 0.035) = 0.004
    grasp_offset_m: Vec3(-0.02, 0.02) = (0.0, 0.0, 0.0)
    grasp_angle_offset_deg: Vec3(-28.0, 28.0) = (0.0, 0.0, 0.0)
    bad_part: Literal["none", "oversize", "bent"] = Field(
        default="none", description="bent: a peg's lower half kinked, or a ring's lug twisted out of line")
    bad_part_amount_m: Num(0.0, 0.02) = 0.0
    bad_part_kind: Literal["oversize", "bent"] = Field(
        default="oversize", description="the bad part a cycle gets when one is asked for and bad_part is none")
    randomize: RandomizeSpec = Field(default_factory=RandomizeSpec)


class ProfileSpec(Strict):
    """A randomisation profile: each key a range ``[low, high]`` drawn uniformly per episode
    from the episode's seed (vector quantities: each axis on its own); a key left out is not
    drawn (the nominal value). Ranges and their sources: docs/sim.md "Randomisation profiles"."""

    friction: Range(0.0, 2.0) | None = None
    restitution: Range(0.0, 1.0) | None = None
    clearance_m: Range(0.0, 0.002) | None = None
    fixture_offset_m: Range(-0.005, 0.005) | None = None
    grasp_offset_m: Range(-0.005, 0.005) | None = None
    grasp_angle_deg: Range(-5.0, 5.0) | None = None
    slip_force_n: Range(0.0, 200.0) | None = None
    slip_compliance_m_per_n: Range(0.0, 0.001) | None = None
    stiffness_scale: Range(0.2, 5.0) | None = None
    damping_scale: Range(0.2, 5.0) | None = None
    ft_bias_force_n: Range(-20.0, 20.0) | None = None
    ft_bias_torque_nm: Range(-2.0, 2.0) | None = None
    ft_drift_force_n_per_s: Range(-1.0, 1.0) | None = None
    ft_drift_torque_nm_per_s: Range(-0.1, 0.1) | None = None
    ft_scale_error: Range(-0.2, 0.2) | None = None
    ft_colored_force_n: Range(0.0, 10.0) | None = None
    ft_colored_torque_nm: Range(0.0, 1.0) | None = None
    ft_colored_tau_s: Range(0.001, 1.0) | None = None
    ft_latency_s: Range(0.0, 0.05) | None = None
    ft_jitter_s: Range(0.0, 0.01) | None = None
    camera_rgb_std: Range(0.0, 50.0) | None = None
    camera_depth_std_m: Range(0.0, 0.05) | None = None
    light_azimuth_deg: Range(-360.0, 360.0) | None = None
    light_elevation_deg: Range(0.0, 90.0) | None = None
    light_ambient: Range(0.0, 1.0) | None = None
    light_diffuse: Range(0.0, 1.0) | None = None


class SimSpec(Strict):
    """Physics and publishing parameters of the simulated cell."""

    timestep: Num(1e-4, 0.01) = Field(default=0.001, description="physics step, s")
    solver_iterations: Int(1, 500) = 30
    gravity: Num(0.0, 20.0) = 9.81
    seed: Int(0, 2**32 - 1) = 0
    friction: Num(0.0, 2.0) = 0.5
    peg: PegSpec
    hole: HoleSpec
    hole_part: HolePartSpec
    noise: NoiseSpec = Field(default_factory=NoiseSpec)
    sensor_batch: Int(1, 1000) = 10
    state_rate_hz: Num(1.0, 1000.0) = 100.0
    max_speed: Num(0.001, 1.0) = 0.1
    max_angular_speed_deg: Num(1.0, 360.0) = 45.0
    errors: SimErrorsSpec = Field(default_factory=SimErrorsSpec)
    profiles: dict[Annotated[str, Field(pattern=NAME_PATTERN)], ProfileSpec] = Field(default_factory=dict)
    profile: str = Field(default="nominal", pattern=NAME_PATTERN,
                         description="the profile in use (cell run/collect --profile); nominal: none drawn")


class HardwareSpec(Strict):
    """What the cell has. With a ``sim:`` block the controller starts the simulator itself;
    without one it expects a driver named ``driver`` on the bus."""

    arms: list[ArmSpec] = Field(min_length=1)
    ft_sensors: list[SensorSpec] = Field(default_factory=list)
    camera: CameraSpec | None = None
    sim: SimSpec | None = None
    driver: str = Field(default="sim", pattern=NAME_PATTERN)

    @property
    def simulated(self) -> bool:
        return self.sim is not None


Problem = tuple[tuple[str | int, ...], str, bool]  # key path, message, located at the key itself


def sim_problems(hw: HardwareSpec) -> list[Problem]:
    """What the simulator needs beyond each key's own type and range (empty without ``sim:``)."""
    sim = hw.sim
    if sim is None:
        return []
    out: list[Problem] = []
    hp = ("hardware",)
    for i, arm in enumerate(hw.arms):
        out += [((*hp, "arms", i, k), "unknown key", True) for k in (arm.model_extra or {})]
        for key in ("holds", "home"):
            if getattr(arm, key) is None:
                out.append(((*hp, "arms", i, key), "required key is missing (the sim needs it)", False))
        if arm.home is not None and abs(sum(p * q for p, q in zip(arm.home.z_axis, arm.home.x_axis, strict=True))) > 1e-3:
            out.append(((*hp, "arms", i, "home", "x_axis"), "must be orthogonal to z_axis", False))
    for i, s in enumerate(hw.ft_sensors):
        out += [((*hp, "ft_sensors", i, k), "unknown key", True) for k in (s.model_extra or {})]
    names = [a.name for a in hw.arms]
    if len(names) > 2:
        out.append(((*hp, "arms"), "the sim has one or two arms", True))
    if len(set(names)) != len(names):
        out.append(((*hp, "arms"), "arm names must be unique", True))
    if sum(a.holds == "peg" for a in hw.arms) != 1:
        out.append(((*hp, "arms"), "exactly one arm must hold the peg (holds: peg)", True))
    if not hw.ft_sensors:
        out.append(((*hp, "ft_sensors"), "the sim needs at least one F/T sensor", True))
    if len({s.name for s in hw.ft_sensors}) != len(hw.ft_sensors):
        out.append(((*hp, "ft_sensors"), "sensor names must be unique", True))
    if hw.camera is None:
        out.append(((*hp, "camera"), "required key is missing (the sim needs it)", False))
    else:
        out += [((*hp, "camera", k), "unknown key", True) for k in (hw.camera.model_extra or {})]
        for key in ("eye", "target"):
            if getattr(hw.camera, key) is None:
                out.append(((*hp, "camera", key), "required key is missing (the sim needs it)", False))
    sp = (*hp, "sim")
    if sim.profile != "nominal" and sim.profile not in sim.profiles:
        known = ", ".join(["nominal", *sorted(k for k in sim.profiles if k != "nominal")])
        out.append(((*sp, "profile"), f"no profile {sim.profile!r} in hardware.sim.profiles (have {known})", False))
    if sim.peg.grasp_from_top >= sim.peg.length:
        out.append(((*sp, "peg", "grasp_from_top"), "must be less than the peg length", False))
    part = sim.hole_part
    if part.mount != "fixture" and part.mount not in names:
        out.append(((*sp, "hole_part", "mount"), f"must be 'fixture' or an arm name ({', '.join(sorted(names))})", False))
    if sim.hole.depth > part.thickness - 0.002:
        out.append(((*sp, "hole", "depth"), f"must leave a 2 mm floor in the {part.thickness} m thick part", False))
    lugs = sim.peg.lugs
    if lugs is not None:
        floor = sim.hole.depth - sim.hole.notch_depth  # a seated ring's tip to its notches' floor
        if not 0.0 < sim.hole.notch_depth < sim.hole.depth:
            out.append(((*sp, "hole", "notch_depth"), "a ring's notches must be deeper than 0 and shallower than the hole", False))
        elif lugs.from_tip <= floor:
            out.append(((*sp, "peg", "lugs", "from_tip"),
                        f"must be above the notches' floor, {floor:.4f} m above a seated ring's tip", False))
        if lugs.from_tip + lugs.height >= sim.peg.length - sim.peg.grasp_from_top:
            out.append(((*sp, "peg", "lugs", "height"), "the lugs must end below the grasp", False))
        # the notch frame stands sim.parts.LUG_ROOM (2.5 mm) past the lugs' ends
        if 2 * (sim.peg.size / 2 + lugs.reach + 0.0025) + 0.01 > min(part.size):
            out.append(((*sp, "hole_part", "size"), "too small for the ring's notches (5 mm of wall needed)", False))
    if sim.peg.size + sim.hole.clearance + 2 * sim.hole.chamfer > min(part.size) - 0.01:
        out.append(((*sp, "hole_part", "size"), "too small for the hole (5 mm of wall needed)", False))
    if part.mount != "fixture" and any(s.mount == "fixture" for s in hw.ft_sensors):
        out.append(((*hp, "ft_sensors"), "a fixture sensor needs hardware.sim.hole_part.mount: fixture", True))
    holders = [a.name for a in hw.arms if a.holds == "hole_part"]
    if part.mount == "fixture" and holders:
        out.append(((*hp, "arms"), f"arm {holders[0]} holds the hole part but hardware.sim.hole_part.mount is fixture", True))
    if part.mount != "fixture" and part.mount in names and holders != [part.mount]:
        out.append(((*hp, "arms"), f"arm {part.mount} must have holds: hole_part (hardware.sim.hole_part.mount)", True))
    return out


def sim_block(hw: HardwareSpec) -> dict[str, Any]:
    """The ``hardware:`` block as the simulator takes it: plain JSON data, every default filled in."""
    return hw.model_dump(mode="json", exclude={"driver"})
