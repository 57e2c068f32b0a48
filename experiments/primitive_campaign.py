"""Task-primitive campaigns from the simulator (issue 17, seed 003).

Demonstration-like sequences of seed 003's five task primitives (``pick_up``, ``place``,
``free_air``, ``insertion``, ``extraction``) by simulated "demonstrators". Each demonstrator
is a generator seed: :func:`style` draws from ``(seed, demonstrator)`` how it demonstrates
(speed scale, how often and how long it pauses, path noise of its transfer motions, lateral
error at the hole, back-and-forth during insertion and extraction, approach heights, how hard
it presses a part down), and :func:`plan` draws from ``(seed, demonstrator, sequence)`` what
it does: a random order of tasks under the physical constraints (a held peg is inserted and
extracted again, or placed on the plate beside the hole; a placed peg is picked up again),
each task reached by free-air transfers through random via-points, until the sequence's
planned duration. Every sequence holds the five primitives.

Each sequence is one real cycle of the single-arm cell against the sim: the plan becomes a
linear Petri net (``<out>/nets/d<D>_s<K>.yaml``: one place per motion, each a ``move_to``,
``move_max``, ``gripper`` or ``wait_stable`` of the cell's skills with the step's parameters),
run by :class:`controller.runner.CellRun` with its recording on. Pick-up and place are real:
the sim's gripper releases the peg onto the plate (its grasp constraint removed, the peg stands
on the plate) and grasps it again where it stands (sim/world.py ``gripper``); no sim change was
needed. Every motion command carries its primitive (protocol ``primitive``), which the sim
reports in ``/sim/truth``: that is the label, sample-and-hold. A gripper command carries none,
so the closing and opening count as the pick-up or place they belong to.

Series are resampled to :data:`RATE_HZ` (62 Hz, seed 003) on a grid from the cycle's first
labelled truth message: per sample, the TCP's linear velocity (backward difference of the
measured positions of ``arm.state``, 100 Hz, the newest at or before the sample: the recording
holds the pose, not the twist), the wrist wrench averaged over the 1 kHz samples of the
sample's period (a causal box filter, so the 1 kHz noise does not alias), and the primitive of
the newest truth message at or before it. Channels: ``tcp.vx, tcp.vy, tcp.vz`` (m/s) then the
wrist's ``fx..mz`` (N, Nm): :data:`FEATURES`.

Storage is :mod:`classifiers.dataset`'s format, as the contact campaign's
(:mod:`experiments.contact_campaign`): one row per sample, extra columns ``series``, ``t``,
``demonstrator``, ``sequence`` and ``seed``; a sequence is appended when its cycle is over, so a
campaign run again into the same directory goes on with the sequences it lacks (resumable).
Deterministic in the campaign seed: the plans are (same seed, same drawn styles and nets), and
the sim runs lock-step, so the series are too up to the sim's own determinism.

    python -m experiments.primitive_campaign collect --demonstrators 10 --sequences 3 --out data/primitives
    python -m experiments.primitive_campaign show --seed 0 --demonstrator 3

:func:`load_series` gives the series back as lists for ``classifiers.SEQUENCES`` models.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from classifiers.dataset import DatasetWriter, create_dataset, load_dataset
from classifiers.errors import DatasetError
from classifiers.spec import wrench_features

#: seed 003's task primitives, in the order of the protocol's ``PRIMITIVES``
PRIMITIVES = ("pick_up", "place", "free_air", "insertion", "extraction")
RATE_HZ = 62.0
SENSOR = "wrist"
FEATURES = ("tcp.vx", "tcp.vy", "tcp.vz", *wrench_features(SENSOR))
TASK = "task_primitive"
DEFAULT_CELL = Path(__file__).resolve().parents[1] / "cells" / "pih_single_arm.yaml"
#: rows of one series are ``series * SERIES_STRIDE + i``: unique, and in time order
SERIES_STRIDE = 10_000_000
#: the tool pointing down, x along world x (the cell's home orientation), as (qx, qy, qz, qw)
DOWN = (1.0, 0.0, 0.0, 0.0)
#: TCP height at which the held peg's tip touches the plate (tip 45 mm beyond the TCP, plate
#: top at z = 0: cells/pih_single_arm.yaml)
TOUCH_Z = 0.045
#: TCP height of a full insertion (19.5 mm into the 20 mm hole, as the cell's ``insert``)
INSERTED_Z = 0.0255
#: the cell's max set-point speed (hardware.sim.max_speed)
MAX_SPEED = 0.1
#: the skill instances the nets use, added to the cell in memory (their parameters are the
#: places' own)
SKILLS = {"demo_move": "move_to", "demo_touch": "move_max", "demo_grip": "gripper", "demo_pause": "wait_stable"}


class PrimitiveCampaignError(Exception):
    """A campaign that cannot run, read its recording or store its data; one line."""


# -- demonstrators and their plans ---------------------------------------------------------------


@dataclass(frozen=True)
class Style:
    """How one demonstrator demonstrates, drawn from its seed (:func:`style`)."""

    demonstrator: int
    speed_scale: float      #: multiplies every speed
    pause_prob: float       #: chance of a pause after a motion
    pause_s: tuple[float, float]  #: a pause's duration range (s)
    path_noise_m: float     #: sd of the via-points' scatter around a transfer's straight line
    via_points: int         #: at most this many via-points per transfer
    hole_error_m: float     #: lateral error at the hole's approach (the chamfer catches 1.5 mm)
    back_forth: float       #: mean number of back-and-forth strokes in an insertion/extraction
    stroke_m: tuple[float, float]  #: a stroke's length range (m)
    approach_m: tuple[float, float]  #: height above a part where a transfer ends (m)
    press_n: float          #: force at which a place stops pressing down (N)


def style(seed: int, demonstrator: int) -> Style:
    """The demonstrator's style; the same for the same ``(seed, demonstrator)``."""
    r = np.random.default_rng([int(seed), int(demonstrator), 3])
    lo = float(r.uniform(0.2, 0.8))
    approach_lo = float(r.uniform(0.008, 0.02))
    stroke_lo = float(r.uniform(0.001, 0.003))
    return Style(
        demonstrator=int(demonstrator),
        speed_scale=float(np.exp(r.uniform(math.log(0.5), math.log(1.6)))),
        pause_prob=float(r.uniform(0.0, 0.5)),
        pause_s=(lo, lo + float(r.uniform(0.2, 1.2))),
        path_noise_m=float(r.uniform(0.002, 0.02)),
        via_points=int(r.integers(1, 4)),
        hole_error_m=float(r.uniform(0.0, 0.0009)),
        back_forth=float(r.uniform(0.0, 2.5)),
        stroke_m=(stroke_lo, stroke_lo + float(r.uniform(0.001, 0.005))),
        approach_m=(approach_lo, approach_lo + float(r.uniform(0.005, 0.03))),
        press_n=float(r.uniform(3.0, 9.0)),
    )


