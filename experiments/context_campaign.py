"""Seed 000's failure-context campaign (section 3.2): offsets in x or y, the outcome recorded.

The peg-in-hole protocol: the hole is displaced along x or y by -10..10 mm in 1 mm steps (40
failure cases), each attempted ``attempts`` times (paper: 3), plus ``successes`` attempts with
no offset (paper: 60); 180 entries in all. A task with bad parts (the copper ring's, section 3.3)
adds ``bad_parts`` attempts with the simulator's bad part (``hardware.sim.errors.bad_part``, or
its ``bad_part_kind`` when that is none) and no offset, labelled ``bad_part``
(:func:`classifiers.pct.ring_hierarchy`'s level-1 class). The robot moves down until the force passes 10 N
(``nets/collect_contact.yaml``: the approach holds 10 N, then waits for the force to settle)
and at the stop the campaign keeps, per attempt:

- the settled wrench of every F/T sensor (the "force and torque measurements captured when the
  insertion was complete or stopped") and the wrist sensor's origin in the TCP frame;
- every F/T sensor's series over the cycle (1 kHz, as seed 000's entries hold "the time series
  of force and torque measurements"; :meth:`Record.ft`);
- a camera snapshot of the outcome: RGB, the simulator's instance labels and their part names
  (the labels are the segmentation network's training targets and the ground-truth ablation);
- the peg's geometry (shape, size, length, where it is grasped);
- the label path of the hierarchy (``none``, ``x/x-/6``, ``bad_part``:
  :func:`classifiers.pct.pih_hierarchy`, :func:`classifiers.pct.ring_hierarchy`), whether the
  part was the bad one, the injected offset, the cycle's seed and the simulator's ground truth
  (inserted or not, the peg and hole poses).

Each attempt is one file ``attempts/<id>.npz`` (arrays and a JSON header; written to a
temporary name and renamed, so a killed campaign leaves no half attempt) and one line of
``attempts.jsonl`` (appended and synced after its file): a campaign resumes where it stopped.
Ids are a function of the campaign seed and the attempt's index.

    python -m experiments.context_campaign cells/pih_single_arm.yaml --out data/seed000/pih
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bus.errors import BusError
from bus.keys import CellKeys
from bus.messages.hw import CameraRequest, InfoRequest, WrenchBatch
from bus.pubsub import subscribe_ordered
from bus.rpc import CommandClient, CommandError

NET = "nets/collect_contact.yaml"
ATTEMPTS_FILE = "attempts.jsonl"
MANIFEST = "manifest.json"
FORMAT = "petricell-context-campaign/1"
#: the largest attempt file load() accepts (a 1920x1080 snapshot with labels is ~10 MB)
MAX_ATTEMPT_BYTES = 64 * 1024 * 1024


class ContextCampaignError(Exception):
    """The campaign cannot run or its directory cannot be read; the message is one line."""


@dataclass(frozen=True)
class Attempt:
    """One planned attempt: id, index, cycle seed, hole offset (m, world x/y), label path, and
    whether the sim's bad part is injected (then with no offset)."""

    attempt_id: int
    index: int
    seed: int
    offset: tuple[float, float]
    label: str
    bad_part: bool = False


def label_of(axis: str, mm: int) -> str:
    """The hierarchy path of an offset of ``mm`` (signed, whole mm) along ``axis``."""
    if mm == 0:
        return "none"
    sign = "+" if mm > 0 else "-"
    return f"{axis}/{axis}{sign}/{abs(mm)}"


BAD_PART = "bad_part"


