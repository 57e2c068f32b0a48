"""Seed 003's Table IV on the simulator's task-primitive campaign (issue 17).

Sørensen, Savarimuthu and Iturrate, "Robot Task Primitive Segmentation from Demonstrations
using only Built-in Kinematic State and Force-Torque Sensor Data": a CNN-LSTM labels every
sample of a demonstration (TCP velocity + wrist wrench, 62 Hz) with one of five task
primitives. One run measures, on one campaign (:mod:`experiments.primitive_campaign`):

- the split: the ``unseen`` demonstrators (default: the highest-numbered ``n_unseen``) are the
  generalisation set, never trained on; of every other demonstrator, its last sequence is the
  test set and the others the training set (the paper: one demonstrator's sessions split by
  session, ten further demonstrators for generalisation);
- ``cnn_lstm`` with ``architecture`` mixed (the paper's), ``cnn_only`` and ``lstm_only``,
  each fitted ``runs`` times with weight seeds ``seed .. seed + runs - 1`` (the paper: 10
  runs); per run the per-sample accuracy and macro F1 on the test and the unseen set, and the
  fit's wall time; mean, sd (over runs), min and max;
- the ``window_rf`` baseline (mean and sd per channel over a trailing 1 s window, a random
  forest), fitted ``runs`` times with forest seeds the same way, on the same split.

Accuracy is per sample over all samples of a set, of ``predict`` (causal for both models:
trailing windows). The paper trains 800 epochs of 2500 batches with a validation set for its
learning-rate schedule and early stop; this run trains ``epochs`` x ``batches`` with neither
(no validation set is held out), which is what CPU training in ``make report`` affords.

    python -m experiments.seed003 --data data/report/seed003/primitives --runs 10 --out seed003.json

From Python: ``figures, section = run(data, runs=10)``; ``public_results(figures)`` is the
``seed003`` entry of ``docs/results.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.metrics import f1_score

import classifiers
from classifiers.errors import ClassifierError
from experiments.outputs import write_outputs
from experiments.primitive_campaign import PRIMITIVES, RATE_HZ, PrimitiveCampaignError, load_series

ARCHITECTURES = ("mixed", "cnn_only", "lstm_only")
#: the public names of the compared models (``seed003.<name>.*``)
NAMES = {"mixed": "cnn_lstm", "cnn_only": "cnn_only", "lstm_only": "lstm_only"}
BASELINE = ("window_rf", {"window_s": 1.0, "n_estimators": 50})
#: Table IV (multi-class problem), mean +/- sd (min-max) over ten runs: (test, generalisation)
PAPER: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "cnn_lstm": {"test": (0.777, 0.032, 0.70, 0.82), "unseen": (0.625, 0.065, 0.48, 0.70)},
    "cnn_only": {"test": (0.705, 0.043, 0.60, 0.77), "unseen": (0.498, 0.030, 0.44, 0.54)},
    "lstm_only": {"test": (0.657, 0.079, 0.48, 0.76), "unseen": (0.396, 0.062, 0.31, 0.52)},
    "iturrate": {"test": (0.725, 0.026, 0.68, 0.77), "unseen": (0.501, 0.063, 0.34, 0.55)},
}
PAPER_F1 = {"cnn_lstm": (0.769, 0.604), "cnn_only": (0.649, 0.412), "lstm_only": (0.613, 0.323),
            "iturrate": (0.686, 0.437)}


class Seed003Error(Exception):
    """Unusable input (a missing dataset, too few demonstrators or sequences); one line."""


def split(info: Sequence[dict[str, Any]], unseen: Sequence[int] | None = None, n_unseen: int = 3
          ) -> tuple[list[int], list[int], list[int], list[int]]:
    """``(train, test, unseen series indices, unseen demonstrators)`` (module doc)."""
    demos = sorted({i["demonstrator"] for i in info})
    held = sorted(set(unseen)) if unseen is not None else demos[-n_unseen:] if n_unseen > 0 else []
    missing = sorted(set(held) - set(demos))
    if missing:
        raise Seed003Error(f"unseen demonstrators {missing} are not in the data (it has {demos})")
    seen = [d for d in demos if d not in held]
    if not seen:
        raise Seed003Error(f"every demonstrator ({demos}) is unseen: none left to train on")
    last = {d: max(i["sequence"] for i in info if i["demonstrator"] == d) for d in seen}
    per = {d: sum(1 for i in info if i["demonstrator"] == d) for d in seen}
    train = [k for k, i in enumerate(info) if i["demonstrator"] in last and
             (i["sequence"] != last[i["demonstrator"]] or per[i["demonstrator"]] == 1)]
    test = [k for k, i in enumerate(info) if i["demonstrator"] in last and per[i["demonstrator"]] > 1
            and i["sequence"] == last[i["demonstrator"]]]
    if not test:
        raise Seed003Error("no test set: every training demonstrator has a single sequence")
    return train, test, [k for k, i in enumerate(info) if i["demonstrator"] in held], held


def _pick(xs: Sequence[Any], idx: Sequence[int]) -> list[Any]:
    return [xs[i] for i in idx]


def _scores(model: Any, X: list[np.ndarray], Y: list[np.ndarray]) -> dict[str, float]:
    if not X:
        return {"accuracy": float("nan"), "f1_macro": float("nan")}
    p = np.concatenate(model.predict(X, sample_rate_hz=RATE_HZ)).astype(str)
    y = np.concatenate(Y).astype(str)
    return {"accuracy": float((p == y).mean()),
            "f1_macro": float(f1_score(y, p, labels=list(PRIMITIVES), average="macro", zero_division=0))}


def _stats(values: Sequence[float]) -> dict[str, Any]:
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
            "min": float(a.min()), "max": float(a.max()), "values": [float(v) for v in a]}


def run(data: str | Path, *, runs: int = 10, seed: int = 0, unseen: Sequence[int] | None = None,
        n_unseen: int = 3, epochs: int = 30, batches: int = 50, n_threads: int = 1,
        log: Any = None) -> tuple[dict[str, Any], str]:
    """Every figure of the module doc on the dataset ``data``; ``(figures, markdown section)``."""
    if runs < 1 or epochs < 1 or batches < 1:
        raise Seed003Error(f"runs, epochs and batches must be at least 1, got {runs}, {epochs}, {batches}")
    say = log or (lambda _m: None)
    t_start = time.perf_counter()
    p = Path(data)
    if not p.is_dir():
        raise Seed003Error(f"{p}: no such directory")
    try:
        X, Y, info = load_series(p)
    except PrimitiveCampaignError as exc:
        raise Seed003Error(str(exc)) from None
    tr, te, un, held = split(info, unseen, n_unseen)
    sets = {"train": tr, "test": te, "unseen": un}
    Xtr, Ytr = _pick(X, tr), _pick(Y, tr)
    models: dict[str, Any] = {}
    jobs = [(NAMES[a], "cnn_lstm", {"architecture": a, "epochs": epochs, "batches_per_epoch": batches,
                                    "n_threads": n_threads}) for a in ARCHITECTURES]
    jobs.append(("baseline_rf", BASELINE[0], dict(BASELINE[1])))
    for name, kind, params in jobs:
        per_run: dict[str, list[float]] = {k: [] for k in ("test_accuracy", "test_f1", "unseen_accuracy",
                                                           "unseen_f1", "fit_s")}
        for r in range(runs):
            t0 = time.perf_counter()
            try:
                model = classifiers.make(kind, sample_rate_hz=RATE_HZ, random_state=seed + r, **params)
                model.fit(Xtr, Ytr)
            except (ClassifierError, ValueError) as exc:
                raise Seed003Error(f"{name} ({kind}): {exc}") from None
            fit_s = time.perf_counter() - t0
            test = _scores(model, _pick(X, te), _pick(Y, te))
            gen = _scores(model, _pick(X, un), _pick(Y, un))
            for k, v in (("test_accuracy", test["accuracy"]), ("test_f1", test["f1_macro"]),
                         ("unseen_accuracy", gen["accuracy"]), ("unseen_f1", gen["f1_macro"]), ("fit_s", fit_s)):
                per_run[k].append(v)
            say(f"{name} run {r + 1}/{runs}: test {test['accuracy']:.3f}, unseen {gen['accuracy']:.3f}, "
                f"fit {fit_s:.1f} s")
        models[name] = {"type": kind, "params": params, **{k: _stats(v) for k, v in per_run.items()}}
    n = {k: int(sum(len(Y[i]) for i in v)) for k, v in sets.items()}
    counts = {k: {c: int(sum((Y[i] == c).sum() for i in v)) for c in PRIMITIVES} for k, v in sets.items()}
    figures = {
        "models": models, "runs": runs,
        "scale": {"series": len(X), "demonstrators": len({i["demonstrator"] for i in info}),
                  "unseen_demonstrators": held, "series_per_set": {k: len(v) for k, v in sets.items()},
                  "samples_per_set": n, "seconds_per_set": {k: round(v / RATE_HZ, 1) for k, v in n.items()},
                  "labels_per_set": counts, "sample_rate_hz": RATE_HZ},
        "config": {"data": str(p), "seed": seed, "epochs": epochs, "batches_per_epoch": batches,
                   "n_threads": n_threads},
        "wall_s": time.perf_counter() - t_start,
    }
    return figures, markdown(figures)


def public_results(figures: dict[str, Any]) -> dict[str, Any]:
    """The ``seed003`` entry of ``docs/results.json``: per model ``test_accuracy`` and
    ``unseen_accuracy`` (means, fractions), their ``.sd``, macro F1, ``runs`` and the mean fit
    time; ``baseline_rf`` likewise."""
    def r(v: float) -> float:
        return round(float(v), 4)

    out: dict[str, Any] = {}
    for name, m in figures["models"].items():
        out[name] = {"test_accuracy": r(m["test_accuracy"]["mean"]), "test_accuracy_sd": r(m["test_accuracy"]["sd"]),
                     "unseen_accuracy": r(m["unseen_accuracy"]["mean"]),
                     "unseen_accuracy_sd": r(m["unseen_accuracy"]["sd"]),
                     "test_f1_macro": r(m["test_f1"]["mean"]), "unseen_f1_macro": r(m["unseen_f1"]["mean"]),
                     "runs": figures["runs"], "fit_s": r(m["fit_s"]["mean"])}
    sc = figures["scale"]
    out["scale"] = {"series": sc["series"], "demonstrators": sc["demonstrators"],
                    "unseen_demonstrators": sc["unseen_demonstrators"], "samples_per_set": sc["samples_per_set"],
                    "epochs": figures["config"]["epochs"], "batches_per_epoch": figures["config"]["batches_per_epoch"]}
    return {"seed003": out}


def _cell(s: dict[str, Any]) -> str:
    return f"{s['mean']:.3f} ± {s['sd']:.3f} ({s['min']:.2f}–{s['max']:.2f})"


def _paper(name: str, which: str) -> str:
    if name not in PAPER:
        return "— (not in the paper)"
    m, sd, lo, hi = PAPER[name][which]
    return f"{m:.3f} ± {sd:.3f} ({lo:.2f}–{hi:.2f})"


def markdown(figures: dict[str, Any]) -> str:
    """The report's section: Table IV measured beside the paper's, and the issue's goals."""
    m, sc, cfg = figures["models"], figures["scale"], figures["config"]
    secs = sc["seconds_per_set"]
    lines = [
        "## Seed 003: task primitives from TCP velocity and wrist F/T, a CNN-LSTM",
        "",
        "Sørensen et al., *Robot Task Primitive Segmentation from Demonstrations using only Built-in "
        "Kinematic State and Force-Torque Sensor Data* (`python -m experiments.seed003`). Per-sample accuracy "
        "(and macro F1) of pick_up, place, free_air, insertion, extraction, at 62 Hz, on the sim's primitive "
        "campaign (`experiments.primitive_campaign`: scripted demonstrators whose speed, pauses, path noise "
        "and back-and-forth are drawn from their seeds; the sim's commanded primitive is the label).",
        "",
        f"Scale: {sc['series']} sequences of {sc['demonstrators']} demonstrators; train "
        f"{sc['series_per_set']['train']} sequences ({secs['train']:.0f} s), test {sc['series_per_set']['test']} "
        f"(the last sequence of each training demonstrator, {secs['test']:.0f} s), unseen "
        f"{sc['series_per_set']['unseen']} (demonstrators {sc['unseen_demonstrators']}, {secs['unseen']:.0f} s). "
        f"{figures['runs']} runs per model (the paper: 10), each {cfg['epochs']} epochs x {cfg['batches_per_epoch']} "
        "batches of 32 on the CPU, no validation set (the paper: 800 x 2500, with a validation set). The paper: "
        "about 1 h of one demonstrator (20 sessions, 60/20/20 by session) and 10 unseen demonstrators x 5 min, "
        "kinesthetic teaching on a UR5e.",
        "",
        "### Table IV: accuracy, mean ± sd (min–max) over runs",
        "",
        "| model | test (sim) | test (paper) | unseen demonstrators (sim) | generalisation set (paper) | "
        "macro F1 test / unseen (sim) | macro F1 (paper) | fit (sim) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    labels = {"cnn_lstm": "mixed CNN-LSTM (cnn_lstm)", "cnn_only": "CNN-only", "lstm_only": "LSTM-only",
              "baseline_rf": "window_rf (baseline)"}
    for name, label in labels.items():
        x = m[name]
        f1p = f"{PAPER_F1[name][0]:.3f} / {PAPER_F1[name][1]:.3f}" if name in PAPER_F1 else "—"
        lines.append(f"| {label} | {_cell(x['test_accuracy'])} | {_paper(name, 'test')} | {_cell(x['unseen_accuracy'])} "
                     f"| {_paper(name, 'unseen')} | {x['test_f1']['mean']:.3f} / {x['unseen_f1']['mean']:.3f} | {f1p} "
                     f"| {x['fit_s']['mean']:.0f} s |")
    lines += [f"| Iturrate et al. (paper's baseline) | — (not built) | {_paper('iturrate', 'test')} | — | "
              f"{_paper('iturrate', 'unseen')} | — | {PAPER_F1['iturrate'][0]:.3f} / {PAPER_F1['iturrate'][1]:.3f} | — |",
              "", "The paper's figures: Table IV and §V (77.7%, best run 82% on the test set; 62.5%, best 70% on "
              "the generalisation set). Fit: mean wall seconds of one model's training on this machine.", "",
              "### The issue's goals", ""]
    c, rf = m["cnn_lstm"], m["baseline_rf"]

    def said(ok: bool) -> str:
        return "met" if ok else "missed"

    lines += [
        f"- cnn_lstm above 77.7% on the test set: {100 * c['test_accuracy']['mean']:.1f}%, "
        f"{said(c['test_accuracy']['mean'] > 0.777)}.",
        f"- cnn_lstm above 62.5% on unseen demonstrators: {100 * c['unseen_accuracy']['mean']:.1f}%, "
        f"{said(c['unseen_accuracy']['mean'] > 0.625)}.",
        f"- cnn_lstm at least as accurate as the window_rf baseline (same data, same run): test "
        f"{100 * c['test_accuracy']['mean']:.1f}% vs {100 * rf['test_accuracy']['mean']:.1f}% "
        f"({said(c['test_accuracy']['mean'] >= rf['test_accuracy']['mean'])}), unseen "
        f"{100 * c['unseen_accuracy']['mean']:.1f}% vs {100 * rf['unseen_accuracy']['mean']:.1f}% "
        f"({said(c['unseen_accuracy']['mean'] >= rf['unseen_accuracy']['mean'])}).",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.seed003 --data DIR [--runs N] [--out FILE]``: prints the figures
    as JSON; bad input is one line on stderr and exit 2."""
    ap = argparse.ArgumentParser(prog="python -m experiments.seed003", description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path, help="primitive-campaign dataset")
    ap.add_argument("--runs", type=int, default=10, help="runs per model (default: the paper's 10)")
    ap.add_argument("--seed", type=int, default=0, help="first weight seed (default 0)")
    ap.add_argument("--unseen", type=int, nargs="+", default=None, help="the unseen demonstrators")
    ap.add_argument("--n-unseen", type=int, default=3, help="without --unseen: the highest N demonstrators")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batches", type=int, default=50, help="batches of 32 per epoch")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the machine is shared)")
    ap.add_argument("--out", type=Path, default=None, help="also write the figures' JSON here")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the markdown section here")
    args = ap.parse_args(argv)
    if min(args.runs, args.epochs, args.batches, args.threads) < 1 or args.n_unseen < 0:
        ap.error("--runs, --epochs, --batches and --threads must be at least 1, --n-unseen at least 0")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        figures, section = run(args.data, runs=args.runs, seed=args.seed, unseen=args.unseen, n_unseen=args.n_unseen,
                               epochs=args.epochs, batches=args.batches, n_threads=args.threads, log=log)
        text = write_outputs(figures, section, args.out, args.markdown, Seed003Error)
    except Seed003Error as exc:
        print(f"seed003: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
