"""Contact-state campaigns from the simulator's ground truth (issue 17, seed 004).

Runs a cell (by default the shipped single-arm one) for N cycles against the simulator with
its recording on, reads the run's ``run.mcap`` back and turns every cycle into one labelled
time series: the wrist F/T ``(T, 6)`` at 1 kHz, and per sample the contact state the sim's
ground truth (``/sim/truth``, 100 Hz) reported last *at or before* the sample's time
(sample-and-hold: a label is never taken from the future; samples before a cycle's first truth
message are dropped). The states are seed 004's: ``none``, ``chamfer``, ``insertion``,
``full_insertion`` (sim/world.py ``truth()``).

    python -m experiments.contact_campaign collect --cycles 20 --seed 0 --clearance tight --out data/contact
    python -m experiments.contact_campaign train --data data/contact --test-seeds 1 \\
        --out models/pih_single_arm/contact_window_rf

``--clearance`` is the hole's total clearance, set in memory (the cell file is untouched):
``tight`` 0.11 mm and ``loose`` 0.17 mm (seed 004's two pegs, docs/sim.md), ``cell`` the
cell's own, or a number in millimetres. The dataset is :mod:`classifiers.dataset`'s format
(``manifest.json`` + one ``.npz``, ``allow_pickle=False``, every append atomic), one row per
sample, with the extra columns ``series`` (which series a row belongs to, rows in time order
by ``sample_id``), ``t`` (driver clock, s), ``seed``, ``cycle`` and ``clearance_m``: a campaign
run again into the same directory appends its series after the ones stored (other seeds or
clearances). :func:`load_series` gives the series back as lists for
``classifiers.SEQUENCES`` models.

Only public APIs: :mod:`controller.runner` runs the cell and reads its recording back.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import classifiers
from classifiers.dataset import DatasetWriter, create_dataset, load_dataset
from classifiers.errors import ClassifierError, DatasetError
from classifiers.spec import wrench_features

#: seed 004's contact states, in the order the sim's truth names them
CONTACT_STATES = ("none", "chamfer", "insertion", "full_insertion")
#: seed 004's two pegs' total clearance (m): Peg 1 tight, Peg 2 loose
CLEARANCES = {"tight": 0.00011, "loose": 0.00017}
DEFAULT_CELL = Path(__file__).resolve().parents[1] / "cells" / "pih_single_arm.yaml"
SENSOR = "wrist"
TASK = "contact_state"
#: rows of one series are ``series * SERIES_STRIDE + i``: unique, and in time order
SERIES_STRIDE = 10_000_000


class ContactCampaignError(Exception):
    """A campaign that cannot run, read its recording or store its data; one line."""


@dataclass(frozen=True)
class Series:
    """One cycle's labelled series: sample times (driver clock, s), wrenches ``(T, 6)`` and
    the contact state at each sample (sample-and-hold of the sim's truth)."""

    cycle: int
    t: np.ndarray
    wrench: np.ndarray
    labels: np.ndarray


def clearance_m(value: str) -> float | None:
    """``tight``/``loose`` (seed 004), ``cell`` (None: the cell's own) or millimetres."""
    if value in CLEARANCES:
        return CLEARANCES[value]
    if value == "cell":
        return None
    try:
        mm = float(value)
    except ValueError:
        raise ContactCampaignError(f"--clearance {value!r}: tight, loose, cell or a number of mm") from None
    if not 0.0 <= mm <= 2.0:
        raise ContactCampaignError(f"--clearance {value!r}: total clearance must be 0-2 mm")
    return mm / 1000.0


def configure(cell_path: str | Path, clearance: float | None) -> Any:
    """The cell, loaded and checked, with its hole's clearance set in memory (``None``: as is)."""
    from controller.runner import load

    cell = load(cell_path)
    sim = cell.spec.hardware.sim
    if sim is None:
        raise ContactCampaignError(f"{cell_path}: not a simulated cell (no hardware.sim): no ground truth")
    if clearance is None:
        return cell
    hw = cell.spec.hardware
    hole = sim.hole.model_copy(update={"clearance": float(clearance)})
    out = copy.copy(cell)
    out.spec = cell.spec.model_copy(update={"hardware": hw.model_copy(update={"sim": sim.model_copy(update={"hole": hole})})})
    return out


def _segments(t: np.ndarray) -> list[np.ndarray]:
    """Index runs between the driver clock's resets (each cycle restarts the sim's clock)."""
    if len(t) == 0:
        return []
    return np.split(np.arange(len(t)), np.flatnonzero(np.diff(t) < 0) + 1)


def extract(mcap: str | Path, sensor: str = SENSOR) -> list[Series]:
    """Every cycle of a recording as a labelled :class:`Series` (see the module doc).

    The recording holds the driver's clock, which restarts at every cycle's reset; F/T runs and
    truth runs between resets are paired by their wall-clock log times (the truth's ``cycle``
    names the cycle). The run before the first cycle (truth ``cycle`` 0: the arm at home) is
    left out."""
    from controller.runner import RunError, recorded_ft, recorded_messages

    path = Path(mcap)
    try:
        streams = recorded_ft(path)
        truth = recorded_messages(path, ["/sim/truth"])
    except RunError as exc:
        raise ContactCampaignError(str(exc)) from None
    if sensor not in streams:
        raise ContactCampaignError(f"{path}: no /ft/{sensor} stream in the recording (has {sorted(streams)})")
    if not truth:
        raise ContactCampaignError(f"{path}: no /sim/truth messages in the recording")
    ft = streams[sensor]
    try:
        tt = np.array([float(m.data["t"]) for m in truth])
        tlog = np.array([m.log_ns for m in truth], dtype=np.int64)
        state = np.array([str(m.data["contact"]) for m in truth])
        tcycle = np.array([int(m.data["cycle"]) for m in truth])
    except (KeyError, TypeError, ValueError):
        raise ContactCampaignError(f"{path}: a /sim/truth message lacks t, contact or cycle") from None
    unknown = sorted(set(state) - set(CONTACT_STATES))
    if unknown:
        raise ContactCampaignError(f"{path}: /sim/truth contact states {unknown} are not {list(CONTACT_STATES)}")
    truth_runs = _segments(tt)
    spans = [(tlog[r[0]], tlog[r[-1]]) for r in truth_runs]
    out: list[Series] = []
    for run in _segments(ft.t):
        lo, hi = ft.log_ns[run[0]], ft.log_ns[run[-1]]
        overlap = [max(0, min(hi, b) - max(lo, a)) for a, b in spans]
        k = int(np.argmax(overlap))
        tr = truth_runs[k]
        cycle = int(tcycle[tr[0]])
        if overlap[k] <= 0 or cycle < 1:
            continue
        t = ft.t[run]
        held = np.searchsorted(tt[tr], t, side="right") - 1  # the newest truth at or before t
        keep = held >= 0
        if keep.sum() < 2:
            continue
        out.append(Series(cycle, t[keep], ft.wrench[run][keep], state[tr][held[keep]]))
    return out


def run_campaign(cell: Any, *, cycles: int, seed: int, runs_root: str | Path | None = None,
                 endpoint: str | None = None, progress: Any = None) -> tuple[Path, list[Any]]:
    """Run ``cycles`` cycles with the recording on; the run directory and the cycle results."""
    from controller.runner import RunError, run_completed

    try:
        summary = run_completed(cell, cycles=cycles, seed=seed, each=progress, endpoint=endpoint,
                                runs_root=runs_root, record=True)
    except RunError as exc:
        raise ContactCampaignError(str(exc)) from None
    return Path(summary.run_dir), summary.results


def store(out: str | Path, series: Sequence[Series], *, seed: int, clearance: float,
          protocol: dict[str, Any]) -> dict[str, Any]:
    """Append ``series`` to the dataset ``out`` (created on first use); its manifest's counts."""
    out = Path(out)
    features = wrench_features(SENSOR)
    extra = {"series": "int64", "t": "float64", "seed": "int64", "cycle": "int64", "clearance_m": "float64"}
    try:
        if (out / "manifest.json").exists():
            writer = DatasetWriter.open(out)
            ds = writer.load()
            if list(ds.features) != list(features) or ds.labels != list(CONTACT_STATES):
                raise ContactCampaignError(f"{out}: exists and is not a wrist contact-state dataset")
            if ds.manifest.get("task") != TASK or set(ds.extra) != set(extra):
                raise ContactCampaignError(f"{out}: exists and is not a contact-state series dataset")
            first = int(ds.extra["series"].max()) + 1 if len(ds) else 0
        else:
            writer = create_dataset(out, features=features, labels=list(CONTACT_STATES), task=TASK,
                                    protocol=protocol, seeds=[seed], sim_version="petricell-sim/1",
                                    extra_columns=extra)
            first = 0
        if not series:
            return writer.load().manifest
        ids = np.concatenate([(first + i) * SERIES_STRIDE + np.arange(len(s.t)) for i, s in enumerate(series)])
        n = [len(s.t) for s in series]
        ds = writer.append(
            np.vstack([s.wrench for s in series]), np.concatenate([s.labels for s in series]), ids, seeds=[seed],
            series=np.repeat(np.arange(first, first + len(series)), n), t=np.concatenate([s.t for s in series]),
            seed=np.full(sum(n), seed), cycle=np.repeat([s.cycle for s in series], n),
            clearance_m=np.full(sum(n), float(clearance)))
    except DatasetError as exc:
        raise ContactCampaignError(str(exc)) from None
    return ds.manifest


def load_series(paths: str | Path | Sequence[str | Path], seeds: Sequence[int] | None = None
                ) -> tuple[list[np.ndarray], list[np.ndarray], list[dict[str, Any]]]:
    """The series of one or more contact datasets (only those of ``seeds`` if given): wrenches,
    labels and per series ``{dataset, series, seed, cycle, clearance_m}``."""
    if isinstance(paths, str | Path):
        paths = [paths]
    X, Y, info = [], [], []
    for p in paths:
        try:
            ds = load_dataset(p)
        except DatasetError as exc:
            raise ContactCampaignError(str(exc)) from None
        if ds.manifest.get("task") != TASK or "series" not in ds.extra:
            raise ContactCampaignError(f"{p}: not a contact-state series dataset (task {ds.manifest.get('task')!r})")
        order = np.argsort(ds.sample_id, kind="stable")
        sid = ds.extra["series"][order]
        for s in np.unique(sid):
            rows = order[sid == s]
            seed = int(ds.extra["seed"][rows[0]])
            if seeds is not None and seed not in seeds:
                continue
            X.append(ds.X[rows])
            Y.append(np.asarray(ds.y[rows]).astype(str))
            info.append({"dataset": str(p), "series": int(s), "seed": seed, "cycle": int(ds.extra["cycle"][rows[0]]),
                         "clearance_m": float(ds.extra["clearance_m"][rows[0]])})
    return X, Y, info


def _collect(args: argparse.Namespace) -> dict[str, Any]:
    clearance = clearance_m(args.clearance)
    cell = configure(args.cell, clearance)
    used = float(cell.spec.hardware.sim.hole.clearance)
    t0 = time.monotonic()

    def progress(r: Any) -> None:
        print(f"cycle {r.cycle}: {r.outcome}, {r.steps} steps", file=sys.stderr, flush=True)

    run_dir, results = run_campaign(cell, cycles=args.cycles, seed=args.seed, runs_root=args.runs,
                                    endpoint=args.endpoint, progress=progress)
    series = extract(run_dir / "run.mcap")
    if len(series) != len(results):
        raise ContactCampaignError(f"{run_dir}: {len(results)} cycles ran, the recording holds {len(series)}")
    protocol = {"cell": str(Path(args.cell)), "labels": "sample-and-hold of /sim/truth contact (100 Hz) at "
                "each 1 kHz wrist sample", "sensor": SENSOR}
    manifest = store(args.out, series, seed=args.seed, clearance=used, protocol=protocol)
    return {"dataset": str(args.out), "run_dir": str(run_dir), "cycles": len(series), "seed": args.seed,
            "clearance_m": used, "success": sum(bool(r.success) for r in results),
            "samples_now": {s: int(sum((x.labels == s).sum() for x in series)) for s in CONTACT_STATES},
            "dataset_samples": manifest["n_samples"], "wall_s": round(time.monotonic() - t0, 1)}


def accuracy(model: Any, X: list[np.ndarray], Y: list[np.ndarray]) -> dict[str, Any]:
    """Per-sample accuracy of ``model``'s causal answers (what a stream says) over ``X``, overall,
    per true state, and the confusion (rows true, columns predicted, :data:`CONTACT_STATES`)."""
    pred = np.concatenate([p for p, _ in model.predict_causal(X)]).astype(str)
    true = np.concatenate(Y).astype(str)
    conf = [[int(((true == a) & (pred == b)).sum()) for b in CONTACT_STATES] for a in CONTACT_STATES]
    per = {a: round(float((pred[true == a] == a).mean()), 4) for a in CONTACT_STATES if (true == a).any()}
    return {"accuracy": round(float((pred == true).mean()), 4), "samples": len(true), "per_state": per,
            "confusion": conf}


def _train(args: argparse.Namespace) -> dict[str, Any]:
    test = set(args.test_seeds)
    X, Y, info = load_series(args.data)
    train_i = [i for i, s in enumerate(info) if s["seed"] not in test]
    test_i = [i for i, s in enumerate(info) if s["seed"] in test]
    if not train_i or not test_i:
        raise ContactCampaignError(f"--test-seeds {sorted(test)}: need series of other seeds to train on and of "
                                   f"these to test on (seeds in the data: {sorted({s['seed'] for s in info})})")
    params: dict[str, Any] = {}
    for kv in args.param:
        k, _, v = kv.partition("=")
        try:
            params[k] = json.loads(v)
        except json.JSONDecodeError:
            params[k] = v
    t0 = time.monotonic()
    try:
        model = classifiers.SEQUENCES.create(args.model, sample_rate_hz=1000.0, **params)
        model.fit([X[i] for i in train_i], [Y[i] for i in train_i])
    except (ClassifierError, ValueError) as exc:
        raise ContactCampaignError(f"{args.model}: {exc}") from None
    fit_s = time.monotonic() - t0
    report = {"model": args.model, "params": model.get_params(deep=False), "data": [str(d) for d in args.data],
              "train": {"series": len(train_i), "seeds": sorted({info[i]["seed"] for i in train_i})},
              "test": {"series": len(test_i), "seeds": sorted(test),
                       **accuracy(model, [X[i] for i in test_i], [Y[i] for i in test_i])},
              "fit_s": round(fit_s, 1)}
    if args.model != "window_rf":  # window_rf's offline answers are its causal ones
        report["test"]["offline_accuracy"] = round(float(model.score([X[i] for i in test_i], [Y[i] for i in test_i])), 4)
    for c in sorted({info[i]["clearance_m"] for i in test_i}):
        idx = [i for i in test_i if info[i]["clearance_m"] == c]
        report["test"][f"clearance_{c * 1000:.2f}mm"] = accuracy(model, [X[i] for i in idx], [Y[i] for i in idx])["accuracy"]
    if args.out:
        classifiers.save_sequence(model, args.out)
        report["saved"] = str(args.out)
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.contact_campaign collect|train ...``; prints a JSON report."""
    ap = argparse.ArgumentParser(prog="python -m experiments.contact_campaign", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="run cycles with the recording on and store the labelled series")
    c.add_argument("--cell", default=str(DEFAULT_CELL))
    c.add_argument("--cycles", type=int, default=20)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--clearance", default="cell", help="tight (0.11 mm), loose (0.17 mm), cell, or mm")
    c.add_argument("--out", required=True, type=Path, help="dataset directory (appended to if it exists)")
    c.add_argument("--runs", default=None, help="runs directory (default: the cell's run.runs_dir)")
    c.add_argument("--endpoint", default=None)
    t = sub.add_parser("train", help="fit a sequence model on some seeds' series, score it on the others")
    t.add_argument("--data", required=True, nargs="+", type=Path)
    t.add_argument("--model", default="window_rf", help="a classifiers.SEQUENCES type (window_rf, hmm_sax, ...)")
    t.add_argument("--param", action="append", default=[], help="KEY=VALUE (JSON values), repeatable")
    t.add_argument("--test-seeds", required=True, type=int, nargs="+")
    t.add_argument("--out", default=None, type=Path, help="model directory (classifiers.save_sequence)")
    args = ap.parse_args(argv)
    if getattr(args, "cycles", 1) < 1:
        ap.error("--cycles must be at least 1")
    try:
        report = _collect(args) if args.command == "collect" else _train(args)
    except ContactCampaignError as exc:
        print(f"contact_campaign: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
