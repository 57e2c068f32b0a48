"""Data campaigns: run a cell through an acquisition protocol and store labelled samples.

Seed 002's protocol (section 4.2): the peg approaches with one of 8 position errors (4 mm,
45 degree steps), stops at first contact, waits for the force to settle, and both sensors'
F/T are recorded with the class. The ``centering`` task records the contact states of the
insertion step instead: small offsets along +x, -x, +y, -y (the move that centres the peg)
and none (``insert``).

Each sample is one controller cycle with a known injected error. Its id is a function of the
campaign seed and its index, so a killed campaign resumes where it stopped: ids already in
the dataset are skipped, and each sample is appended atomically (no loss, no duplicate).

:class:`Campaign` runs one on a cell through :class:`controller.runner.CellRun` (what
``cell collect`` does):

    c = Campaign.open("cells/pih_single_arm.yaml", task="orientation", samples=80, seed=0,
                      out=Path("data/orientation"))
    counts = c.collect(endpoint="tcp/127.0.0.1:7450")   # {"samples": 80, "stored_now": ..., ...}

``workers=N`` runs N independent simulator + controller pairs, each in a process of its own on
its own endpoint (``endpoint``'s port + i, or free loopback ports), sample ``j`` of the pending
ones going to worker ``j % N``. A sample depends only on its own seed and offset (the sim is
rebuilt from scratch for every cycle, and lock-step makes a cycle's run independent of
timing: docs/sim.md), so the dataset holds the same samples whatever N, bit for bit; this process stores each as it arrives (resumable the
same way) and reports progress. :func:`experiments.cluster.collect_on` runs them on a Dask
cluster's workers instead, on this machine or others. A cycle ending in a safety fault is run again
(:data:`FAULT_RETRIES`).
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import queue
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from classifiers.dataset import DatasetWriter, create_dataset
from classifiers.errors import DatasetError
from classifiers.spec import wrench_features

TASKS = ("orientation", "centering")
CENTERING_LABELS = ("+x", "-x", "+y", "-y", "insert")
NET = "nets/collect_contact.yaml"
CAMPAIGNS = ("seed002",)


class CampaignError(Exception):
    """A campaign cannot run on this cell or into this dataset; the message is one line."""


@dataclass(frozen=True)
class Sample:
    """One planned sample: its id, the cycle seed, the injected offset and the label."""

    sample_id: int
    index: int
    seed: int
    offset: tuple[float, float]
    label: int | str


def plan(task: str, n: int, seed: int, *, radius_m: float = 0.004, jitter_m: float = 0.0008,
         angle_jitter_deg: float = 4.0, centering_m: float = 0.001) -> list[Sample]:
    """The samples of a campaign, in order; deterministic in ``seed``.

    ``orientation``: class ``i`` = hole offset at ``i * 45`` deg, radius ``radius_m`` +/-
    ``jitter_m``, angle +/- ``angle_jitter_deg`` (so the classes are not trivially separable).
    ``centering``: offset ``centering_m`` (+/- 30 %) along the label's axis, none for ``insert``.
    """
    if task not in TASKS:
        raise ValueError(f"unknown campaign task {task!r} (known: {', '.join(TASKS)})")
    rng = np.random.default_rng([seed, TASKS.index(task)])
    out = []
    for i in range(n):
        if task == "orientation":
            label: int | str = i % 8
            angle = math.radians(45.0 * label + rng.uniform(-angle_jitter_deg, angle_jitter_deg))
            r = radius_m + rng.uniform(-jitter_m, jitter_m)
            offset = (r * math.cos(angle), r * math.sin(angle))
        else:
            label = CENTERING_LABELS[i % len(CENTERING_LABELS)]
            r = centering_m * rng.uniform(0.7, 1.3)
            axis = {"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1), "insert": (0, 0)}[label]
            side = rng.uniform(-0.2, 0.2) * centering_m  # a little off the axis too
            offset = (r * axis[0] + side * axis[1], r * axis[1] + side * axis[0])
            if label == "insert":
                offset = (0.0, 0.0)
        out.append(Sample(seed * 1_000_000 + i, i, seed * 1_000_003 + i, (float(offset[0]), float(offset[1])), label))
    return out


def open_dataset(out: Path, task: str, sensors: list[str], seed: int, protocol: dict[str, Any]) -> DatasetWriter:
    """Open ``out`` to resume it, or create it for this campaign."""
    labels: list[Any] = list(range(8)) if task == "orientation" else list(CENTERING_LABELS)
    if (out / "manifest.json").exists():
        writer = DatasetWriter.open(out)
        ds = writer.load()
        if list(ds.features) != list(wrench_features(*sensors)):
            raise DatasetError(f"{out}: exists with features {list(ds.features)[:3]}..., not this cell's sensors")
        if ds.labels != labels:
            raise DatasetError(f"{out}: exists with labels {ds.labels}, not a {task} dataset")
        return writer
    return create_dataset(out, features=wrench_features(*sensors), labels=labels, task=task,
                          protocol=protocol, seeds=[seed], sim_version="petricell-sim/1",
                          extra_columns={"seed": "int64", "cycle": "int64"})


def sample_row(skills: list[dict[str, Any]], sensors: list[str]) -> np.ndarray | None:
    """The settled wrenches of a cycle (the last ``wait_stable`` result), in feature order."""
    for rec in reversed(skills):
        if rec["kind"] == "wait_stable" and rec["event"] == "done":
            wrench = rec["data"]["wrench"]
            return np.array([v for s in sensors for v in wrench[s]], dtype=float)
    return None


#: a cycle that ends in a safety fault is run again this many times: on a loaded machine the
#: controller's wall-clock stale-sensor check can trip while the simulator is starved (a real
#: fault, e.g. a force over the limit, repeats and the sample is missed)
FAULT_RETRIES = 2


def sample_of(run_cycle: Callable[[int, int, tuple[float, float]], Any], index: int, seed: int,
              offset: tuple[float, float], sensors: list[str]) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Run one sample's cycle (again after a fault: :data:`FAULT_RETRIES`); its row (or None)
    and the randomisation profile's draws the simulator reported for it (``{}``: nominal)."""
    for _ in range(1 + FAULT_RETRIES):
        result = run_cycle(index, seed, offset)
        if result.outcome != "fault":
            break
    row = sample_row(result.skills, sensors) if result.outcome == "success" else None
    draws = {k: list(v) for k, v in ((result.injection or {}).get("profile") or {}).items()}
    return (row if row is not None and np.isfinite(row).all() else None), draws