@dataclass(frozen=True)
class Step:
    """One place of a sequence's net: a skill instance (:data:`SKILLS`), its parameters, and the
    step's planned duration (s)."""

    skill: str
    params: dict[str, Any]
    duration_s: float


def _pose(x: float, y: float, z: float) -> list[float]:
    return [round(float(x), 5), round(float(y), 5), round(float(z), 5), *DOWN]


class _Planner:
    """Builds one sequence's steps, keeping where the TCP and the peg are."""

    def __init__(self, s: Style, rng: np.random.Generator) -> None:
        self.s, self.r = s, rng
        self.steps: list[Step] = []
        self.at = np.array([0.0, 0.0, 0.085])  # the cell's home
        self.holding = True
        self.peg_at: np.ndarray | None = None  # where a placed peg stands (x, y)

    @property
    def duration(self) -> float:
        return sum(st.duration_s for st in self.steps)

    def speed(self, base: float) -> float:
        v = base * self.s.speed_scale * float(self.r.uniform(0.8, 1.25))
        return float(min(MAX_SPEED, max(0.003, v)))

    def move(self, to: Sequence[float], primitive: str, base_speed: float) -> None:
        to = np.asarray(to, dtype=float)
        v = self.speed(base_speed)
        d = float(np.linalg.norm(to - self.at))
        self.steps.append(Step("demo_move", {"pose": _pose(*to), "speed_mps": round(v, 4), "primitive": primitive,
                                             "timeout_s": round(d / v + 8.0, 1)}, d / v + 0.1))
        self.at = to
        self.maybe_pause()

    def maybe_pause(self) -> None:
        if self.r.random() < self.s.pause_prob:
            t = float(self.r.uniform(*self.s.pause_s))
            self.steps.append(Step("demo_pause", {"min_s": round(t, 3), "max_s": round(t + 0.05, 3),
                                                  "window_s": 0.1, "tolerance_n": 100.0}, t))

    def grip(self, action: str) -> None:
        self.steps.append(Step("demo_grip", {"action": action}, 0.3))
        self.holding = action == "close"

    def transfer(self, to: Sequence[float]) -> None:
        """Free air to ``to`` through up to ``via_points`` scattered via-points, above the parts."""
        to = np.asarray(to, dtype=float)
        n = int(self.r.integers(0, self.s.via_points + 1))
        start = self.at.copy()
        for i in range(1, n + 1):
            p = start + (to - start) * i / (n + 1) + self.r.normal(0.0, self.s.path_noise_m, 3)
            p[:2] = np.clip(p[:2] + self.r.uniform(-0.03, 0.03, 2), -0.09, 0.09)
            p[2] = float(np.clip(max(p[2], 0.09) + self.r.uniform(0.0, 0.04), 0.09, 0.17))
            self.move(p, "free_air", 0.06)
        self.move(to, "free_air", 0.06)

    def above(self, x: float, y: float) -> np.ndarray:
        return np.array([x, y, TOUCH_Z + float(self.r.uniform(*self.s.approach_m))])

    def strokes(self, start_z: float, end_z: float, primitive: str, base_speed: float, xy: np.ndarray) -> None:
        """From ``start_z`` to ``end_z`` with the demonstrator's back-and-forth on the way."""
        n = int(self.r.poisson(self.s.back_forth))
        for k in range(1, n + 1):
            z = start_z + (end_z - start_z) * float(self.r.uniform(0.3, 0.9)) * k / n
            self.move([xy[0], xy[1], z], primitive, base_speed)
            back = float(self.r.uniform(*self.s.stroke_m)) * (1 if end_z < start_z else -1)
            self.move([xy[0], xy[1], z + back], primitive, base_speed)
        self.move([xy[0], xy[1], end_z], primitive, base_speed)

    def insert_extract(self) -> None:
        err = self.r.normal(0.0, self.s.hole_error_m, 2)
        self.transfer(self.above(err[0], err[1]))
        self.strokes(self.at[2], INSERTED_Z, "insertion", 0.012, err)
        # out of the hole, straight up, to the demonstrator's approach height or more
        self.strokes(INSERTED_Z, TOUCH_Z + float(self.r.uniform(*self.s.approach_m)) + 0.01, "extraction", 0.02,
                     self.at[:2].copy())

    def place(self) -> None:
        while True:  # on the plate (+-80 mm), clear of the hole (half opening 15 mm + the peg's 15)
            xy = self.r.uniform(-0.06, 0.06, 2)
            if max(abs(xy[0]), abs(xy[1])) >= 0.045:
                break
        self.transfer(self.above(*xy))
        v = self.speed(0.015)
        fall = float(self.at[2] - TOUCH_Z)
        self.steps.append(Step("demo_touch", {"direction": "-z", "speed_mps": round(v, 4), "primitive": "place",
                                              "f_max": round(self.s.press_n, 2), "max_distance_m": round(fall + 0.01, 4),
                                              "timeout_s": round(fall / v + 5.0, 1)}, fall / v + 0.2))
        self.at = np.array([xy[0], xy[1], TOUCH_Z])
        self.grip("open")
        self.move([xy[0], xy[1], TOUCH_Z + float(self.r.uniform(0.02, 0.05))], "place", 0.03)
        self.peg_at = xy

    def pick_up(self) -> None:
        assert self.peg_at is not None
        xy = self.peg_at
        self.transfer(self.above(*xy))
        self.move([xy[0], xy[1], TOUCH_Z + 0.001], "pick_up", 0.02)
        self.grip("close")
        self.move([xy[0], xy[1], TOUCH_Z + float(self.r.uniform(0.02, 0.05))], "pick_up", 0.03)
        self.peg_at = None


