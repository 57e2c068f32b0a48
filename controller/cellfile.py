"""The cell file: one YAML document that describes a whole cell (see ``docs/cells.md``).

``load_cell(path)`` reads and checks its *shape* (pydantic models, every key known, every
value typed), reporting ``FILE:LINE:COL: key: message``. The *meaning* (do the skills exist,
do the nets validate, can each guard's classifier give the labels it compares with) is
checked by :mod:`controller.validate`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from controller.cellschema.bus import BusSpec
from controller.cellschema.hardware import (
    NAME_PATTERN,
    ArmSpec,
    CameraSpec,
    HardwareSpec,
    SensorSpec,
    SimSpec,
    sim_problems,
)
from petri.limits import within
from petri.yamlpos import Located, YamlError, compose, load_located, read_text

# the hardware and bus blocks live in controller.cellschema; their models are this module's too
__all__ = ["NAME_PATTERN", "ArmSpec", "BusSpec", "CameraSpec", "Cell", "CellError", "CellSpec", "ClassifierSpec",
           "ErrorSpec", "HardwareSpec", "LearningSpec", "NetsSpec", "PathsSpec", "RunSpec", "SafetySpec", "SensorLimits", "SensorSpec", "SimSpec",
           "SkillSpec", "is_cell_file", "load_cell"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SkillSpec(Strict):
    """A named skill instance: which skill, on which arm, with which parameters."""

    type: str
    arm: str | None = None
    params: dict[str, Any] = Field(default_factory=dict)
    #: why this instance may command a force or torque above the cell's safety limits (its
    #: parameters are otherwise refused when they are); logged by cell validate and cell run
    allow_over_limit: str | None = Field(default=None, min_length=1)


class ClassifierSpec(Strict):
    """A named classifier instance: a registered classifier type, its trained model directory,
    its inputs.

    There is no ``params:``: a classifier's parameters are the training parameters its model
    directory was made with (``cell train --param``); none of them changes a trained model's
    decisions, so a cell file cannot override them."""

    type: str
    model: str | None = Field(default=None, description="model directory, relative to the cell file")
    #: classifier sensor name -> cell sensor name (e.g. the model's ``fixture`` is this cell's
    #: ``hole_wrist``); unmapped names are taken as they are
    inputs: dict[str, str] = Field(default_factory=dict)
    #: guards read the mean of the sensors over this window (the raw sample is noisy)
    window_s: float = Field(default=0.1, gt=0.0, le=4.0)
    #: a hierarchical classifier's classes as the cell names them (seed 000: ``none`` / ``x``,
    #: ``y`` -> ``x+`` ... -> ``1``..``10``): nested mappings and lists, each name a class; the
    #: model's hierarchy must be exactly this one
    hierarchy: dict[str, Any] | list[Any] | None = None


class NetsSpec(Strict):
    main: str = Field(description="the main net file, relative to the cell file")
    learning: str | None = Field(default=None, description="the net `cell run --learning` runs instead of main")


class PathsSpec(Strict):
    """Where the files a cell file names may be: its own directory (and below), plus these."""

    roots: list[str] = Field(default_factory=list, description="more directories, relative to the cell file")


class SensorLimits(Strict):
    force_n: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    torque_nm: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    stale_s: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)


class SafetySpec(Strict):
    """Limits checked on every sensor sample, independent of the net."""

    force_limit_n: float = Field(default=150.0, gt=0.0, allow_inf_nan=False)
    torque_limit_nm: float = Field(default=15.0, gt=0.0, allow_inf_nan=False)
    stale_sensor_s: float = Field(default=0.05, gt=0.0, allow_inf_nan=False, description="wall time without a sample")
    sensors: dict[str, SensorLimits] = Field(default_factory=dict)


class ErrorSpec(Strict):
    """The error injected into each simulated cycle: a hole offset (``none``, ``ring``: seed
    002's directions in turn, ``random``: a uniform direction and a radius uniform within
    ``jitter_m`` of ``radius_m``, ``fixed``), or a grasp offset along one TCP axis
    (``grasp_line``: ``values_m`` in turn, or uniform in ``range_m`` when no values are given;
    seed 001 section VI). ``bad_part_every``: every n-th cycle (indices n-1, 2n-1, ...) gets the
    sim's bad part (``hardware.sim.errors.bad_part``, or its ``bad_part_kind`` when that is
    none) and no offset: seed 000's deformed rings; 0, never."""

    pattern: Literal["none", "ring", "random", "fixed", "grasp_line"] = "ring"
    radius_m: float = Field(default=0.004, ge=0.0, le=0.05)
    directions: int = Field(default=8, ge=1, le=360)
    jitter_m: float = Field(default=0.0, ge=0.0, le=0.01, description="uniform radius jitter")
    offset_m: tuple[float, float] = (0.0, 0.0)
    axis: Literal["x", "y"] = Field(default="y", description="grasp_line: the TCP axis of the grasp offset")
    values_m: list[Annotated[float, Field(ge=-0.02, le=0.02, allow_inf_nan=False)]] = Field(
        default_factory=list, max_length=1000, description="grasp_line: the offsets, cycle by cycle")
    range_m: tuple[float, float] = Field(default=(-0.0045, 0.0045), description="grasp_line: uniform range")
    bad_part_every: int = Field(default=0, ge=0, le=1000, description="every n-th cycle a bad part (0: never)")

    @field_validator("range_m")
    @classmethod
    def _range(cls, value: tuple[float, float]) -> tuple[float, float]:
        lo, hi = value
        if not (-0.02 <= lo <= hi <= 0.02):
            raise ValueError(f"{list(value)}: needs -0.02 <= low <= high <= 0.02 (m)")
        return value