DRAWS_FILE = "profile_draws.jsonl"  # per stored sample: its profile's draws (the episode's truth)


def keep_draws(out: Path, s: Sample, draws: dict[str, Any]) -> None:
    """Append a stored sample's draws to the dataset's :data:`DRAWS_FILE` (one JSON line, synced)."""
    if not draws:
        return
    line = json.dumps({"sample_id": s.sample_id, "seed": s.seed, "cycle": s.index, "draws": draws})
    with open(out / DRAWS_FILE, "a", encoding="utf-8") as f:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())


def pending(samples: list[Sample], writer: DatasetWriter) -> Iterator[Sample]:
    """The samples not stored yet."""
    have = writer.sample_ids()
    return (s for s in samples if s.sample_id not in have)


def run(
    run_cycle: Callable[[int, int, tuple[float, float]], Any],
    samples: list[Sample],
    writer: DatasetWriter,
    sensors: list[str],
    on_sample: Callable[[Sample, bool], None] | None = None,
    on_draws: Callable[[Sample, dict[str, Any]], None] | None = None,
) -> tuple[int, int]:
    """Collect every pending sample; returns ``(stored, missed)``. ``on_draws`` gets each stored
    sample's profile draws."""
    stored = missed = 0
    for s in pending(samples, writer):
        row, draws = sample_of(run_cycle, s.index, s.seed, s.offset, sensors)
        if row is None:
            missed += 1
            if on_sample:
                on_sample(s, False)
            continue
        writer.append(row[None, :], [s.label], [s.sample_id], seeds=[s.seed], seed=[s.seed], cycle=[s.index])
        if on_draws:
            on_draws(s, draws)
        stored += 1
        if on_sample:
            on_sample(s, True)
    return stored, missed