def plan(seed: int, demonstrator: int, sequence: int, duration_s: float = 40.0) -> list[Step]:
    """The steps of one sequence, the same for the same arguments: tasks in random order until
    ``duration_s`` is planned (at least one insertion and one place, so all five primitives
    occur), ending with the peg held."""
    s = style(seed, demonstrator)
    p = _Planner(s, np.random.default_rng([int(seed), int(demonstrator), int(sequence), 5]))
    did = {"insert": False, "place": False}
    while True:
        if not p.holding:
            if p.r.random() < 0.5:  # a free-air roam with the hand empty
                p.transfer([*p.r.uniform(-0.08, 0.08, 2), float(p.r.uniform(0.09, 0.16))])
            p.pick_up()
        elif p.duration >= duration_s and all(did.values()):
            break
        elif not did["insert"] or (did["place"] and p.r.random() < 0.5):
            p.insert_extract()
            did["insert"] = True
        else:
            p.place()
            did["place"] = True
    return p.steps


def net(steps: Sequence[Step], name: str) -> dict[str, Any]:
    """A linear net running ``steps`` in order: ``done`` after the last, ``failed`` on any
    skill failure."""
    places: dict[str, Any] = {}
    transitions: dict[str, Any] = {}
    for i, st in enumerate(steps):
        places[f"p{i}"] = {"action": {"name": st.skill, "params": st.params}, **({"tokens": 1} if i == 0 else {})}
        transitions[f"t{i}"] = {"in": [f"p{i}"], "out": [f"p{i + 1}" if i + 1 < len(steps) else "done"],
                                "on": "skill.done"}
        transitions[f"f{i}"] = {"in": [f"p{i}"], "out": ["failed"], "on": "skill.failed"}
    places["done"] = {"final": "success"}
    places["failed"] = {"final": "failed"}
    return {"net": name, "uses": {"events": ["skill.done", "skill.failed"], "actions": sorted({s.skill for s in steps})},
            "places": places, "transitions": transitions}