def plan(seed: int = 0, *, attempts: int = 3, successes: int = 60, max_mm: int = 10,
         bad_parts: int = 0) -> list[Attempt]:
    """The attempts of a campaign, in order; deterministic in ``seed``.

    Round ``r`` of ``attempts`` tries every failure case once (x then y, -max..max mm) and a
    share of the successes and of the ``bad_parts``, so a campaign stopped early still covers
    every case. With ``bad_parts=0`` the plan (and so every id) is the one campaigns had before
    bad parts existed: their directories still resume."""
    for name, value, least in (("attempts", attempts, 1), ("max_mm", max_mm, 1), ("successes", successes, 0),
                               ("bad_parts", bad_parts, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{name} must be a whole number of at least {least}, got {value!r}")
    cases = [(axis, mm) for axis in "xy" for mm in range(-max_mm, max_mm + 1) if mm != 0]
    order: list[tuple[str, int]] = []
    for r in range(attempts):
        n_ok = successes // attempts + (r < successes % attempts)
        n_bad = bad_parts // attempts + (r < bad_parts % attempts)
        # the round's successes and bad parts spread evenly between its failure cases (a sort
        # is stable: on equal keys a failure case comes first, then a success, then a bad part)
        keyed = ([(i / len(cases), c) for i, c in enumerate(cases)] + [((j + 0.5) / n_ok, ("x", 0)) for j in range(n_ok)]
                 + [((j + 0.5) / n_bad, (BAD_PART, 0)) for j in range(n_bad)])
        order += [c for _, c in sorted(keyed, key=lambda kc: kc[0])]
    out: list[Attempt] = []
    for case in order:
        i = len(out)
        axis, mm = case
        aid, cycle_seed = seed * 1_000_000 + i, seed * 1_000_003 + i
        if axis == BAD_PART:
            out.append(Attempt(aid, i, cycle_seed, (0.0, 0.0), BAD_PART, bad_part=True))
            continue
        offset = (mm / 1000.0, 0.0) if axis == "x" else (0.0, mm / 1000.0)
        out.append(Attempt(aid, i, cycle_seed, offset, label_of(axis, mm)))
    return out


# -- storage ------------------------------------------------------------------------------------


def _manifest(out: Path, protocol: dict[str, Any]) -> None:
    path = out / MANIFEST
    if path.exists():
        try:
            have = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ContextCampaignError(f"{path}: not a campaign manifest ({type(exc).__name__})") from None
        if not isinstance(have, dict) or have.get("format") != FORMAT:
            raise ContextCampaignError(f"{path}: not a {FORMAT} manifest")
        old = have.get("protocol")
        if isinstance(old, dict):  # a manifest from before bad parts had none
            old = {"bad_parts": 0, **old}
        if old != protocol:
            raise ContextCampaignError(f"{path}: holds another campaign (protocol {have.get('protocol')})")
        return
    out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"format": FORMAT, "protocol": protocol}, indent=1), encoding="utf-8")
    os.replace(tmp, path)


def stored_ids(out: Path) -> set[int]:
    """Ids of the attempts whose line is in ``attempts.jsonl`` (a torn last line is ignored)."""
    path = out / ATTEMPTS_FILE
    if not path.exists():
        return set()
    ids = set()
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                ids.add(int(json.loads(line)["id"]))
            except (ValueError, KeyError, TypeError):
                continue  # a line torn by a kill mid-append: that attempt is run again
    return ids