class Campaign:
    """A campaign planned on a cell and bound to its dataset directory (created, or resumed).

    Use :meth:`open`; :attr:`todo` samples are still to collect, :attr:`stored_before` were
    stored by an earlier, interrupted collection."""

    def __init__(self, cell: Any, name: str, task: str, seed: int, samples: list[Sample],
                 writer: DatasetWriter, out: Path) -> None:
        self.cell = cell
        self.name = name
        self.task = task
        self.seed = seed
        self.samples = samples
        self.writer = writer
        self.out = out
        self.sensors = cell.spec.sensor_names()
        self.todo = sum(1 for _ in pending(samples, writer))
        self.stored_before = len(samples) - self.todo

    @classmethod
    def open(cls, cell: str | Path | Any, *, task: str, samples: int, seed: int, out: Path,
             name: str = "seed002") -> Campaign:
        """Plan campaign ``name``'s ``task`` on ``cell`` (a path or a loaded cell) and open
        ``out``; :class:`CampaignError` if the cell cannot run it or ``out`` holds another
        dataset, :class:`controller.runner.RunError` if the cell file or the campaign's net
        is bad."""
        from controller.runner import check_net, load

        if name not in CAMPAIGNS:
            raise CampaignError(f"unknown campaign {name!r} (known: {', '.join(CAMPAIGNS)})")
        if task not in TASKS:
            raise CampaignError(f"unknown campaign task {task!r} (known: {', '.join(TASKS)})")
        loaded = load(cell) if isinstance(cell, str | Path) else cell
        spec = loaded.spec
        if not spec.hardware.simulated:
            raise CampaignError(f"{loaded.where('hardware')}: a campaign needs a simulated cell (hardware.sim)")
        check_net(loaded, loaded.base_dir / NET)
        planned = plan(task, samples, seed, radius_m=spec.run.errors.radius_m or 0.004)
        protocol = {"campaign": name, "task": task, "samples": samples, "seed": seed, "net": NET,
                    "cell": spec.cell}
        try:
            writer = open_dataset(Path(out), task, spec.sensor_names(), seed, protocol)
        except DatasetError as exc:
            raise CampaignError(str(exc)) from None
        return cls(loaded, name, task, seed, planned, writer, Path(out))

    def collect(self, *, endpoint: str | None = None, runs_root: str | Path | None = None,
                record: bool = False, on_sample: Callable[[Sample, bool], None] | None = None,
                workers: int = 1) -> dict[str, Any]:
        """Run the cell (its simulator started) for every pending sample and store it; what
        ``cell collect`` prints: ``{"dataset", "samples", "stored_now", "missed", "counts",
        "wall_s", "run_dir"}`` (``workers`` > 1: ``"workers"`` and ``"run_dirs"`` instead of
        ``"run_dir"``; see the module doc; :func:`experiments.cluster.collect_on` runs them on
        a Dask cluster)."""
        if workers > 1:
            return self._collect_parallel(workers, endpoint, runs_root, record, on_sample)
        from controller.runner import CellRun

        t0 = time.monotonic()
        with CellRun(self.cell, endpoint=endpoint, runs_root=runs_root, record=record,
                     net=self.cell.base_dir / NET) as cell_run:
            def one(index: int, seed: int, offset: tuple[float, float]) -> Any:
                return cell_run.cycle(index, seed, offset, reason=f"campaign {self.name}/{self.task}")

            stored, missed = run(one, self.samples, self.writer, self.sensors, on_sample,
                                 on_draws=lambda s, d: keep_draws(self.out, s, d))
            ds = self.writer.load()
            return {"dataset": str(self.out), "samples": len(ds), "stored_now": stored, "missed": missed,
                    "counts": ds.manifest["counts"], "wall_s": round(time.monotonic() - t0, 1),
                    "run_dir": str(cell_run.run_dir)}

    def store_result(self, s: Sample, row: Any, draws: dict[str, Any],
                     on_sample: Callable[[Sample, bool], None] | None = None) -> bool:
        """Store a sample a worker collected (``row``: its feature row, None: missed), with its
        profile draws; tell ``on_sample``. Whether it was stored."""
        if row is not None:
            self.writer.append(np.asarray(row)[None, :], [s.label], [s.sample_id], seeds=[s.seed],
                               seed=[s.seed], cycle=[s.index])
            keep_draws(self.out, s, draws)
        if on_sample:
            on_sample(s, row is not None)
        return row is not None

    def _collect_parallel(self, workers: int, endpoint: str | None, runs_root: str | Path | None,
                          record: bool, on_sample: Callable[[Sample, bool], None] | None) -> dict[str, Any]:
        t0 = time.monotonic()
        todo = list(pending(self.samples, self.writer))
        endpoints = worker_endpoints(workers, endpoint)
        sim = self.cell.spec.hardware.sim
        job = {"parent": os.getpid(), "cell": str(self.cell.path), "profile": sim.profile if sim is not None else None,
               "name": self.name, "task": self.task, "runs_root": None if runs_root is None else str(runs_root),
               "record": record, "sensors": self.sensors}
        ctx = mp.get_context("spawn")  # a fresh interpreter: no Zenoh session or thread inherited
        results: Any = ctx.Queue()
        procs = []
        for i in range(workers):
            share = [(s.sample_id, s.index, s.seed, s.offset) for s in todo[i::workers]]
            if share:
                procs.append(ctx.Process(target=_worker, args=(job, endpoints[i], share, results), daemon=True))
        by_id = {s.sample_id: s for s in todo}
        stored = missed = 0
        run_dirs: list[str] = []

        def take(msg: tuple[Any, ...]) -> None:
            nonlocal stored, missed
            if msg[0] == "sample":
                _, sid, row, draws = msg
                if self.store_result(by_id[sid], row, draws, on_sample):
                    stored += 1
                else:
                    missed += 1
            else:  # ("done", run_dir)
                run_dirs.append(msg[1])

        errors = drain_workers(procs, results, take)
        if errors:
            raise CampaignError(f"{self.out}: {errors[0]} (the samples stored so far are kept)")
        ds = self.writer.load()
        return {"dataset": str(self.out), "samples": len(ds), "stored_now": stored, "missed": missed,
                "counts": ds.manifest["counts"], "wall_s": round(time.monotonic() - t0, 1),
                "workers": workers, "run_dirs": sorted(run_dirs)}