# -- running a sequence ------------------------------------------------------------------------------


def configure(cell_path: str | Path) -> Any:
    """The cell with the demonstration skills (:data:`SKILLS`) and no injected error, in memory."""
    from controller.runner import RunError, load, with_instances

    try:
        cell = load(cell_path)
    except RunError as exc:
        raise PrimitiveCampaignError(str(exc)) from None
    spec = cell.spec
    if spec.hardware.sim is None:
        raise PrimitiveCampaignError(f"{cell_path}: not a simulated cell (no hardware.sim): no ground truth")
    if len(spec.hardware.arms) != 1 or spec.hardware.arms[0].holds != "peg":
        raise PrimitiveCampaignError(f"{cell_path}: the campaign needs a single arm holding the peg")
    if SENSOR not in {s.name for s in spec.hardware.ft_sensors}:
        raise PrimitiveCampaignError(f"{cell_path}: no F/T sensor named {SENSOR!r}")
    out = with_instances(cell, skills={name: {"type": kind} for name, kind in SKILLS.items()})
    errors = out.spec.run.errors.model_copy(update={"pattern": "none"})
    out.spec = out.spec.model_copy(update={"run": out.spec.run.model_copy(update={"errors": errors})})
    return out


@dataclass(frozen=True)
class Series:
    """One sequence resampled: grid times (s), ``(T, 9)`` samples (:data:`FEATURES`), labels."""

    t: np.ndarray
    x: np.ndarray
    labels: np.ndarray


def _last_run(t: np.ndarray) -> np.ndarray:
    """Indices of the last run between the driver clock's resets (the cycle; before it: home)."""
    resets = np.flatnonzero(np.diff(t) < 0)
    return np.arange(resets[-1] + 1 if len(resets) else 0, len(t))