class LearningSpec(Strict):
    """Seed 001's exception-strategy loop (docs/learning.md): where the strategies are kept,
    what they are for, and how near a stored one must be to be generalised from."""

    store: str = Field(description="the strategy store (SQLite), relative to the cell file; created if missing")
    task: str = Field(default="insert", pattern=NAME_PATTERN, description="the store's task key")
    h: float = Field(gt=0.0, le=1e6, allow_inf_nan=False,
                     description="LWR kernel radius in context units (N, torques x torque_scale)")
    sensors: list[str] | None = Field(default=None, min_length=1, max_length=16,
                                      description="the F/T sensors whose wrenches at the failure are the context; "
                                                  "None: every sensor of the cell, in its order")
    torque_scale: float = Field(default=10.0, gt=0.0, le=1e3, allow_inf_nan=False,
                                description="seed 001: torques x10 against forces")
    pca_min: int = Field(default=3, ge=2, le=1000, description="strategies before the context is a PCA projection")
    energy: float = Field(default=0.95, gt=0.0, le=1.0, description="PCA: the singular-value energy kept")
    n_weights: int = Field(default=30, ge=2, le=200, description="DMP basis functions per dimension")
    demonstrator: Literal["sim", "operator", "none"] = Field(
        default="sim", description="who answers a request for a demonstration")