def drain_workers(procs: list[Any], results: Any, take: Callable[[tuple[Any, ...]], None]) -> list[str]:
    """Start the worker processes ``procs`` and hand each message they put on ``results`` to
    ``take`` until every one has said ``("done", ...)`` or ``("error", line)`` (``take`` sees
    the "done" ones too); then reap them (terminated if they hang). The errors, one line each
    ("a campaign worker died" if they all went without a word)."""
    done = 0
    errors: list[str] = []
    try:
        for p in procs:
            p.start()
        while done < len(procs):
            try:
                msg = results.get(timeout=1.0)
            except queue.Empty:
                if not any(p.is_alive() for p in procs) and results.empty():
                    errors.append("a campaign worker died")
                    break
                continue
            if msg[0] == "error":
                done += 1
                errors.append(msg[1])
                continue
            done += msg[0] == "done"
            take(msg)
    finally:
        for p in procs:
            if p.pid is None:  # never started
                continue
            p.join(timeout=30.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=10.0)
    return errors


def worker_endpoints(n: int, endpoint: str | None) -> list[str]:
    """Each worker's endpoint: ``endpoint``'s port + i (``tcp/HOST:PORT``), else free loopback ports."""
    if endpoint:
        proto, _, rest = endpoint.partition("/")
        host, _, port = rest.rpartition(":")
        if not (proto and host and port.isdigit()):
            raise CampaignError(f"--endpoint {endpoint}: workers need a PROTOCOL/HOST:PORT endpoint")
        return [f"{proto}/{host}:{int(port) + i}" for i in range(n)]
    out = []
    for _ in range(n):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.bind(("127.0.0.1", 0))
            out.append(f"tcp/127.0.0.1:{sock.getsockname()[1]}")
    return out


def _worker(job: dict[str, Any], endpoint: str, share: list[tuple[int, int, int, tuple[float, float]]],
            results: Any) -> None:
    """One worker process: its own simulator and controller, its share of the samples."""
    try:
        from controller.runner import CellRun, load, with_profile

        cell = with_profile(load(job["cell"]), job["profile"])
        with CellRun(cell, endpoint=endpoint, runs_root=job["runs_root"], record=job["record"],
                     net=cell.base_dir / NET) as cell_run:
            def one(index: int, seed: int, offset: tuple[float, float]) -> Any:
                return cell_run.cycle(index, seed, offset, reason=f"campaign {job['name']}/{job['task']}")

            for sid, index, seed, offset in share:
                if os.getppid() != job["parent"]:
                    return  # the collecting process died (SIGKILL): nobody stores what we would collect
                row, draws = sample_of(one, index, seed, tuple(offset), job["sensors"])
                results.put(("sample", sid, None if row is None else row.tolist(), draws))
            results.put(("done", str(cell_run.run_dir)))
    except Exception as exc:  # reported by the parent as one line
        results.put(("error", f"worker on {endpoint}: {type(exc).__name__}: {exc}"))