def extract(mcap: str | Path, rate_hz: float = RATE_HZ) -> Series:
    """The recorded cycle of a one-cycle run as a :class:`Series` (module doc)."""
    from controller.runner import RunError, recorded_ft, recorded_messages

    path = Path(mcap)
    try:
        ft = recorded_ft(path).get(SENSOR)
        truth = recorded_messages(path, ["/sim/truth"])
        states = [m for m in recorded_messages(path, ["/arm/arm/state"])]
    except RunError as exc:
        raise PrimitiveCampaignError(str(exc)) from None
    if ft is None or not truth or len(states) < 2:
        raise PrimitiveCampaignError(f"{path}: the recording lacks /ft/{SENSOR}, /sim/truth or /arm/arm/state")
    try:
        truth = [m for m in truth if int(m.data["cycle"]) >= 1]
        tt = np.array([float(m.data["t"]) for m in truth])
        prim = np.array([str(m.data["primitive"]) for m in truth])
        ts = np.array([float(m.data["t"]) for m in states])
        pos = np.array([[float(m.data["pose"]["position"][a]) for a in "xyz"] for m in states])
    except (KeyError, TypeError, ValueError, IndexError):
        raise PrimitiveCampaignError(f"{path}: a /sim/truth or arm state message lacks t, cycle, primitive or pose") from None
    if len(tt) < 2:
        raise PrimitiveCampaignError(f"{path}: no cycle in the recording")
    keep = _last_run(tt)
    tt, prim = tt[keep], prim[keep]
    run = _last_run(ts)
    ts, pos = ts[run], pos[run]
    fr = _last_run(ft.t)
    ft_t, ft_w = ft.t[fr], ft.wrench[fr]
    known = np.flatnonzero(np.isin(prim, PRIMITIVES))
    if len(known) == 0 or len(ts) < 2 or len(ft_t) == 0:
        raise PrimitiveCampaignError(f"{path}: no labelled samples in the cycle")
    dt = 1.0 / rate_hz
    t0 = max(tt[known[0]], ts[1], ft_t[0] + dt)
    t1 = min(tt[-1], ts[-1], ft_t[-1])
    grid = t0 + dt * np.arange(max(0, math.floor((t1 - t0) / dt) + 1))
    vel = np.vstack([np.zeros(3), np.diff(pos, axis=0) / np.maximum(np.diff(ts), 1e-9)[:, None]])
    vi = np.searchsorted(ts, grid, side="right") - 1
    label = prim[np.searchsorted(tt, grid, side="right") - 1]
    # mean of the 1 kHz samples in (g - dt, g]: cumulative sums make it one pass
    csum = np.vstack([np.zeros(6), np.cumsum(ft_w, axis=0)])
    hi = np.searchsorted(ft_t, grid, side="right")
    lo = np.searchsorted(ft_t, grid - dt, side="right")
    n = np.maximum(hi - lo, 1)
    w = (csum[hi] - csum[lo]) / n[:, None]
    ok = np.isin(label, PRIMITIVES) & (hi > lo)
    return Series(grid[ok], np.hstack([vel[vi], w])[ok], label[ok])


def run_sequence(cell: Any, steps: Sequence[Step], net_path: Path, *, seed: int, runs_root: Path,
                 endpoint: str | None = None) -> tuple[Series, str]:
    """Write the sequence's net, run it as one cycle (cycle seed ``seed``) with the recording on;
    the extracted series and the cycle's outcome."""
    from controller.runner import CellRun, RunError

    net_path.parent.mkdir(parents=True, exist_ok=True)
    # JSON is YAML (1.2): the net file is written without a YAML library (experiments edit no YAML)
    net_path.write_text(json.dumps(net(steps, net_path.stem), indent=1) + "\n")
    try:
        with CellRun(cell, net=net_path, endpoint=endpoint, runs_root=runs_root, record=True) as run:
            summary = run.run(1, seed)
    except RunError as exc:
        raise PrimitiveCampaignError(str(exc)) from None
    if summary.ended != "completed" or not summary.results:
        raise PrimitiveCampaignError(f"{summary.run_dir}: the run ended {summary.ended}: {summary.reason}")
    return extract(Path(summary.run_dir) / "run.mcap"), str(summary.results[0].outcome)