def store(out: Path, record: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write one attempt: its file (atomically), then its line (synced)."""
    folder = out / "attempts"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"{record['id']}.npz"
    tmp = folder / f".{record['id']}.tmp.npz"
    header = np.frombuffer(json.dumps(record).encode("utf-8"), dtype=np.uint8)
    with open(tmp, "wb") as f:
        np.savez_compressed(f, header=header, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)
    with open(out / ATTEMPTS_FILE, "a", encoding="utf-8") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


@dataclass
class Record:
    """One stored attempt, read back: its JSON record and its snapshot arrays."""

    meta: dict[str, Any]
    rgb: np.ndarray
    labels: np.ndarray
    names: dict[int, str]
    path: Path | None = None

    @property
    def label(self) -> str:
        return str(self.meta["label"])

    @property
    def bad_part(self) -> bool:
        """Whether the attempt had the sim's bad part (a record from before bad parts: no)."""
        return bool(self.meta.get("bad_part", False))

    def wrench(self, sensor: str) -> np.ndarray:
        return np.asarray(self.meta["wrench"][sensor], dtype=np.float64)

    def mask(self, part: str) -> np.ndarray:
        ids = [i for i, n in self.names.items() if n == part]
        return np.isin(self.labels, ids)

    def ft(self, sensor: str) -> tuple[np.ndarray, np.ndarray]:
        """The attempt's F/T series of ``sensor``: times (s, the driver clock from the cycle's
        reset) and wrenches (n, 6), read from its file when asked (they are not kept in memory)."""
        where = self.path or "(no file)"
        if sensor not in self.meta.get("series", []):
            raise ContextCampaignError(f"{where}: no F/T series of {sensor!r} (have {self.meta.get('series', [])})")
        try:
            with np.load(self.path, allow_pickle=False) as z:  # type: ignore[arg-type]
                t, w = z[f"ft_t_{sensor}"], z[f"ft_{sensor}"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ContextCampaignError(f"{where}: not a campaign attempt ({type(exc).__name__})") from None
        if t.ndim != 1 or w.shape != (len(t), 6) or not (np.isfinite(t).all() and np.isfinite(w).all()):
            raise ContextCampaignError(f"{where}: the {sensor} series is not (n,) times and (n, 6) finite wrenches")
        return t.astype(np.float64), w.astype(np.float64)


def load(out: str | Path) -> list[Record]:
    """Every stored attempt of a campaign directory, in index order; :class:`ContextCampaignError`
    naming the file for anything that is not what a campaign writes."""
    out = Path(out)
    if not (out / MANIFEST).exists():
        raise ContextCampaignError(f"{out}: no {MANIFEST}: not a context campaign")
    lines: dict[int, dict[str, Any]] = {}
    with open(out / ATTEMPTS_FILE, encoding="utf-8") as f:
        for n, line in enumerate(f, start=1):
            try:
                rec = json.loads(line)
                lines[int(rec["id"])] = rec
            except (ValueError, KeyError, TypeError):
                if line.endswith("\n"):  # only a torn last line may be bad
                    raise ContextCampaignError(f"{out / ATTEMPTS_FILE}:{n}: not an attempt record") from None
    records = []
    for aid, meta in sorted(lines.items(), key=lambda kv: kv[1].get("index", 0)):
        path = out / "attempts" / f"{aid}.npz"
        records.append(_read(path, meta))
    return records


def _read(path: Path, meta: dict[str, Any]) -> Record:
    try:
        if path.stat().st_size > MAX_ATTEMPT_BYTES:
            raise ContextCampaignError(f"{path}: larger than {MAX_ATTEMPT_BYTES} bytes")
        with np.load(path, allow_pickle=False) as z:
            rgb, labels = z["rgb"], z["labels"]
            names = {int(k): str(v) for k, v in json.loads(bytes(z["header"]).decode("utf-8"))["names"].items()}
    except ContextCampaignError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ContextCampaignError(f"{path}: not a campaign attempt ({type(exc).__name__})") from None
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or labels.shape != rgb.shape[:2]:
        raise ContextCampaignError(f"{path}: rgb {rgb.shape} {rgb.dtype} / labels {labels.shape} are not a snapshot")
    return Record(meta, rgb, labels.astype(np.int64), names, path)


# -- collecting ---------------------------------------------------------------------------------


def pending(attempts: Sequence[Attempt], out: Path) -> Iterator[Attempt]:
    have = stored_ids(out)
    return (a for a in attempts if a.attempt_id not in have)


def _settled(skills: list[dict[str, Any]]) -> dict[str, list[float]] | None:
    for rec in reversed(skills):
        if rec["kind"] == "wait_stable" and rec["event"] == "done":
            return {s: [float(v) for v in w] for s, w in rec["data"]["wrench"].items()}
    return None


class Snapshots:
    """The cell's camera, its drivers' sensor frames and its F/T streams (``sensors``), on the
    controller's session: :meth:`start_series` before an attempt's cycle, :meth:`series` after
    it gives each sensor's samples of that cycle."""

    def __init__(self, session: Any, cell: str, camera: str, driver: str, sensors: Sequence[str] = ()) -> None:
        keys = CellKeys(cell)
        self._camera = CommandClient(session, keys.camera(camera), timeout=10.0)
        self._info = CommandClient(session, keys.hw_info(driver), timeout=5.0)
        self.origins: dict[str, list[float]] | None = None
        self._batches: dict[str, list[WrenchBatch]] = {s: [] for s in sensors}
        routes = {keys.ft(s): (WrenchBatch, self._keep(s)) for s in sensors}
        self._sub = subscribe_ordered(session, keys.prefix + "/**", routes) if routes else None

    def _keep(self, sensor: str) -> Callable[[str, WrenchBatch], None]:
        def on_batch(_key: str, msg: WrenchBatch) -> None:
            self._batches[sensor].append(msg)  # list.append is atomic: the callback's thread may differ
        return on_batch

    def start_series(self) -> None:
        for s in self._batches:
            self._batches[s] = []

    def series(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each sensor's ``(t, wrench)`` since :meth:`start_series`, from the driver clock's
        last restart on (the cycle's reset restarts it: what came before is the last cycle's).
        How many samples came after the cycle's end depends on timing: the caller cuts there."""
        out = {}
        for s, batches in self._batches.items():
            batches = list(batches)
            t = np.concatenate([b.t for b in batches]) if batches else np.zeros(0)
            w = np.concatenate([b.wrench for b in batches]) if batches else np.zeros((0, 6))
            back = np.flatnonzero(np.diff(t) < 0)
            first = int(back[-1]) + 1 if len(back) else 0
            out[s] = (t[first:].astype(np.float64), w[first:].astype(np.float32))
        return out

    def sensor_origins(self) -> dict[str, list[float]]:
        if self.origins is None:
            info = self._info.call(InfoRequest(id=0))
            self.origins = {s.name: [float(v) for v in s.origin] for s in info.sensors}
        return self.origins

    def take(self) -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
        snap = self._camera.call(CameraRequest(id=0))
        return snap.rgb, snap.masks, {p.id: p.name for p in snap.parts}

    def close(self) -> None:
        if self._sub is not None:
            self._sub.close()
        self._camera.close()
        self._info.close()


def collect(cell_path: str | Path, out: str | Path, *, seed: int = 0, attempts: int = 3, successes: int = 60,
            max_mm: int = 10, bad_parts: int = 0, endpoint: str | None = None, profile: str | None = None,
            runs_root: str | Path | None = None, workers: int = 1,
            on_attempt: Callable[[Attempt, bool], None] | None = None) -> dict[str, Any]:
    """Run every pending attempt of the campaign on the cell's simulator and store it; counts.

    ``endpoint`` defaults to a free loopback port (never the cell's own: another run may be on
    it). An attempt whose cycle faulted is run again once; one with no settled contact at all is
    missed (counted, not stored). ``bad_parts``: attempts with the sim's bad part (:func:`plan`).
    ``workers`` > 1: that many simulator + controller pairs, each in a process of its own on its
    own endpoint (``endpoint``'s port + i, else free ports), each given every ``workers``-th
    pending attempt; this process stores what they measure, so the campaign's files are the
    same as one worker's (an attempt's cycle is a function of its seed, not of its worker)."""
    from bus.testing import free_port
    from controller.runner import CellRun, RunError, with_profile
    from controller.runner import load as load_cell

    out = Path(out)
    if workers < 1:
        raise ContextCampaignError(f"workers: at least 1, got {workers}")
    planned = plan(seed, attempts=attempts, successes=successes, max_mm=max_mm, bad_parts=bad_parts)
    try:
        cell = with_profile(load_cell(cell_path), profile)
    except RunError as exc:
        raise ContextCampaignError(str(exc)) from None
    spec = cell.spec
    if spec.hardware.sim is None or spec.hardware.camera is None:
        raise ContextCampaignError(f"{cell_path}: the campaign needs a simulated cell with a camera")
    protocol = {"campaign": "seed000", "cell": spec.cell, "seed": seed, "attempts": attempts,
                "successes": successes, "max_mm": max_mm, "bad_parts": bad_parts, "profile": profile or "nominal", "net": NET}
    _manifest(out, protocol)
    p = spec.hardware.sim.peg  # the part geometry the contact point needs (seed 000 eq. 1-2)
    peg = {"shape": p.shape, "size": p.size, "length": p.length, "grasp_from_top": p.grasp_from_top}
    todo = list(pending(planned, out))
    stored = missed = 0
    t0 = time.monotonic()
    if not todo:  # nothing to collect: no simulator to start (it took ~9 s to say so)
        return {"campaign": str(out), "stored_now": 0, "missed": 0, "attempts": len(stored_ids(out)), "wall_s": 0.0}
    if workers > 1:
        stored, missed = _collect_parallel(cell, todo, out, peg, workers, endpoint, runs_root, on_attempt)
        return {"campaign": str(out), "stored_now": stored, "missed": missed, "attempts": len(stored_ids(out)),
                "wall_s": round(time.monotonic() - t0, 1), "workers": workers}
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
    try:
        with CellRun(cell, endpoint=endpoint, runs_root=runs_root or out / "runs", record=False,
                     net=cell.base_dir / NET) as run:
            ctl = run.controller
            assert ctl is not None
            cams = Snapshots(ctl.session, spec.cell, spec.hardware.camera.name, spec.hardware.driver,
                             [f.name for f in spec.hardware.ft_sensors])
            try:
                for a in todo:
                    ok = _one(run, cams, a, out, peg)
                    stored += ok
                    missed += not ok
                    if on_attempt:
                        on_attempt(a, ok)
            finally:
                cams.close()
    except (BusError, CommandError) as exc:
        raise ContextCampaignError(f"{out}: {exc} (the attempts stored so far are kept)") from None
    except RunError as exc:  # the run could not start (e.g. another driver on its endpoint)
        raise ContextCampaignError(str(exc)) from None
    return {"campaign": str(out), "stored_now": stored, "missed": missed,
            "attempts": len(stored_ids(out)), "wall_s": round(time.monotonic() - t0, 1)}


def _one(run: Any, cams: Snapshots, a: Attempt, out: Path, peg: dict[str, Any]) -> bool:
    """Run attempt ``a`` and store it; whether it was stored (else missed)."""
    measured = _measure(run, cams, a, peg)
    if measured is not None:
        store(out, *measured)
    return measured is not None


def _measure(run: Any, cams: Snapshots, a: Attempt,
             peg: dict[str, Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """Run attempt ``a``: its record and arrays, or None when it had no settled contact."""
    for _ in range(2):
        # a bad part's cycle is the same net (collect_contact: down to 10 N, settle): the net
        # says success when the contact settled, the record's label and flag say it was bad
        cams.start_series()
        result = run.cycle(a.index, a.seed, a.offset, bad_part=a.bad_part or None, reason="campaign seed000")
        if result.outcome != "fault":
            break
    wrench = _settled(result.skills) if result.outcome == "success" else None
    if wrench is None or not all(np.isfinite(v).all() for v in wrench.values()):
        return None
    rgb, labels, names = cams.take()
    truth = result.truth or {}
    record = {
        "id": a.attempt_id, "index": a.index, "seed": a.seed, "label": a.label, "bad_part": a.bad_part,
        "offset_m": list(a.offset), "wrench": wrench, "sensor_origin": cams.sensor_origins(),
        "inserted": bool(truth.get("inserted", False)),
        "insertion_depth_m": float(truth.get("insertion_depth_m", 0.0)),
        "peg_pose": truth.get("peg_pose"), "hole_pose": truth.get("hole_pose"),
        "profile": {k: list(v) for k, v in ((result.injection or {}).get("profile") or {}).items()},
        "names": {str(k): v for k, v in names.items()},
        "peg": peg,
    }
    arrays = {"rgb": np.ascontiguousarray(rgb, dtype=np.uint8), "labels": np.ascontiguousarray(labels, dtype=np.uint16)}
    series = cams.series()
    for sensor, (t, w) in series.items():  # the cycle's F/T series, as seed 000's entries hold
        keep = t <= result.sim_s + 1e-9  # up to the net's end: later samples came while the sim was held
        arrays[f"ft_t_{sensor}"], arrays[f"ft_{sensor}"] = t[keep], w[keep]
    record["series"] = sorted(series)
    return record, arrays


def _collect_parallel(cell: Any, todo: list[Attempt], out: Path, peg: dict[str, Any], workers: int,
                      endpoint: str | None, runs_root: str | Path | None,
                      on_attempt: Callable[[Attempt, bool], None] | None) -> tuple[int, int]:
    """:func:`collect` with ``workers`` processes; (stored, missed). A worker that fails or dies
    is one line; what was stored before stays."""
    import multiprocessing as mp

    from experiments.campaign import CampaignError, drain_workers, worker_endpoints

    try:
        endpoints = worker_endpoints(workers, endpoint)
    except CampaignError as exc:
        raise ContextCampaignError(str(exc)) from None
    sim = cell.spec.hardware.sim
    job = {"parent": os.getpid(), "cell": str(cell.path), "profile": sim.profile if sim is not None else None,
           "runs_root": str(runs_root or out / "runs"), "peg": peg}
    ctx = mp.get_context("spawn")  # a fresh interpreter: no Zenoh session or thread inherited
    results: Any = ctx.Queue()
    by_index = {a.index: a for a in todo}
    procs = [ctx.Process(target=_worker, args=(job, endpoints[i], todo[i::workers], results), daemon=True)
             for i in range(workers) if todo[i::workers]]
    stored = missed = 0

    def take(msg: tuple[Any, ...]) -> None:
        nonlocal stored, missed
        if msg[0] != "attempt":
            return  # ("done",)
        _, index, measured = msg
        if measured is not None:
            store(out, *measured)
        stored += measured is not None
        missed += measured is None
        if on_attempt:
            on_attempt(by_index[index], measured is not None)

    errors = drain_workers(procs, results, take)
    if errors:
        raise ContextCampaignError(f"{out}: {errors[0]} (the attempts stored so far are kept)")
    return stored, missed


def _worker(job: dict[str, Any], endpoint: str, attempts: list[Attempt], results: Any) -> None:
    """One worker process: its own simulator and controller, its share of the attempts; each
    measured attempt goes back to the collecting process, which stores it."""
    try:
        from controller.runner import CellRun, load, with_profile

        cell = with_profile(load(job["cell"]), job["profile"])
        spec = cell.spec
        assert spec.hardware.camera is not None
        with CellRun(cell, endpoint=endpoint, runs_root=job["runs_root"], record=False, net=cell.base_dir / NET) as run:
            assert run.controller is not None
            cams = Snapshots(run.controller.session, spec.cell, spec.hardware.camera.name, spec.hardware.driver,
                             [f.name for f in spec.hardware.ft_sensors])
            try:
                for a in attempts:
                    if os.getppid() != job["parent"]:
                        return  # the collecting process died (SIGKILL): nobody stores what we would measure
                    results.put(("attempt", a.index, _measure(run, cams, a, job["peg"])))
            finally:
                cams.close()
        results.put(("done",))
    except Exception as exc:  # reported by the parent as one line
        results.put(("error", f"worker on {endpoint}: {type(exc).__name__}: {exc}"))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.context_campaign", description=__doc__.splitlines()[0])
    p.add_argument("cell")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--attempts", type=int, default=3)
    p.add_argument("--successes", type=int, default=60)
    p.add_argument("--max-mm", type=int, default=10)
    p.add_argument("--bad-parts", type=int, default=0, help="attempts with the sim's bad part (default 0)")
    p.add_argument("--profile", default=None)
    p.add_argument("--workers", type=int, default=1, help="simulator + controller pairs, each a process (default 1)")
    args = p.parse_args(argv)

    def show(a: Attempt, ok: bool) -> None:
        print(f"{a.index:4d} {a.label:10s} {'stored' if ok else 'missed'}", file=sys.stderr, flush=True)

    try:
        counts = collect(args.cell, args.out, seed=args.seed, attempts=args.attempts, successes=args.successes,
                         max_mm=args.max_mm, workers=args.workers, bad_parts=args.bad_parts, profile=args.profile, on_attempt=show)
    except (ContextCampaignError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(counts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
