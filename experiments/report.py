"""Seed 002's Tables 3, 4 and 6 measured on the simulated cells, written to ``docs/results.md``.

``python -m experiments.report`` (``make report``) collects the datasets it needs with
:class:`experiments.campaign.Campaign` (resumable: a second run reuses what is on disk), trains every algorithm of
Table 3 with one and with two F/T sensors on a stratified 70/30 split, evaluates the one- and
two-sensor DNNs on validation sets recorded with other campaign seeds (Table 4), runs full
assembly cycles with the DNNs as the guards of the orientation decision and of S8 (Table 6,
:func:`controller.runner.run_cell` with the DNNs bound in memory), and renders the tables next to the paper's figures. Nothing here adjusts a figure: what the sim
measures is what is written.

Every table is measured per cell and per simulator **profile** (``--profiles``, default
``nominal,realistic``: ``hardware.sim.profiles``, docs/sim.md): the datasets are collected, the
models trained and the cycles run under that profile. Table 4's validation sets come from
``--validation-profile`` (default: the cell's ``drifted`` profile where it has one, "the same
cell weeks later", as the paper's validation sets were recorded later; else the section's own
profile), with campaign seeds 1..5.

Datasets and the models trained for the report live under ``--data`` (default
``data/report``, gitignored), one directory per cell and profile:

```
data/report/<cell>/<profile>/orientation             seed 0, the Table 3 training set (first N samples used)
data/report/<cell>/<profile>/centering               seed 0, for the S8 centering DNNs of Table 6
data/report/<cell>/<profile>/validation-<vp>-seedK   seeds 1..5 under validation profile <vp>, Table 4
data/report/<cell>/<profile>/models/...              the models the tables come from
data/report/<cell>/<profile>/runs/...                the Table 6 run logs
```

``--results-json`` writes the figures keyed ``seed002.<cell>.<profile>.table3.dnn_two.accuracy``
(and the like, fractions in 0..1), each table with the command, commit and date that measured
it (:func:`public_results`; ``docs/results.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import classifiers
from classifiers.dataset import Dataset, load_dataset
from classifiers.spec import split_feature
from classifiers.training import evaluate_dataset, train
from controller.runner import (
    RunError,
    RunInterrupted,
    load,
    run_cell,
    stop_on_signals,
    with_profile,
)
from experiments.campaign import Campaign, CampaignError
from petri.durable import atomic_write_text

ALGORITHMS = ("threshold", "random_forest", "decision_tree", "knn", "mlp", "dnn")
ALGORITHM_NAMES = {
    "threshold": "Threshold",
    "random_forest": "Random Forest",
    "decision_tree": "Decision Tree",
    "knn": "K Nearest Neighbors",
    "mlp": "Multi Layer Perceptron",
    "dnn": "Deep Neural Networks",
}
# Seed 002, Table 3: (acc one, F1 one, acc two, F1 two) in %; None = "NA" in the paper.
PAPER_TABLE3: dict[str, tuple[float | None, ...]] = {
    "threshold": (22.0, None, 31.0, None),
    "random_forest": (80.0, 80.0, 94.9, 94.8),
    "decision_tree": (78.0, 78.0, 92.0, 92.0),
    "knn": (71.9, 72.4, 78.7, 78.4),
    "mlp": (79.6, 79.3, 93.5, 93.1),
    "dnn": (91.0, 91.0, 98.0, 98.0),
}
# Seed 002, Table 4: (samples, EMR one sensor %, EMR two sensors %), in the paper's order.
PAPER_TABLE4 = ((159, 63.0, 93.0), (130, 53.0, 81.0), (240, 36.0, 84.0), (120, 30.0, 85.0), (35, 51.0, 88.0))
# Seed 002, Table 6: configuration -> (examples, average steps, success ratio %).
PAPER_TABLE6 = {"one": (40, 17.65, 68.0), "two": (40, 14.975, 98.0)}
VALIDATION_SIZES = tuple(n for n, _, _ in PAPER_TABLE4)
DEFAULT_CELLS = ("pih_single_arm", "pih_dual_arm")
DEFAULT_PROFILES = ("nominal", "realistic")
#: Table 4's validation profile when the cell has it (and none is given)
DRIFTED = "drifted"
CONFIGS = ("one", "two")
TABLE_KEYS = ("table3", "table4", "table6", "notes")


@dataclasses.dataclass(frozen=True)
class Scale:
    """How much the report measures (the paper's scale by default)."""

    train_samples: int = 2000
    centering_samples: int = 400
    validation: tuple[int, ...] = VALIDATION_SIZES
    cycles: int = 40
    epochs: int = 180


class ReportError(Exception):
    """A step of the report failed (a collection, a run); the message says which."""


# -- data --------------------------------------------------------------------------------------


def first_samples(ds: Dataset, n: int) -> Dataset:
    """The first ``n`` samples of a campaign dataset in collection order (cycle index).

    A resumed campaign may hold more samples than asked for; the report uses exactly the first
    ``n`` so that its scale is the one it states.
    """
    key = ds.extra.get("cycle", ds.sample_id)
    order = np.argsort(key, kind="stable")[:n]
    return dataclasses.replace(
        ds, X=ds.X[order], y=ds.y[order], sample_id=ds.sample_id[order],
        extra={k: v[order] for k, v in ds.extra.items()},
    )


def sensors_of(ds: Dataset) -> list[str]:
    """The dataset's sensors in column order; the first is the peg arm's wrist (one sensor)."""
    out: list[str] = []
    for f in ds.features:
        s = split_feature(f)[0]
        if s not in out:
            out.append(s)
    return out


def config_sensors(ds: Dataset, config: str) -> list[str]:
    """``one``: the wrist sensor of the arm holding the peg; ``two``: both sensors."""
    sensors = sensors_of(ds)
    return sensors[:1] if config == "one" else sensors


def free_port() -> int:
    """A free loopback TCP port (bind port 0)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def collect(cell: Path | Any, task: str, samples: int, seed: int, out: Path, log: Callable[[str], None], *,
            record: bool = False, workers: int = 1) -> Dataset:
    """Campaign seed002 (resumable) until ``out`` has ``samples`` planned samples; loads it.
    ``cell``: a cell file or a loaded cell (``controller.runner.load``, e.g. with a profile); ``workers``: simulator +
    controller pairs in parallel. Its run logs go beside ``out`` (``runs/``)."""
    have = 0
    if (out / "manifest.json").exists():
        have = len(load_dataset(out))
    name = Path(cell if isinstance(cell, str | Path) else cell.path).stem
    if have < samples:
        log(f"collect {name} {task} seed {seed}: {have} -> {samples} samples into {out}")
        try:
            campaign = Campaign.open(cell, task=task, samples=samples, seed=seed, out=out)
            campaign.collect(endpoint=None if workers > 1 else f"tcp/127.0.0.1:{free_port()}",
                             runs_root=out.parent / "runs", record=record, workers=workers)
        except (CampaignError, RunError, classifiers.DatasetError) as exc:
            raise ReportError(f"collect {name} {task} seed {seed} into {out}: {exc}") from None
    ds = load_dataset(out)
    return first_samples(ds, samples)


# -- tables ------------------------------------------------------------------------------------


def table3(ds: Dataset, models_dir: Path, *, epochs: int = 180, seed: int = 0,
           algorithms: Sequence[str] = ALGORITHMS) -> list[dict[str, Any]]:
    """Accuracy and F1 (macro) on the 30 % held-out split, one sensor vs two, per algorithm."""
    rows = []
    for alg in algorithms:
        row: dict[str, Any] = {"algorithm": alg}
        for config in CONFIGS:
            params = {"epochs": epochs} if alg == "dnn" else {}
            rep = train(alg, ds, models_dir / f"{alg}_{config}", params=params, test_fraction=0.3,
                        seed=seed, sensors=config_sensors(ds, config))
            row[config] = {"accuracy": rep["test"]["accuracy"], "f1": rep["test"]["f1_macro"],
                           "n_train": rep["split"]["n_train"], "n_test": rep["split"]["n_test"]}
        rows.append(row)
    return rows


def table4(models: dict[str, Any], validation: Sequence[Dataset]) -> list[dict[str, Any]]:
    """Exact match ratio of the one- and two-sensor DNN on each validation set."""
    rows = []
    for ds in validation:
        row: dict[str, Any] = {"samples": len(ds), "seeds": list(ds.manifest.get("seeds", []))}
        for config in CONFIGS:
            row[config] = evaluate_dataset(models[config], ds)["evaluation"]["exact_match_ratio"]
        rows.append(row)
    return rows


def train_centering(ds: Dataset, out: Path, config: str, *, epochs: int = 180) -> dict[str, Any]:
    """The S8 centering DNN on the Mx/My moments of the configuration's sensors.

    Moments only: the campaign records centering contacts at the approach's 10 N, S8 settles
    at the insertion's ~23 N; with the forces as inputs the network extrapolates to ``insert``.
    """
    features = [f for f in ds.features
                if split_feature(f)[1] in ("mx", "my") and split_feature(f)[0] in config_sensors(ds, config)]
    return train("centering_dnn", ds, out, params={"features": features, "epochs": epochs}, test_fraction=0.3)


def guard_models(orientation_model: Path, centering_model: Path) -> tuple[dict[str, Path], dict[str, str]]:
    """The in-memory override that makes the orientation decision (``t1_classified``) and S8
    (``r_classified``) use the given DNNs: ``(models, bindings)`` for :func:`run_cycles`."""
    models = {"report_orientation": orientation_model, "report_centering": centering_model}
    return models, {"t1_classified": "report_orientation", "r_classified": "report_centering"}


def run_cycles(cell: Path | Any, cycles: int, runs: Path, *, models: Mapping[str, Path] | None = None,
               bindings: Mapping[str, str] | None = None, record: bool = True) -> dict[str, Any]:
    """``cycles`` assembly cycles of ``cell`` with ``models`` bound as ``bindings`` say (the cell
    file untouched); the run's summary (``cell run``'s JSON)."""
    try:
        summary = run_cell(cell, cycles=cycles, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=runs,
                           record=record, models=models, bindings=bindings)
    except RunError as exc:
        raise ReportError(f"run {cell if isinstance(cell, str | Path) else cell.path}: {exc}") from None
    return summary.to_dict()


def failure_causes(run_dir: Path) -> dict[str, int]:
    """Failed cycles of a run log by the transition that ended them (``t9_gave_up``: S8 gave up).

    Read from ``events.jsonl``: the last firing of the main net before each failed ``cycle.end``.
    """
    causes: dict[str, int] = {}
    last: dict[int, str] = {}
    with (run_dir / "events.jsonl").open() as f:
        for line in f:
            e = json.loads(line)
            if e.get("type") == "firing" and "/" not in str(e.get("path", "/")):  # main net only
                last[int(e.get("cycle", -1))] = str(e.get("name"))
            elif e.get("type") == "cycle.end" and not e.get("success"):
                name = last.get(int(e.get("cycle", -1)), e.get("reason") or "?")
                causes[name] = causes.get(name, 0) + 1
    return causes


def _draw_values(truth: dict[str, Any]) -> dict[str, float]:
    """A cycle's drawn parameters (``truth.injection.profile``) and its injected offset, one
    number each: a 1-vector's value, a longer one's magnitude (``|name|``)."""
    inj = truth.get("injection") or {}
    out: dict[str, float] = {}
    for name, v in {**(inj.get("profile") or {}), "hole_offset_m": inj.get("hole_offset_m")}.items():
        arr = np.asarray(v if v is not None else [], dtype=float).ravel()
        if arr.size == 1:
            out[name] = float(arr[0])
        elif arr.size > 1:
            out[f"|{name}|"] = float(np.linalg.norm(arr))
    return out


def failure_draws(run_dir: Path, top: int = 3) -> list[dict[str, Any]]:
    """The drawn parameters that set a run's failed cycles apart from its successful ones,
    most first: ``{"parameter", "failed_mean", "succeeded_mean", "effect"}`` (``effect``: the
    difference of the means over the pooled standard deviation). Empty without both kinds of
    cycle."""
    failed: list[dict[str, float]] = []
    succeeded: list[dict[str, float]] = []
    with (run_dir / "events.jsonl").open() as f:
        for line in f:
            e = json.loads(line)
            if e.get("type") == "cycle.end" and isinstance(e.get("truth"), dict):
                (succeeded if e.get("success") else failed).append(_draw_values(e["truth"]))
    if not failed or not succeeded:
        return []
    rows = []
    for name in sorted(set().union(*failed, *succeeded)):
        a = np.array([d[name] for d in failed if name in d])
        b = np.array([d[name] for d in succeeded if name in d])
        if not a.size or not b.size:
            continue
        pooled = float(np.sqrt((a.var() * a.size + b.var() * b.size) / (a.size + b.size)))
        if pooled <= 1e-15:
            continue  # not drawn (the same in every cycle)
        rows.append({"parameter": name, "failed_mean": float(a.mean()), "succeeded_mean": float(b.mean()),
                     "effect": float((a.mean() - b.mean()) / pooled)})
    rows.sort(key=lambda r: -abs(r["effect"]))
    return rows[:top]


def sections(results: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    """``(cell, profile, tables)`` of every measured section. Results from before profiles
    (the tables right under the cell) read as the cell's ``nominal`` section."""
    out = []
    for cell, r in results.get("cells", {}).items():
        if not r or any(k in r for k in TABLE_KEYS):
            out.append((cell, "nominal", r))
        else:
            out.extend((cell, profile, sec) for profile, sec in r.items())
    return out