class RunSpec(Strict):
    cycles: int = Field(default=1, ge=1, le=1_000_000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    cycle_timeout_s: float = Field(default=120.0, gt=0.0, le=86_400.0, allow_inf_nan=False,
                                   description="driver time per cycle (at most a day)")
    errors: ErrorSpec = Field(default_factory=ErrorSpec)
    runs_dir: str = Field(default="runs", description="where run logs go, relative to the current directory")


class CellSpec(Strict):
    """A whole cell."""

    cell: str = Field(pattern=NAME_PATTERN)
    bus: BusSpec = Field(default_factory=BusSpec)
    hardware: HardwareSpec
    skills: dict[str, SkillSpec] = Field(default_factory=dict)
    classifiers: dict[str, ClassifierSpec] = Field(default_factory=dict)
    #: transition id -> classifier instance its guard and bindings call instead of the one
    #: the net names (what the ``swap`` command changes at runtime)
    bindings: dict[str, str] = Field(default_factory=dict)
    nets: NetsSpec
    #: the directories outside the cell file's own that its paths may reach (docs/cells.md)
    paths: PathsSpec = Field(default_factory=PathsSpec)
    safety: SafetySpec = Field(default_factory=SafetySpec)
    run: RunSpec = Field(default_factory=RunSpec)
    learning: LearningSpec | None = None

    @field_validator("skills", "classifiers")
    @classmethod
    def _names(cls, value: dict[str, Any]) -> dict[str, Any]:
        import re

        for name in value:
            if not re.match(NAME_PATTERN, name):
                raise ValueError(f"{name!r} is not a valid name (letters, digits, _ . -)")
        return value

    def sensor_names(self) -> list[str]:
        return [s.name for s in self.hardware.ft_sensors]

    def arm_names(self) -> list[str]:
        return [a.name for a in self.hardware.arms]

    def wrist_sensor(self, arm: str) -> str | None:
        return next((s.name for s in self.hardware.ft_sensors if s.mount == arm), None)


class CellError(ValueError):
    """Problems with a cell file, each ``FILE:LINE:COL: message``."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__(problems[0] if len(problems) == 1 else f"{len(problems)} problems:\n" + "\n".join(problems))
        self.problems = problems


class Cell:
    """A loaded cell file: its spec, where it lives, and the positions of its keys."""

    def __init__(self, path: Path, spec: CellSpec, located: Located) -> None:
        self.path = path
        self.spec = spec
        self.located = located

    @property
    def base_dir(self) -> Path:
        return self.path.parent

    @property
    def roots(self) -> tuple[Path, ...]:
        """The directories the cell file's paths may lie in: its own, then ``paths.roots``."""
        return (self.base_dir, *((self.base_dir / r).resolve() for r in self.spec.paths.roots))

    def resolve(self, relative: str) -> Path:
        """A path written in the cell file, relative to the file."""
        return (self.base_dir / relative).resolve()

    def where(self, *path: str | int, key: bool = False) -> str:
        """``FILE:LINE:COL`` of a key path in the cell file."""
        return self.located.where(tuple(path), key=key)


#: keys of earlier cell files -> (where they were, their new name): a located hint, not just
#: "unknown key" (``*`` is any instance name)
RENAMED = {("classifiers", "*", "plugin"): "type"}
REMOVED = {("classifiers", "*", "params"): "a classifier's parameters are fixed when its model is trained "
           "(cell train --param KEY=VALUE); remove params: here"}


def _match(table: dict[tuple[str, ...], str], path: tuple[Any, ...]) -> str | None:
    for pattern, value in table.items():
        if len(pattern) == len(path) and all(p in ("*", q) for p, q in zip(pattern, path, strict=True)):
            return value
    return None


def _pydantic_problems(exc: ValidationError, located: Located) -> list[str]:
    problems = []
    renamed = set()
    errors = exc.errors()
    for err in errors:
        if err["type"] == "extra_forbidden":
            data_path = _data_path(err.get("loc", ()), located)
            if _match(RENAMED, data_path):
                renamed.add((*data_path[:-1], _match(RENAMED, data_path)))
    for err in errors:
        loc = tuple(p for p in err.get("loc", ()) if not (isinstance(p, str) and p.startswith("function-")))
        # pydantic puts the union member's type name into loc; drop non-data parts
        data_path = _data_path(loc, located)
        key = _path_text(data_path) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            new, gone = _match(RENAMED, data_path), _match(REMOVED, data_path)
            msg = f"was renamed {new}:" if new else gone or "unknown key"
        elif err["type"] == "missing":
            if data_path in renamed:
                continue  # the old key is reported instead
            msg = "required key is missing"
        problems.append(f"{located.where(data_path, key=err['type'] == 'extra_forbidden')}: {key}: {msg}")
    return problems


def _data_path(loc: tuple[Any, ...], located: Located) -> tuple[Any, ...]:
    path: list[Any] = []
    for part in loc:
        if (*path, part) in located.positions or (*path, part) in located.key_positions:
            path.append(part)
        elif isinstance(part, str) and part.isidentifier() and "[" not in part:
            # a missing key (kept, so the message names it); pydantic's union member names
            # such as ``tuple[float, float]`` are dropped
            path.append(part)
    return tuple(path)


def _path_text(path: tuple[Any, ...]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _path_problems(path: Path, spec: CellSpec, located: Located) -> list[str]:
    """Every path the cell file names that leaves its directories (its own, ``paths.roots``)."""
    base = path.resolve().parent
    roots = (base, *((base / r).resolve() for r in spec.paths.roots))
    named: list[tuple[tuple[str, ...], str]] = [(("nets", "main"), spec.nets.main)]
    if spec.nets.learning is not None:
        named.append((("nets", "learning"), spec.nets.learning))
    named += [(("classifiers", n, "model"), c.model) for n, c in spec.classifiers.items() if c.model]
    problems = []
    shown = ", ".join(str(r) for r in roots)
    for key, value in named:
        if not within(base / value, roots):
            problems.append(f"{located.where(key)}: {_path_text(key)}: the path leaves the cell's directories "
                            f"({shown}); name its directory in paths.roots to allow it")
    return problems


def load_cell(path: str | Path, explicit: bool = False) -> Cell:
    """Read and shape-check a cell file; raise :class:`CellError` with every problem.

    ``explicit``: the user named ``path`` on the command line, so it may be other than a
    regular file (read within the size limit all the same, :mod:`petri.limits`)."""
    path = Path(path)
    try:
        located = load_located(path, explicit)
    except OSError as exc:
        raise CellError([f"{path}: cannot read: {exc.strerror or type(exc).__name__}"]) from None
    except UnicodeDecodeError:
        raise CellError([f"{path}: not UTF-8 text"]) from None
    except YamlError as exc:
        raise CellError([str(exc)]) from None
    if not isinstance(located.data, dict):
        kind = "a list" if isinstance(located.data, list) else "a scalar"
        raise CellError([f"{path}:1:1: not a cell file (top level is {kind}; a cell file is a mapping "
                         "with keys cell, hardware, nets, ...)"])
    try:
        spec = CellSpec.model_validate(located.data)
    except ValidationError as exc:
        raise CellError(_pydantic_problems(exc, located)) from None
    problems = [f"{located.where(p, key=at_key)}: {_path_text(p)}: {msg}"
                for p, msg, at_key in sim_problems(spec.hardware)]
    problems += _path_problems(path, spec, located)
    if problems:
        raise CellError(problems)
    if spec.bus.security is not None:
        # like every path of the file, relative to it (not to where the command runs); it is
        # not confined to the cell's roots: key directories usually live apart from cells
        keys = Path(spec.bus.security.keys).expanduser()
        spec.bus.security.keys = str(keys if keys.is_absolute() else (path.resolve().parent / keys))
    return Cell(path.resolve(), spec, located)


def is_cell_file(path: str | Path, explicit: bool = False) -> bool:
    """Whether a YAML file is a cell file (has a top-level ``cell:`` key) rather than a net.

    Decided on the top-level keys as written, before any value is read, so a cell file with
    a YAML error (a duplicate key, a ``!!python`` tag, a bad merge) is still a cell file and
    :func:`load_cell` reports its error. A file that cannot even be parsed is not one."""
    try:
        doc = compose(read_text(path, explicit), str(path))
    except (OSError, ValueError):  # YamlError, LimitError
        return False
    if not isinstance(doc.root, yaml.MappingNode):
        return False
    keys = {k.value for k, _v in doc.root.value if isinstance(k, yaml.ScalarNode)}
    return "cell" in keys and "net" not in keys