# -- storage -----------------------------------------------------------------------------------------


EXTRA = {"series": "int64", "t": "float64", "demonstrator": "int64", "sequence": "int64", "seed": "int64"}


def _writer(out: Path, seed: int, protocol: dict[str, Any]) -> DatasetWriter:
    if (out / "manifest.json").exists():
        writer = DatasetWriter.open(out)
        ds = writer.load()
        if (ds.manifest.get("task") != TASK or list(ds.features) != list(FEATURES) or ds.labels != list(PRIMITIVES)
                or set(ds.extra) != set(EXTRA)):
            raise PrimitiveCampaignError(f"{out}: exists and is not a task-primitive series dataset")
        if int(ds.manifest.get("protocol", {}).get("seed", seed)) != seed:
            raise PrimitiveCampaignError(f"{out}: holds campaign seed {ds.manifest['protocol']['seed']}, not {seed}")
        return writer
    return create_dataset(out, features=list(FEATURES), labels=list(PRIMITIVES), task=TASK, protocol=protocol,
                          seeds=[seed], sim_version="petricell-sim/1", extra_columns=EXTRA)


def store(writer: DatasetWriter, s: Series, *, index: int, seed: int, demonstrator: int, sequence: int) -> None:
    """Append one sequence as series number ``index``."""
    n = len(s.t)
    writer.append(s.x, s.labels, index * SERIES_STRIDE + np.arange(n), seeds=[seed],
                  series=np.full(n, index), t=s.t, demonstrator=np.full(n, demonstrator),
                  sequence=np.full(n, sequence), seed=np.full(n, seed))


def stored(out: Path) -> set[tuple[int, int]]:
    """``(demonstrator, sequence)`` of the sequences in the dataset ``out`` (none if absent)."""
    if not (out / "manifest.json").is_file():
        return set()
    return {(i["demonstrator"], i["sequence"]) for i in load_series(out)[2]}


def load_series(path: str | Path, demonstrators: Sequence[int] | None = None
                ) -> tuple[list[np.ndarray], list[np.ndarray], list[dict[str, Any]]]:
    """The series of a primitive dataset (only ``demonstrators``' if given): samples, labels, and
    per series ``{series, demonstrator, sequence, seed}``, in series order."""
    try:
        ds = load_dataset(path)
    except DatasetError as exc:
        raise PrimitiveCampaignError(str(exc)) from None
    if ds.manifest.get("task") != TASK or not set(EXTRA) <= set(ds.extra):
        raise PrimitiveCampaignError(f"{path}: not a task-primitive series dataset (task {ds.manifest.get('task')!r})")
    order = np.argsort(ds.sample_id, kind="stable")
    sid = ds.extra["series"][order]
    X, Y, info = [], [], []
    for s in np.unique(sid):
        rows = order[sid == s]
        d = int(ds.extra["demonstrator"][rows[0]])
        if demonstrators is not None and d not in demonstrators:
            continue
        X.append(ds.X[rows])
        Y.append(np.asarray(ds.y[rows]).astype(str))
        info.append({"series": int(s), "demonstrator": d, "sequence": int(ds.extra["sequence"][rows[0]]),
                     "seed": int(ds.extra["seed"][rows[0]])})
    return X, Y, info


def cycle_seed(seed: int, demonstrator: int, sequence: int) -> int:
    """The sim's cycle seed of a sequence (sensor noise): a function of the three numbers."""
    return int(np.random.default_rng([int(seed), int(demonstrator), int(sequence), 7]).integers(0, 2**31 - 1))