def _add_failure_causes(results: dict[str, Any]) -> None:
    for _cell, _profile, r in sections(results):
        for row in r.get("table6", {}).values():
            run_dir = row.get("run_dir")
            if "failures_by" not in row and run_dir and (Path(run_dir) / "events.jsonl").is_file():
                row["failures_by"] = failure_causes(Path(run_dir))
            if "failure_draws" not in row and run_dir and (Path(run_dir) / "events.jsonl").is_file():
                row["failure_draws"] = failure_draws(Path(run_dir))


# -- rendering ---------------------------------------------------------------------------------


def _pct(v: float | None) -> str:
    return "NA" if v is None else f"{100 * v:.1f}%"


def _paper(v: float | None) -> str:
    return "NA" if v is None else f"{v:g}%"


def render_table3(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown: ours beside the paper's, one sensor vs two."""
    out = ["| algorithm | acc one (sim) | F1 one (sim) | acc two (sim) | F1 two (sim) "
           "| acc one (paper) | F1 one (paper) | acc two (paper) | F1 two (paper) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        p = PAPER_TABLE3.get(r["algorithm"], (None,) * 4)
        out.append(f"| {ALGORITHM_NAMES.get(r['algorithm'], r['algorithm'])} | {_pct(r['one']['accuracy'])} "
                   f"| {_pct(r['one']['f1'])} | {_pct(r['two']['accuracy'])} | {_pct(r['two']['f1'])} "
                   f"| {' | '.join(_paper(v) for v in p)} |")
    return "\n".join(out)


def render_table4(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown: exact match ratio per validation set, ours beside the paper's row of that rank."""
    out = ["| validation set (seed) | samples (sim) | EMR one (sim) | EMR two (sim) "
           "| samples (paper) | EMR one (paper) | EMR two (paper) |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for i, r in enumerate(rows):
        p = PAPER_TABLE4[i] if i < len(PAPER_TABLE4) else ("", None, None)
        seeds = ",".join(str(s) for s in r.get("seeds", [])[:1])  # the campaign seed
        out.append(f"| {i + 1} ({seeds}) | {r['samples']} | {_pct(r['one'])} | {_pct(r['two'])} "
                   f"| {p[0]} | {_paper(p[1])} | {_paper(p[2])} |")
    return "\n".join(out)


def render_table6(rows: dict[str, dict[str, Any]]) -> str:
    """Markdown: full assembly cycles, one sensor vs two, beside the paper's."""
    out = ["| sensors | cycles (sim) | average steps (sim) | success ratio (sim) "
           "| examples (paper) | average steps (paper) | success ratio (paper) |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for config in CONFIGS:
        if config not in rows:
            continue
        r = rows[config]
        p = PAPER_TABLE6[config]
        out.append(f"| {'one (wrist)' if config == 'one' else 'two'} | {r['cycles']} | {r['mean_steps']:.3f} "
                   f"| {_pct(r['success_ratio'])} | {p[0]} | {p[1]} | {p[2]:g}% |")
    return "\n".join(out)


def render(results: dict[str, Any]) -> str:
    """The whole ``docs/results.md`` from the measured ``results``."""
    s = results["scale"]
    parts = [
        "# Results on the simulated cells: seed 002's Tables 3, 4 and 6, and the parts after them",
        "",
        "Generated by `make report` (`python -m experiments.report`); do not edit by hand, re-run it.",
        f"Generated {results['generated']} at commit `{results.get('commit', '?')}`, wall time "
        f"{results.get('wall_s', 0):.0f} s.",
        "",
        f"Command: `{results['command']}`",
        "",
        *([f"Rendered from that run's results by `{results['rendered']}` (no figure changed).", ""]
          if results.get("rendered") else []),
        *_provenance_lines(results),
        f"Scale: {s['train_samples']} orientation training samples per cell (campaign seed 0; 70/30 "
        f"stratified split, split seed 0), {s['centering_samples']} centering samples (seed 0), "
        f"validation sets of {', '.join(map(str, s['validation']))} samples (campaign seeds "
        f"1..{len(s['validation'])}), {s['cycles']} assembly cycles per Table 6 row, DNN epochs "
        f"{s['epochs']}. The paper's scale is 2056 samples, the validation sizes 159/130/240/120/35 "
        "and 40 cycles.",
        "",
        "One sensor = the wrist F/T of the arm holding the peg (6 features: `wrist` in the single-arm "
        "cell, `peg_wrist` in the dual-arm cell); two sensors = both (12 features: plus `fixture`, "
        "resp. `hole_wrist`). Figures are what the sim measured; the paper's are beside them, "
        "never adjusted.",
    ]
    for cell, profile, r in sections(results):
        parts += ["", f"## {cell}, profile `{profile}`", "", _profile_line(profile), ""]
        if "table3" in r:
            n = r["table3"][0]["two"] if r["table3"] else {}
            parts += [f"### Table 3: held-out accuracy and F1 (macro), {n.get('n_train', '?')} train / "
                      f"{n.get('n_test', '?')} test samples", "", render_table3(r["table3"])]
        if "table4" in r:
            vp = r.get("validation_profile", profile)
            parts += ["", f"### Table 4: exact match ratio of the DNNs on validation sets (other seeds, profile `{vp}`)",
                      "", render_table4(r["table4"])]
        if "table6" in r:
            parts += ["", "### Table 6: full assembly cycles with the DNNs as guards (orientation and S8)", "",
                      "Success is the simulator's ground truth (full insertion); steps are the net's firings "
                      "per cycle as `cell run` reports them (`mean_steps`).", "",
                      render_table6(r["table6"])]
        if r.get("notes"):
            parts += ["", *r["notes"]]
    for part in EXTRA_PARTS:
        if part in results:
            prov = (results.get("parts_provenance") or {}).get(part) or {}
            parts += ["", render_extra(part, results[part]).rstrip("\n"), "",
                      f"Measured {prov.get('generated')} at commit `{prov.get('commit')}`, "
                      f"{prov.get('wall_s') or 0:.0f} s: `{prov.get('command')}`."]
    parts += ["", "## Where the sim and the paper differ, and why", "", *discussion(results)]
    return "\n".join(parts) + "\n"


def _profile_line(profile: str) -> str:
    if profile == "nominal":
        return ("Profile `nominal`: nothing drawn per episode (one contact model, the injected offset, "
                "seed jitter and Gaussian sensor noise).")
    return (f"Profile `{profile}`: the parameters `hardware.sim.profiles.{profile}` of the cell file names "
            "are drawn per episode from its seed (ranges and their sources in docs/sim.md).")


def _provenance_lines(results: dict[str, Any]) -> list[str]:
    """Which run measured which table, when the report was measured in parts (``--tables``)."""
    prov = results.get("provenance") or {}
    runs: dict[str, list[str]] = {}
    for what, p in sorted(prov.items()):
        runs.setdefault(json.dumps(p, sort_keys=True, default=str), []).append(what)
    top = _provenance_of(results)
    # one run measured every table: said only when it is not the run named above (a later run
    # measured another part of the report)
    if len(runs) < 2 and all(json.loads(k).get("command") == top.get("command") for k in runs):
        return []
    lines = ["Measured in parts:"]
    for key, whats in runs.items():
        p = json.loads(key)
        sc = p.get("scale") or {}
        by_cell: dict[str, list[str]] = {}
        for w in whats:
            cell, _, t = w.rpartition(" ")  # "<cell> <profile> <table>" ("<cell> <table>" before profiles)
            by_cell.setdefault(cell, []).append(t)
        which = "; ".join(f"{c} Table {', '.join(ts)}" for c, ts in by_cell.items())
        lines.append(f"- {which}: {p.get('generated')} at commit `{p.get('commit')}`, "
                     f"{p.get('wall_s') or 0:.0f} s, `{p.get('command')}` (scale: {sc.get('train_samples')} "
                     f"training, {sc.get('centering_samples')} centering samples, {sc.get('cycles')} cycles).")
    return [*lines, ""]


def discussion(results: dict[str, Any]) -> list[str]:
    """Where the sim and the paper differ, from the measured figures (and why, from the sim)."""
    out: list[str] = []
    for name, profile, r in sections(results):
        cell = f"{name} ({profile})"
        t3 = {row["algorithm"]: row for row in r.get("table3", [])}
        if "dnn" in t3:
            d = t3["dnn"]
            gap = 100 * (d["two"]["accuracy"] - d["one"]["accuracy"])
            goal = "meets" if d["two"]["accuracy"] >= 0.98 else "misses"
            out.append(f"- **{cell}, DNN (Table 3).** Two sensors {_pct(d['two']['accuracy'])}, one sensor "
                       f"{_pct(d['one']['accuracy'])}: a one-sensor gap of {gap:.1f} points (paper: 98% vs 91%, "
                       f"7 points); the two-sensor DNN {goal} the paper's 98%.")
        if "threshold" in t3:
            t = t3["threshold"]
            head = (f"- **{cell}, threshold (Table 3).** {_pct(t['one']['accuracy'])} / "
                    f"{_pct(t['two']['accuracy'])} (one / two sensors) against the paper's 22% / 31%. ")
            if t["two"]["accuracy"] >= 0.5:
                why = ("one contact model, no grasp slip, Gaussian sensor noise only" if profile == "nominal" else
                       "even with friction, grasp, slip and sensor errors drawn per episode")
                out.append(head + "The sim's contact at a 4 mm offset gives each of the 8 directions its own "
                           f"Mx/My sign pattern with little spread ({why}); the paper's boxes of classes 0, 6 "
                           "and 7 nearly coincide (Table 2).")
            else:
                out.append(head + "As in the paper, fixed Mx/My boxes no longer separate the directions: the "
                           "friction, grasp pose, slip and sensor errors drawn per episode spread each class "
                           "over its neighbours'.")
        if r.get("table4"):
            one = [row["one"] for row in r["table4"]]
            two = [row["two"] for row in r["table4"]]
            out.append(f"- **{cell}, validation (Table 4).** Exact match ratio {_pct(min(one))}-{_pct(max(one))} "
                       f"with one sensor, {_pct(min(two))}-{_pct(max(two))} with two (paper: 30-63% and 81-93%). "
                       "The paper's validation sets were recorded later on the real robot and drift from its "
                       "training data; "
                       + (f"ours are drawn from the `{r['validation_profile']}` profile (shifted friction, a worn "
                          "hole, F/T bias and gain moved one way: the same cell weeks later) with other "
                          "campaign seeds." if r.get("validation_profile", profile) != profile else
                          "ours come from the same profile with other campaign seeds, so they differ from "
                          "the training set only by what the profile draws per episode."))
        if r.get("table6"):
            t6 = r["table6"]
            parts = [f"{c} sensor(s) {_pct(t6[c]['success_ratio'])} in {t6[c]['mean_steps']:.2f} steps"
                     for c in CONFIGS if c in t6]
            causes = [f"{c}: " + ", ".join(f"{n} x {k}" for k, n in sorted(t6[c]["failures_by"].items()))
                      for c in CONFIGS if t6.get(c, {}).get("failures_by")]
            out.append(f"- **{cell}, assembly cycles (Table 6).** {'; '.join(parts)} (paper: 68% in 17.65, "
                       "98% in 14.975). Our steps are the net's firings (approach, settle, orient, search, "
                       "align, insert, and S8's settle/step/insert per centering attempt), not the paper's "
                       "count of sequence steps, so they compare in trend only."
                       + (f" Failed cycles by the transition that ended them ({'; '.join(causes)}; "
                          "`t9_gave_up` = S8 gave up after six centering attempts, `t6_give_up` = the "
                          "lateral search found no hole after both retries, `t9_centered` = the net "
                          "judged the peg in, the sim's ground truth did not: on the dual arm the "
                          "insertion's travel is partly spent pushing the yielding hole arm back)." if causes else "")
                       + "".join(f" The failed {c}-sensor cycles differed most from the successful ones in "
                                 + "; ".join(f"`{d['parameter']}` ({d['failed_mean']:.4g} failed vs "
                                             f"{d['succeeded_mean']:.4g} succeeded, {d['effect']:+.1f} sd)"
                                             for d in t6[c]["failure_draws"]) + "."
                                 for c in CONFIGS if t6.get(c, {}).get("failure_draws"))
                       + ("" if "two" not in t6 else
                          " The issue's goal with two sensors (success >= 98% in fewer than 14.975 steps) is "
                          + ("met." if t6["two"]["success_ratio"] >= 0.98 and t6["two"]["mean_steps"] < 14.975
                             else "missed.")))
    out.append("- **Centering DNN inputs.** The centering campaign records contacts at the approach's "
               "10 N; S8 settles at the insertion's ~23 N. A centering DNN on all 12 channels answers "
               "`insert` for nearly every S8 contact (Fz outside its training range), so the centering "
               "DNNs read the Mx/My moments only, the channels the threshold rule uses. A centering "
               "campaign that records the jammed-insertion state itself would remove the mismatch.")
    out.append("- **Few steps, and S8 rarely.** The shipped cells' lateral search goes on 2.5 mm after the "
               "rim drops away (`after_drop_m`), so the peg slides over the chamfer into the hole; most "
               "cycles then need no centering (S8) at all, which is why our average steps are far below "
               "the paper's.")
    return out


# -- the whole report --------------------------------------------------------------------------


ALL_TABLES = (3, 4, 6)
#: the report's parts beyond seed 002's tables (``--tables``): each measured by its own module
#: and kept under ``results[part]`` with its own provenance
EXTRA_PARTS = ("seed000", "learning", "seed004", "seed003")


@dataclasses.dataclass(frozen=True)
class ExtraScale:
    """How much the extra parts measure: seed 001's trials, the autonomy curve's episodes."""

    learning_trials: int = 50
    autonomy_episodes: int = 200
    #: seed 004: cycles per clearance of the contact-state campaign, and random splits
    contact_cycles: int = 20
    seed004_splits: int = 100
    #: seed 000: attempts per failure case and successes of the context campaign, random splits
    seed000_attempts: int = 3
    seed000_successes: int = 60
    seed000_splits: int = 10
    #: seed 000's ring task: attempts with the sim's bad part (beside the offsets and successes above)
    seed000_bad_parts: int = 30  # the shipped ring models' campaign (models/ring_insertion/README.md)
    #: seed 003: demonstrators and sequences of each in the task-primitive campaign, and runs per model
    primitive_demonstrators: int = 10
    primitive_sequences: int = 3
    seed003_runs: int = 10


#: ExtraScale's fields as command-line options (``--learning-trials``, ...), with their help
EXTRA_OPTIONS = (
    ("learning_trials", "learning: seed 001's trials per profile (the paper's 50)"),
    ("autonomy_episodes", "learning: episodes of the autonomy curve"),
    ("contact_cycles", "seed004: contact-state campaign cycles per clearance"),
    ("seed004_splits", "seed004: random splits (the paper's 100)"),
    ("seed000_attempts", "seed000: attempts per failure case (the paper's 3)"),
    ("seed000_successes", "seed000: attempts with no error (the paper's 60)"),
    ("seed000_splits", "seed000: random 80/20 splits"),
    ("seed000_bad_parts", "seed000: the ring task's attempts with a bad part"),
    ("primitive_demonstrators", "seed003: demonstrators of the task-primitive campaign (the last 3 unseen)"),
    ("primitive_sequences", "seed003: sequences per demonstrator"),
    ("seed003_runs", "seed003: runs per model of Table IV (the paper's 10)"),
)


def measure_extra(part: str, data: Path, scale: ExtraScale, log: Callable[[str], None],
                  cells_dir: Path = Path("cells")) -> dict[str, Any]:
    """The figures of one extra part (:data:`EXTRA_PARTS`)."""
    if part == "learning":
        from experiments import learning, seed000

        cell = cells_dir / "pih_single_arm.yaml"
        work = data / "learning"

        def show(r: Any) -> None:
            e = learning.episode(r)
            how = " (demonstrated)" if e["demonstrated"] else " (from the store)" if e["found"] else ""
            log(f"learning: cycle {e['cycle']}: {'success' if e['success'] else 'failed'}{how}")

        try:
            out = {"seed001": learning.seed001(cell, work / "seed001", trials=scale.learning_trials, progress=show)}
            out["seed001_realistic"] = learning.seed001(cell, work / "seed001-realistic", trials=scale.learning_trials,
                                                        profile="realistic", progress=show)
            # section 4.3 names each failure with seed 000's forest, trained without the 5 mm cases
            # as the paper's was, when the seed000 part's campaign is there
            campaign, context_model = data / "seed000" / "pih", None
            if (campaign / "manifest.json").is_file():
                context_model = seed000.train_model(campaign, work / "pct_without_5mm", exclude_mm=5)
            out["seed000"] = learning.seed000(cell, work / "seed000", context_model=context_model, progress=show)
            out["autonomy"] = learning.autonomy(cell, work / "autonomy", episodes=scale.autonomy_episodes, progress=show)
        except (learning.LearningExperimentError, seed000.Seed000Error) as exc:
            raise ReportError(f"learning: {exc}") from None
        return out
    if part == "seed004":
        return _seed004(data / "seed004", scale, log, cells_dir / "pih_single_arm.yaml")
    if part == "seed000":
        return _seed000(data / "seed000", scale, log, cells_dir / "pih_single_arm.yaml", cells_dir / RING_CELL)
    if part == "seed003":
        return _seed003(data / "seed003", scale, log, cells_dir / "pih_single_arm.yaml")
    raise ReportError(f"no report part {part!r} (parts: {', '.join(map(str, (*ALL_TABLES, *EXTRA_PARTS)))})")


def _seed004(root: Path, scale: ExtraScale, log: Callable[[str], None], cell: Path) -> dict[str, Any]:
    """Seed 004's figures: the contact-state campaigns (tight clearance seeds from 0, loose from
    1000; resumable: what is on disk counts) then :func:`experiments.seed004.run`."""
    from experiments import contact_campaign, seed004

    for clearance, first_seed in (("tight", 0), ("loose", 1000)):
        out = root / clearance
        have = len(contact_campaign.load_series(out)[0]) if (out / "manifest.json").is_file() else 0
        if have < scale.contact_cycles:
            need = scale.contact_cycles - have
            log(f"seed004: {need} {clearance}-clearance cycles into {out}")
            # one run of seed first_seed + have: the cycles' seeds follow on from those stored
            code = contact_campaign.main(["collect", "--cell", str(cell), "--cycles", str(need), "--seed",
                                          str(first_seed + have), "--clearance", clearance, "--out", str(out),
                                          "--runs", str(root / "runs"), "--endpoint", f"tcp/127.0.0.1:{free_port()}"])
            if code != 0:
                raise ReportError(f"seed004: the {clearance}-clearance campaign failed (exit {code})")
    try:
        figures, section = seed004.run(root / "tight", root / "loose", splits=scale.seed004_splits,
                                       log=lambda m: log(f"seed004: {m}"))
    except seed004.Seed004Error as exc:
        raise ReportError(f"seed004: {exc}") from None
    return {"figures": figures, "section": section}


#: seed 000's second task, the copper ring (its cell, under cells/)
RING_CELL = "ring_insertion.yaml"
#: the ring campaign's largest offset (mm): the PiH campaign's scale (the paper's ring had 1-3 mm)
RING_MAX_MM = 10


def _seed000(root: Path, scale: ExtraScale, log: Callable[[str], None], cell: Path, ring_cell: Path) -> dict[str, Any]:
    """Seed 000's figures under ``nominal`` (with the mask network's rows) and ``realistic``: the
    PiH task's, then the ring's (:func:`_seed000_ring`); each a resumable context campaign, then
    :func:`experiments.seed000.run`."""
    from experiments import seed000

    out = {profile: _seed000_task(root / ("pih" if profile == "nominal" else f"pih-{profile}"), scale, log, cell,
                                  name=profile, profile=profile)
           for profile in ("nominal", "realistic")}
    ring = _seed000_ring(root / "ring", scale, log, ring_cell)
    ring_realistic = _seed000_ring(root / "ring-realistic", scale, log, ring_cell, profile="realistic")
    text = seed000.sections(out) + "\n\n" + seed000.ring_section(ring)
    if "skipped" not in ring_realistic:
        text += "\n\n" + seed000.ring_section(ring_realistic)
    return {"figures": out, "ring": ring, "ring_realistic": ring_realistic, "section": text}


def _seed000_task(where: Path, scale: ExtraScale, log: Callable[[str], None], cell: Path, *, name: str,
                  profile: str | None, task: str = "pih", bad_parts: int = 0, max_mm: int = 10,
                  net_factory: Callable[[], Any] | None = None) -> dict[str, Any]:
    """One task's figures under one profile: its context campaign (resumable), then
    :func:`experiments.seed000.run`; the mask network's rows under ``nominal`` only
    (``net_factory``, default :func:`experiments.seed000.mask_net`). ``name`` tags the log."""
    from experiments import context_campaign, seed000

    nominal = profile in (None, "nominal")
    try:
        counts = context_campaign.collect(
            cell, where, attempts=scale.seed000_attempts, successes=scale.seed000_successes, max_mm=max_mm,
            bad_parts=bad_parts, profile=None if nominal else profile,
            on_attempt=lambda a, ok: log(f"seed000 ({name}): {a.index} {a.label} {'stored' if ok else 'missed'}"))
        log(f"seed000 ({name}): campaign {counts}")
        figures, _ = seed000.run(where, splits=scale.seed000_splits, task=task,
                                 net_factory=(net_factory or seed000.mask_net) if nominal else None,
                                 log=lambda m: log(f"seed000 ({name}): {m}"))
    except (context_campaign.ContextCampaignError, seed000.Seed000Error) as exc:
        raise ReportError(f"seed000 ({name}): {exc}") from None
    figures["profile"] = "nominal" if nominal else profile
    return figures


def _seed000_ring(where: Path, scale: ExtraScale, log: Callable[[str], None], cell: Path, *,
                  max_mm: int = RING_MAX_MM, net_factory: Callable[[], Any] | None = None,
                  profile: str | None = None) -> dict[str, Any]:
    """The ring task's figures (:func:`_seed000_task` with ``seed000_bad_parts`` bad parts; the
    ring cell's camera names the same parts as the PiH cell's, arm, peg and plate, so the same
    mask network serves); ``{"skipped": why}`` without its cell."""
    name = "ring" if profile in (None, "nominal") else f"ring, {profile}"
    if not cell.is_file():
        why = f"{cell}: no such cell (the ring task's cell is not in this checkout)"
        log(f"seed000 ({name}): skipped: {why}")
        return {"skipped": why}
    return _seed000_task(where, scale, log, cell, name=name, profile=profile, task="ring",
                         bad_parts=scale.seed000_bad_parts, max_mm=max_mm, net_factory=net_factory)


#: seed 003: planned seconds per demonstration sequence (experiments.primitive_campaign)
SEED003_DURATION_S = 30.0


def _seed003(root: Path, scale: ExtraScale, log: Callable[[str], None], cell: Path) -> dict[str, Any]:
    """Seed 003's Table IV: the task-primitive campaign (campaign seed 0, resumable: the stored
    sequences count; a free loopback port per sequence) then :func:`experiments.seed003.run`."""
    from experiments import primitive_campaign, seed003

    try:
        primitive_campaign.collect(cell, root / "primitives", demonstrators=scale.primitive_demonstrators,
                                   sequences=scale.primitive_sequences, seed=0, duration_s=SEED003_DURATION_S,
                                   runs_root=root / "runs", endpoint=lambda: f"tcp/127.0.0.1:{free_port()}",
                                   log=lambda m: log(f"seed003: {m}"))
        figures, section = seed003.run(root / "primitives", runs=scale.seed003_runs,
                                       log=lambda m: log(f"seed003: {m}"))
    except (primitive_campaign.PrimitiveCampaignError, seed003.Seed003Error) as exc:
        raise ReportError(f"seed003: {exc}") from None
    return {"figures": figures, "section": section}


def render_extra(part: str, figures: dict[str, Any]) -> str:
    """The markdown section of an extra part."""
    if part == "learning":
        from experiments import learning

        return learning.section(figures)
    if part in ("seed004", "seed000", "seed003"):
        return str(figures.get("section", ""))
    return ""


def public_extra(part: str, figures: dict[str, Any]) -> dict[str, Any]:
    """An extra part's keys of ``docs/results.json``."""
    if part == "learning":
        from experiments import learning

        return learning.public_results(figures)
    if part == "seed004":
        from experiments import seed004

        return seed004.public_results(figures["figures"])
    if part == "seed000":
        from experiments import seed000

        # a run from before the ring task has no "ring": it says nothing of it
        others = {"realistic": figures["ring_realistic"]} if "ring_realistic" in figures else None
        return seed000.public_results_profiles(figures["figures"], figures.get("ring"), others)
    if part == "seed003":
        from experiments import seed003

        return seed003.public_results(figures["figures"])
    return {}


def build(cells: Sequence[str], scale: Scale, data: Path, *, cells_dir: Path = Path("cells"),
          log: Callable[[str], None] = print, tables: Sequence[int] = ALL_TABLES,
          record: bool = True, profiles: Sequence[str] = ("nominal",), validation_profile: str | None = None,
          workers: int = 1) -> dict[str, Any]:
    """Collect, train, evaluate and run everything in ``tables``, for every cell and profile;
    the results to :func:`render` (``results["cells"][cell][profile]``).

    Table 4 without Table 3 and Table 6 use the orientation DNNs an earlier Table 3 trained
    (``data/<cell>/<profile>/models``). ``validation_profile``: Table 4's (module doc).
    ``record``: the Table 6 runs record their streams (``run.mcap``) as ``cell run`` does.
    ``workers``: simulator + controller pairs per collection."""
    wanted = set(tables)
    results: dict[str, Any] = {"scale": dataclasses.asdict(scale), "cells": {}}
    for cell in cells:
        cell_file = cells_dir / f"{cell}.yaml"
        if not cell_file.is_file():
            raise ReportError(f"{cell_file}: no such cell file")
        try:
            base = load(cell_file)
            sim = base.spec.hardware.sim
            vp = validation_profile or (DRIFTED if sim is not None and DRIFTED in sim.profiles else None)
            profiled = {p: with_profile(base, p) for p in {*profiles, *([vp] if vp else [])}}
        except RunError as exc:
            raise ReportError(str(exc)) from None
        for profile in profiles:
            results["cells"].setdefault(cell, {})[profile] = _section(
                cell, profile, profiled[profile], profiled[vp or profile], vp or profile, scale, data / cell / profile,
                wanted, log, record, workers)
    return results


def _section(cell: str, profile: str, profiled: Any, validating: Any, vp: str, scale: Scale, root: Path, wanted: set[int],
             log: Callable[[str], None], record: bool, workers: int) -> dict[str, Any]:
    """One cell's tables under one profile (``profiled``); Table 4 validates on ``validating``."""
    models = root / "models"
    r: dict[str, Any] = {}
    if 3 in wanted:
        train_ds = collect(profiled, "orientation", scale.train_samples, 0, root / "orientation", log, workers=workers)
        log(f"{cell} ({profile}): Table 3 on {len(train_ds)} samples")
        r["table3"] = table3(train_ds, models, epochs=scale.epochs)
    if wanted & {4, 6} and not all((models / f"dnn_{c}" / "model.json").is_file() for c in CONFIGS):
        raise ReportError(f"{models}: no orientation DNNs; measure Table 3 first (--tables 3,...)")
    if 4 in wanted:
        validation = [collect(validating, "orientation", n, k + 1, root / f"validation-{vp}-seed{k + 1}", log,
                              workers=workers) for k, n in enumerate(scale.validation)]
        dnns = {c: classifiers.load(models / f"dnn_{c}") for c in CONFIGS}
        r["table4"] = table4(dnns, validation)
        r["validation_profile"] = vp
    if 6 in wanted:
        centering = collect(profiled, "centering", scale.centering_samples, 0, root / "centering", log, workers=workers)
        r["table6"] = {}
        for config in CONFIGS:
            train_centering(centering, models / f"centering_dnn_{config}", config, epochs=scale.epochs)
            override, bindings = guard_models(models / f"dnn_{config}", models / f"centering_dnn_{config}")
            log(f"{cell} ({profile}): Table 6, {config} sensor(s), {scale.cycles} cycles")
            summary = run_cycles(profiled, scale.cycles, root / "runs", models=override, bindings=bindings,
                                 record=record)
            r["table6"][config] = {k: summary[k] for k in ("cycles", "success_ratio", "mean_steps")}
            r["table6"][config]["run_dir"] = summary.get("run_dir")
    return r


def merge_results(old: dict[str, Any], new: dict[str, Any], tables: Sequence[int]) -> dict[str, Any]:
    """``old`` with the ``tables`` of ``new``'s cells put in (the rest, and its provenance, kept).
    ``provenance`` says which run measured each ``<cell> <table>``."""
    out = json.loads(json.dumps(old))
    prov = out.get("provenance")
    if prov is None:
        prov = {f"{cell} {profile} {t}": _provenance_of(old) for cell, profile, r in sections(old)
                for t in ALL_TABLES if f"table{t}" in r}
    else:  # keys of results from before profiles name no profile: theirs are nominal
        prov = {(k if len(k.split(" ")) == 3 else "{} nominal {}".format(*k.split(" "))): v for k, v in prov.items()}
    out["provenance"] = prov
    copied = sections(out)  # of the copy: nothing of ``old`` is changed below
    out["cells"] = {}
    for cell, profile, r in copied:
        out["cells"].setdefault(cell, {})[profile] = r
    for cell, profile, r in sections(new):
        dst = out["cells"].setdefault(cell, {}).setdefault(profile, {})
        for t in tables:
            if f"table{t}" in r:
                dst[f"table{t}"] = r[f"table{t}"]
                prov[f"{cell} {profile} {t}"] = _provenance_of(new)
        if "table4" in r and "validation_profile" in r:
            dst["validation_profile"] = r["validation_profile"]
    measured_tables = [t for t in tables if t in ALL_TABLES]
    for k in ("generated", "commit", "command", "wall_s", "scale"):
        # the scale is seed 002's: a run of extra parts alone leaves it as it was
        if k in new and (k != "scale" or measured_tables or "scale" not in out):
            out[k] = new[k]
    for part in EXTRA_PARTS:
        if part in tables and part in new:
            out[part] = new[part]
            out.setdefault("parts_provenance", {})[part] = new.get("parts_provenance", {}).get(part)
    return out


def _provenance_of(results: dict[str, Any]) -> dict[str, Any]:
    return {k: results.get(k) for k in ("generated", "commit", "command", "wall_s", "scale")}


def public_results(results: dict[str, Any]) -> dict[str, Any]:
    """The figures as ``docs/results.json`` carries them: ``seed002.<cell>.<profile>.table3.
    <algorithm>_<one|two>.{accuracy,f1}``, ``...table4.sets[i].{one,two}`` (exact match ratio),
    ``...table6.<one|two>.{success_ratio,mean_steps,cycles}``; fractions in 0..1; every table
    with ``measured``: the command, commit and date of the run that measured it."""
    prov = results.get("provenance") or {}
    top = _provenance_of(results)
    out: dict[str, Any] = {"generated": results.get("generated"), "commit": results.get("commit"),
                           "command": results.get("command"), "scale": results.get("scale"), "seed002": {}}
    for cell, profile, r in sections(results):
        dst: dict[str, Any] = out["seed002"].setdefault(cell, {}).setdefault(profile, {})
        if "table3" in r:
            dst["table3"] = {f"{row['algorithm']}_{c}": {k: row[c][k] for k in ("accuracy", "f1", "n_train", "n_test")
                                                         if k in row[c]}
                             for row in r["table3"] for c in CONFIGS if c in row}
        if "table4" in r:
            dst["table4"] = {"validation_profile": r.get("validation_profile", profile),
                             "sets": [{"samples": row["samples"], "seeds": row.get("seeds", []),
                                       **{c: row[c] for c in CONFIGS if c in row}} for row in r["table4"]]}
        if "table6" in r:
            dst["table6"] = {c: {k: v for k, v in row.items() if k != "run_dir"} for c, row in r["table6"].items()}
        for t in ALL_TABLES:
            if f"table{t}" in dst:
                p = prov.get(f"{cell} {profile} {t}") or prov.get(f"{cell} {t}") or top
                dst[f"table{t}"]["measured"] = {"command": p.get("command"), "commit": p.get("commit"),
                                                "date": p.get("generated")}
    for part in EXTRA_PARTS:
        if part in results:
            p = (results.get("parts_provenance") or {}).get(part) or {}
            for key, value in public_extra(part, results[part]).items():
                out[key] = {**value, "measured": {"command": p.get("command"), "commit": p.get("commit"),
                                                  "date": p.get("generated")}}
    return out


def write_results(results: dict[str, Any], out: Path) -> Path:
    """Render ``results`` into ``out`` atomically (a reader never sees half a file)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, render(results))  # temp file, fsync, rename, directory fsync


def _commit() -> str:
    done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False)
    return done.stdout.strip() or "?"


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated sample counts, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"sample counts must be >= 1, got {text!r}")
    return sizes


def _names(text: str) -> tuple[str, ...]:
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated profile names, got {text!r}")
    return names


def _tables(text: str) -> tuple[int | str, ...]:
    """Seed 002's table numbers and the extra parts' names (:data:`EXTRA_PARTS`)."""
    words = [t.strip() for t in text.split(",") if t.strip()]
    try:
        tables = tuple(sorted({int(t) for t in words if t not in EXTRA_PARTS}))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of tables: {text!r} (e.g. 3,4,6,learning)") from None
    if not words or not set(tables) <= set(ALL_TABLES):
        raise argparse.ArgumentTypeError(f"tables must be among 3, 4, 6, {', '.join(EXTRA_PARTS)}, got {text!r}")
    return (*tables, *(p for p in EXTRA_PARTS if p in words))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.report``: measure and write ``docs/results.md``."""
    p = argparse.ArgumentParser(prog="python -m experiments.report", description=__doc__.splitlines()[0])
    p.add_argument("--cells", default=",".join(DEFAULT_CELLS), help="comma-separated cell names under cells/")
    p.add_argument("--train-samples", type=_positive_int, default=Scale.train_samples)
    p.add_argument("--centering-samples", type=_positive_int, default=Scale.centering_samples)
    p.add_argument("--validation-samples", type=_sizes, default=VALIDATION_SIZES,
                   help="comma-separated validation set sizes (default: the paper's 159,130,240,120,35)")
    p.add_argument("--cycles", type=_positive_int, default=Scale.cycles, help="assembly cycles per Table 6 row")
    p.add_argument("--epochs", type=_positive_int, default=Scale.epochs)
    p.add_argument("--data", type=Path, default=Path("data/report"))
    p.add_argument("--out", type=Path, default=Path("docs/results.md"))
    p.add_argument("--profiles", type=_names, default=DEFAULT_PROFILES, metavar="nominal,realistic",
                   help="the simulator profiles to measure each table under (default: nominal,realistic)")
    p.add_argument("--validation-profile", metavar="NAME",
                   help=f"Table 4's validation sets' profile (default: the cell's {DRIFTED!r} where it has one)")
    p.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                   help="simulator + controller pairs per collection (default: one per core)")
    p.add_argument("--json", type=Path, help="also write the raw results as JSON")
    p.add_argument("--results-json", type=Path, metavar="PATH",
                   help="also write the figures keyed per cell, profile and table (docs/results.json)")
    p.add_argument("--tables", type=_tables, default=(*ALL_TABLES, *EXTRA_PARTS), metavar="3,4,6,learning",
                   help="measure only these tables and parts (seed 002's 3, 4, 6; "
                        f"{', '.join(EXTRA_PARTS)}); with --json naming an earlier run's results, the "
                        "others are kept from it (default: all)")
    for field, text in EXTRA_OPTIONS:
        p.add_argument(f"--{field.replace('_', '-')}", type=_positive_int, default=getattr(ExtraScale, field),
                       help=f"{text} (default {getattr(ExtraScale, field)})")
    p.add_argument("--render-only", type=Path, metavar="JSON",
                   help="measure nothing: render --out from the results JSON of an earlier run")
    args = p.parse_args(argv)
    if args.render_only is not None:
        try:
            results = json.loads(args.render_only.read_text())
            _add_failure_causes(results)
            results["rendered"] = "python -m experiments.report " + " ".join(sys.argv[1:] if argv is None else argv)
            write_results(results, args.out)
            if args.results_json:
                atomic_write_text(args.results_json, json.dumps(public_results(results), indent=2, default=str) + "\n")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"report: error: {args.render_only}: cannot render: {exc!r}", file=sys.stderr)
            return 2
        print(f"report: wrote {args.out} from {args.render_only}", file=sys.stderr)
        return 0
    scale = Scale(args.train_samples, args.centering_samples, args.validation_samples, args.cycles, args.epochs)
    started = time.monotonic()
    try:
        earlier = None
        numeric = [t for t in args.tables if t in ALL_TABLES]
        if set(numeric) != set(ALL_TABLES) or set(args.tables) != {*ALL_TABLES, *EXTRA_PARTS}:
            if args.json is None or not args.json.is_file():
                raise ReportError("--tables without all of 3,4,6 and the parts needs --json naming an earlier "
                                  "run's results")
            try:
                earlier = json.loads(args.json.read_text())
            except (OSError, ValueError) as exc:
                raise ReportError(f"{args.json}: cannot read the earlier results: {exc}") from None
        # SIGTERM stops a report as Ctrl-C does: the simulators and campaign workers stopped, the
        # samples stored so far kept for the next run
        def log(m: str) -> None:
            print(f"report: {m}", file=sys.stderr, flush=True)

        with stop_on_signals():
            results = build([c for c in args.cells.split(",") if c] if numeric else [], scale, args.data,
                            tables=numeric, log=log, profiles=args.profiles,
                            validation_profile=args.validation_profile, workers=args.workers)
            extra = ExtraScale(**{field: getattr(args, field) for field, _ in EXTRA_OPTIONS})
            for part in args.tables:
                if part in EXTRA_PARTS:
                    t0 = time.monotonic()
                    results[part] = measure_extra(part, args.data, extra, log)
                    results.setdefault("parts_provenance", {})[part] = {"wall_s": time.monotonic() - t0}
    except (ReportError, classifiers.ClassifierError) as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 2
    except RunInterrupted as exc:
        print(f"report: interrupted ({exc}); the datasets collected so far are kept: run it again to go on",
              file=sys.stderr)
        return 1
    results["wall_s"] = time.monotonic() - started
    results["generated"] = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    results["commit"] = _commit()
    results["command"] = "python -m experiments.report " + " ".join(sys.argv[1:] if argv is None else argv)
    for prov in (results.get("parts_provenance") or {}).values():
        prov.update({k: results[k] for k in ("generated", "commit", "command")})
    if earlier is not None:
        results = merge_results(earlier, results, args.tables)
    _add_failure_causes(results)
    write_results(results, args.out)
    if args.json:
        atomic_write_text(args.json, json.dumps(results, indent=2, default=str))
    if args.results_json:
        atomic_write_text(args.results_json, json.dumps(public_results(results), indent=2, default=str) + "\n")
    print(f"report: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