def collect(cell_path: str | Path, out: str | Path, *, demonstrators: int, sequences: int, seed: int = 0,
            duration_s: float = 40.0, runs_root: str | Path | None = None,
            endpoint: Callable[[], str] | str | None = None, log: Callable[[str], None] | None = None
            ) -> dict[str, Any]:
    """Collect ``sequences`` sequences of each of ``demonstrators`` demonstrators into ``out``,
    skipping those stored; ``endpoint``: a string, or a callable giving one per sequence (a free
    port each: a stopped sim's port may linger). A summary of what was run."""
    out = Path(out)
    say = log or (lambda _m: None)
    cell = configure(cell_path)
    protocol = {"cell": str(Path(cell_path)), "seed": seed, "duration_s": duration_s, "rate_hz": RATE_HZ,
                "labels": "sample-and-hold of /sim/truth primitive (100 Hz), the commanded motion's primitive",
                "features": "TCP linear velocity (backward difference of arm.state positions, newest at or before) "
                            "and the wrist wrench (mean over the sample's period)"}
    try:
        writer = _writer(out, seed, protocol)
        have = stored(out)
        index = len(have)
        t0 = time.monotonic()
        ran, outcomes = 0, {}
        for d in range(demonstrators):
            for k in range(sequences):
                if (d, k) in have:
                    continue
                ep = endpoint() if callable(endpoint) else endpoint
                steps = plan(seed, d, k, duration_s)
                s, outcome = run_sequence(cell, steps, out / "nets" / f"d{d}_s{k}.yaml", seed=cycle_seed(seed, d, k),
                                          runs_root=Path(runs_root) if runs_root else out / "runs", endpoint=ep)
                store(writer, s, index=index, seed=seed, demonstrator=d, sequence=k)
                index += 1
                ran += 1
                outcomes[outcome] = outcomes.get(outcome, 0) + 1
                say(f"demonstrator {d} sequence {k}: {outcome}, {len(s.t)} samples ({len(s.t) / RATE_HZ:.1f} s), "
                    f"{time.monotonic() - t0:.0f} s so far")
    except DatasetError as exc:
        raise PrimitiveCampaignError(str(exc)) from None
    return {"dataset": str(out), "ran": ran, "outcomes": outcomes, "series": index,
            "wall_s": round(time.monotonic() - t0, 1)}


def free_endpoint() -> str:
    """A loopback endpoint on a port that was free a moment ago (never the cells' 7447)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{int(s.getsockname()[1])}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.primitive_campaign collect|show ...``; prints JSON."""
    ap = argparse.ArgumentParser(prog="python -m experiments.primitive_campaign", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="run the demonstrators' sequences against the sim and store them")
    c.add_argument("--cell", default=str(DEFAULT_CELL))
    c.add_argument("--demonstrators", type=int, default=10)
    c.add_argument("--sequences", type=int, default=3, help="sequences per demonstrator")
    c.add_argument("--duration", type=float, default=40.0, help="planned seconds per sequence")
    c.add_argument("--seed", type=int, default=0, help="campaign seed")
    c.add_argument("--out", required=True, type=Path, help="dataset directory (resumed if it exists)")
    c.add_argument("--runs", default=None, help="runs directory (default: OUT/runs)")
    c.add_argument("--endpoint", default=None, help="default: a free loopback port per sequence")
    s = sub.add_parser("show", help="print a demonstrator's drawn style and a sequence's plan")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--demonstrator", type=int, default=0)
    s.add_argument("--sequence", type=int, default=0)
    s.add_argument("--duration", type=float, default=40.0)
    args = ap.parse_args(argv)
    if args.command == "show":
        steps = plan(args.seed, args.demonstrator, args.sequence, args.duration)
        print(json.dumps({"style": asdict(style(args.seed, args.demonstrator)),
                          "planned_s": round(sum(st.duration_s for st in steps), 1),
                          "steps": [asdict(st) for st in steps]}, indent=1))
        return 0
    if args.demonstrators < 1 or args.sequences < 1 or not 5.0 <= args.duration <= 100.0:
        ap.error("--demonstrators and --sequences must be at least 1, --duration 5-100 s (cycle_timeout_s is 120)")
    try:
        summary = collect(args.cell, args.out, demonstrators=args.demonstrators, sequences=args.sequences,
                          seed=args.seed, duration_s=args.duration, runs_root=args.runs,
                          endpoint=args.endpoint or free_endpoint,
                          log=lambda m: print(m, file=sys.stderr, flush=True))
    except PrimitiveCampaignError as exc:
        print(f"primitive_campaign: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
