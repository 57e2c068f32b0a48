"""Seed 004's figures on the simulator's contact-state campaigns (issue 17).

Al-Yacoub et al., "Symbolic-Based Recognition of Contact States for Learning Assembly Skills":
an HMM over SAX symbols of the F/T series (``hmm_sax``) recognises a peg-in-hole's contact
states. One run measures, on the same data:

- ``main``: the tight-clearance series split 80/20 by series (split seed ``seed``); per-sample
  accuracy of ``hmm_sax`` with PAA-30 and with k-means-10 segmentation, each one's fit and
  predict wall time, and the ``window_rf`` baseline (the paper's section 5, Figures 14 and 15,
  Table 1: Peg 1 only).
- ``cross``: the clearance cross-test. Model 1 is fitted on the tight training series (the main
  split's), model 2 on the loose ones (the loose series split the same way); each is scored on
  both clearances' test series, so within- and cross-clearance figures share their test sets
  (section 5, Tables 1-3).
- ``splits``: tight and loose series pooled and split 80/20 by series ``splits`` times (split
  ``i`` seeded ``(seed, i + 1)``); mean and sd over splits of each model's accuracy (section
  5, Tables 4-6).

Accuracy is per sample over all samples of the test series, of the offline prediction
(``predict``: Viterbi over the whole series, as the paper scores whole trials; ``window_rf``'s
offline answers are its causal ones). The sim's series are 1 kHz, ~6000 samples a cycle; the
paper's 500 Hz, ~1500 a trial.

    python -m experiments.seed004 --tight DIR --loose DIR --splits 100 --out results.json

From Python: ``figures, section = run(tight, loose, splits=100)``; ``public_results(figures)``
is the ``seed004`` entry of ``docs/results.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import classifiers
from classifiers.errors import ClassifierError
from experiments.contact_campaign import CONTACT_STATES, ContactCampaignError, load_series
from experiments.outputs import write_outputs

#: the campaigns' wrist F/T rate (experiments.contact_campaign records the 1 kHz sensor)
RATE_HZ = 1000.0
#: sub-states per contact state of the chained HMM (``paa30_chain``)
CHAIN_SUBSTATES = 12
#: the compared models: name -> (classifiers.SEQUENCES type, parameters)
MODELS: dict[str, tuple[str, dict[str, Any]]] = {
    "paa30": ("hmm_sax", {"segmentation": "paa", "n_segments": 30}),
    "kmeans10": ("hmm_sax", {"segmentation": "kmeans", "n_segments": 10}),
    # not the paper's: each state a chain of 12 sub-states, so the HMM counts segments (about the
    # longest state's run of PAA-30 segments: insertion, ~11); chosen by a sweep of 1-15 on these
    # campaigns' splits, not on held-out data
    "paa30_chain": ("hmm_sax", {"segmentation": "paa", "n_segments": 30, "substates": CHAIN_SUBSTATES}),
    "baseline_rf": ("window_rf", {}),
}
#: the paper's figures (fractions, seconds) and where it gives them; None: it gives none
PAPER: dict[str, tuple[float | None, str]] = {
    "paa30.accuracy": (0.94, "§5, Fig. 14; §6 says 90%"),
    "paa30.time_s": (0.88, "§5, Fig. 14; §6 says 0.95 s"),
    "kmeans10.accuracy": (0.95, "§5, Fig. 15; §6 says 70%"),
    "kmeans10.time_s": (11.86, "§5, Fig. 15; §6 says 12 s"),
    "tight_on_tight": (0.94, "§5, Table 1: model 1 on Peg 1; the text also says 96%"),
    "tight_on_loose": (0.824, "§5, Table 3: model 1 on Peg 2"),
    "loose_on_loose": (0.64, "§5, Table 2: model 2 on Peg 2"),
    "loose_on_tight": (None, "not reported"),
    "splits.paa30.mean": (0.90, "§5, Tables 4 and 6"),
    "splits.paa30.sd": (0.0138, "§5 text; Table 6 gives σ 8.4%"),
    "splits.kmeans10.mean": (0.76, "§5, Tables 5 and 6"),
    "splits.kmeans10.sd": (0.0145, "§5 text; Table 6 gives σ 8.2%"),
}


class Seed004Error(Exception):
    """Unusable input (a missing or empty dataset, too few series); one line naming the path."""


def load(path: str | Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A contact-campaign dataset's series and labels; :class:`Seed004Error` if it is missing,
    not a contact dataset, or holds fewer than 2 series (nothing to split)."""
    p = Path(path)
    if not p.is_dir():
        raise Seed004Error(f"{p}: no such directory")
    try:
        X, Y, _ = load_series(p)
    except ContactCampaignError as exc:
        raise Seed004Error(str(exc)) from None
    if len(X) < 2:
        raise Seed004Error(f"{p}: holds {len(X)} series, at least 2 are needed to train and test")
    return X, Y


def n_test(n: int, test_fraction: float = 0.2) -> int:
    """How many of ``n`` series a split tests on: ``test_fraction`` of them, at least 1 and at
    most ``n - 1`` (a split always trains and tests on something)."""
    return min(n - 1, max(1, round(test_fraction * n)))


def split(n: int, rng: np.random.Generator, test_fraction: float = 0.2) -> tuple[list[int], list[int]]:
    """``(train, test)`` series indices: :func:`n_test` random series of ``n`` for testing, the
    rest for training."""
    k = n_test(n, test_fraction)
    order = rng.permutation(n)
    return sorted(order[k:].tolist()), sorted(order[:k].tolist())


def _pick(xs: Sequence[Any], idx: Sequence[int]) -> list[Any]:
    return [xs[i] for i in idx]


def fit(name: str, X: list[np.ndarray], Y: list[np.ndarray]) -> tuple[Any, float]:
    """Model ``name`` of :data:`MODELS` fitted on ``X``, ``Y``, and the fit's wall time (s)."""
    kind, params = MODELS[name]
    t0 = time.perf_counter()
    try:
        model = classifiers.SEQUENCES.create(kind, sample_rate_hz=RATE_HZ, **params).fit(X, Y)
    except (ClassifierError, ValueError) as exc:
        raise Seed004Error(f"{name} ({kind}): {exc}") from None
    return model, time.perf_counter() - t0


def evaluate(model: Any, X: list[np.ndarray], Y: list[np.ndarray]) -> dict[str, Any]:
    """Per-sample accuracy of ``model.predict`` over ``X``, its wall time, each series'
    accuracy and the confusion (rows true, columns predicted, in ``CONTACT_STATES`` order)."""
    t0 = time.perf_counter()
    pred = model.predict(X, sample_rate_hz=RATE_HZ)
    predict_s = time.perf_counter() - t0
    p, y = np.concatenate(pred).astype(str), np.concatenate(Y).astype(str)
    conf = [[int(((y == a) & (p == b)).sum()) for b in CONTACT_STATES] for a in CONTACT_STATES]
    return {"accuracy": float((p == y).mean()), "predict_s": predict_s, "samples": len(y),
            "series_accuracy": [float((np.asarray(q).astype(str) == np.asarray(t).astype(str)).mean())
                                for q, t in zip(pred, Y, strict=True)],
            "confusion": conf}


def run(tight: str | Path, loose: str | Path, *, splits: int = 100, seed: int = 0,
        test_fraction: float = 0.2, log: Any = None) -> tuple[dict[str, Any], str]:
    """Every figure of the module doc on the datasets ``tight`` and ``loose``; returns
    ``(figures, markdown section)``. ``log``: a callable given progress lines (or None)."""
    if splits < 1:
        raise Seed004Error(f"splits must be at least 1, got {splits}")
    say = log or (lambda _msg: None)
    t_start = time.perf_counter()
    Xt, Yt = load(tight)
    Xl, Yl = load(loose)
    tr_t, te_t = split(len(Xt), np.random.default_rng(seed), test_fraction)
    tr_l, te_l = split(len(Xl), np.random.default_rng(seed), test_fraction)
    test_t, test_l = (_pick(Xt, te_t), _pick(Yt, te_t)), (_pick(Xl, te_l), _pick(Yl, te_l))

    # an untimed fit of each model first: one-off imports and first-call costs would otherwise
    # be charged to whichever model is timed first
    for name in MODELS:
        fit(name, _pick(Xt, tr_t), _pick(Yt, tr_t))
    main: dict[str, Any] = {}
    models1: dict[str, Any] = {}
    for name in MODELS:
        models1[name], fit_s = fit(name, _pick(Xt, tr_t), _pick(Yt, tr_t))
        ev = evaluate(models1[name], *test_t)
        main[name] = {"accuracy": ev["accuracy"], "fit_s": fit_s, "predict_s": ev["predict_s"],
                      "predict_ms_per_series": 1000.0 * ev["predict_s"] / len(te_t),
                      "confusion": ev["confusion"]}
        say(f"main {name}: accuracy {ev['accuracy']:.4f}, fit {fit_s:.2f} s, predict {ev['predict_s']:.2f} s")

    cross: dict[str, Any] = {}
    for name in ("paa30", "paa30_chain", "baseline_rf"):
        model2, _ = fit(name, _pick(Xl, tr_l), _pick(Yl, tr_l))
        cross[name] = {"tight_on_tight": main[name]["accuracy"],
                       "tight_on_loose": evaluate(models1[name], *test_l)["accuracy"],
                       "loose_on_loose": evaluate(model2, *test_l)["accuracy"],
                       "loose_on_tight": evaluate(model2, *test_t)["accuracy"]}
        say(f"cross {name}: {cross[name]}")

    # the paper pools both pegs' trials for its repeated splits
    Xa, Ya = Xt + Xl, Yt + Yl
    accs: dict[str, list[float]] = {name: [] for name in MODELS}
    per_series: dict[str, list[float]] = {name: [] for name in MODELS}
    for i in range(splits):
        tr, te = split(len(Xa), np.random.default_rng((seed, i + 1)), test_fraction)
        for name in MODELS:
            model, _ = fit(name, _pick(Xa, tr), _pick(Ya, tr))
            ev = evaluate(model, _pick(Xa, te), _pick(Ya, te))
            accs[name].append(ev["accuracy"])
            per_series[name].extend(ev["series_accuracy"])
        if (i + 1) % 10 == 0 or i + 1 == splits:
            say(f"splits {i + 1}/{splits}: " + ", ".join(f"{n} {np.mean(a):.4f}" for n, a in accs.items()))
    split_figs = {name: {"mean": float(np.mean(a)), "sd": float(np.std(a, ddof=1)) if len(a) > 1 else 0.0,
                         # the spread of single test series, beside the spread of split means:
                         # the paper's Table 6 sigma (8.4%) may be either this or something else
                         "series_sd": float(np.std(per_series[name], ddof=1)) if len(per_series[name]) > 1 else 0.0,
                         "accuracies": a}
                  for name, a in accs.items()}

    figures = {
        "main": main, "cross": cross,
        "splits": {"n": splits, "test_fraction": test_fraction, **split_figs},
        "scale": {"tight_series": len(Xt), "loose_series": len(Xl),
                  "tight_samples": int(sum(map(len, Xt))), "loose_samples": int(sum(map(len, Xl))),
                  "main_train_series": len(tr_t), "main_test_series": len(te_t),
                  "main_test_samples": int(sum(map(len, test_t[0]))),
                  "loose_train_series": len(tr_l), "loose_test_series": len(te_l),
                  "splits_train_series": len(Xa) - n_test(len(Xa), test_fraction),
                  "splits_test_series": n_test(len(Xa), test_fraction),
                  "sample_rate_hz": RATE_HZ},
        "config": {"tight": str(tight), "loose": str(loose), "seed": seed, "test_fraction": test_fraction,
                   "models": {n: {"type": k, **p} for n, (k, p) in MODELS.items()}},
        "wall_s": time.perf_counter() - t_start,
    }
    return figures, markdown(figures)


def public_results(figures: dict[str, Any]) -> dict[str, Any]:
    """The ``seed004`` entry of ``docs/results.json``: the issue's keys
    (``seed004.hmm_sax.paa30.accuracy``, ``.kmeans10.accuracy``, ``seed004.splits100.mean``,
    ``.sd``, ``seed004.baseline_rf.accuracy``) plus run times, the cross-test and the scale.
    ``splits100`` keeps its name whatever the split count; its ``n`` says how many there were."""
    main, sp = figures["main"], figures["splits"]

    def r(v: float) -> float:
        return round(float(v), 4)

    def timed(name: str) -> dict[str, float]:
        m = main[name]
        return {"accuracy": r(m["accuracy"]), "fit_s": r(m["fit_s"]), "predict_s": r(m["predict_s"])}

    return {"seed004": {
        "hmm_sax": {"paa30": timed("paa30"), "kmeans10": timed("kmeans10"),
                    "paa30_chain": {**timed("paa30_chain"), "substates": CHAIN_SUBSTATES}},
        "baseline_rf": timed("baseline_rf"),
        "splits100": {"n": sp["n"], "mean": r(sp["paa30"]["mean"]), "sd": r(sp["paa30"]["sd"]),
                      "kmeans10": {"mean": r(sp["kmeans10"]["mean"]), "sd": r(sp["kmeans10"]["sd"])},
                      "paa30_chain": {"mean": r(sp["paa30_chain"]["mean"]), "sd": r(sp["paa30_chain"]["sd"])},
                      "baseline_rf": {"mean": r(sp["baseline_rf"]["mean"]), "sd": r(sp["baseline_rf"]["sd"])}},
        "cross": {name: {k: r(v) for k, v in c.items()} for name, c in figures["cross"].items()},
        "scale": dict(figures["scale"]),
    }}


def _pct(v: float | None, digits: int = 1) -> str:
    return "—" if v is None else f"{100 * v:.{digits}f}%"


def _paper(key: str, unit: str = "%") -> str:
    v, where = PAPER[key]
    if v is None:
        return f"— ({where})"
    shown = f"{v:g} s" if unit == "s" else f"{100 * v:g}%"
    return f"{shown} ({where})"


def markdown(figures: dict[str, Any]) -> str:
    """The report's section: each measured figure beside the paper's, with its table/section."""
    m, c, sp, sc = figures["main"], figures["cross"], figures["splits"], figures["scale"]
    n = sp["n"]
    lines = [
        "## Seed 004: contact states from the wrist F/T, an HMM over SAX symbols",
        "",
        "Al-Yacoub et al., *Symbolic-Based Recognition of Contact States for Learning Assembly Skills* "
        "(`python -m experiments.seed004`). Accuracy is per sample over the test series (offline "
        "prediction); states none, chamfer, insertion, full_insertion from the sim's ground truth.",
        "",
        f"Scale: {sc['tight_series']} tight (0.11 mm) and {sc['loose_series']} loose (0.17 mm) series "
        f"({sc['tight_samples']} and {sc['loose_samples']} samples at {sc['sample_rate_hz']:g} Hz); main split "
        f"{sc['main_train_series']} train / {sc['main_test_series']} test tight series; {n} random splits of the "
        f"pooled series, {sc['splits_train_series']} train / {sc['splits_test_series']} test each. The paper: 60 "
        "human trials (3 operators x 20), ~1500 samples at 500 Hz each, 48 train / 12 test.",
        "",
        "### Segmentation: PAA-30 against k-means-10 (tight clearance, main split)",
        "",
        "| model | accuracy (sim) | fit (sim) | predict (sim) | accuracy (paper) | time (paper) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    chain = f"hmm_sax PAA-30, {CHAIN_SUBSTATES} sub-states a state"
    for name, label in (("paa30", "hmm_sax PAA-30"), ("kmeans10", "hmm_sax k-means-10")):
        lines.append(f"| {label} | {_pct(m[name]['accuracy'])} | {m[name]['fit_s']:.2f} s | {m[name]['predict_s']:.2f} s "
                     f"| {_paper(name + '.accuracy')} | {_paper(name + '.time_s', 's')} |")
    ch = m["paa30_chain"]
    lines.append(f"| {chain} (not the paper's) | {_pct(ch['accuracy'])} | {ch['fit_s']:.2f} s | {ch['predict_s']:.2f} s "
                 "| — | — |")
    rf = m["baseline_rf"]
    lines += [
        f"| window_rf (baseline) | {_pct(rf['accuracy'])} | {rf['fit_s']:.2f} s | {rf['predict_s']:.2f} s | — (not in the paper) | — |",
        "",
        "Times are wall seconds on this machine for the whole training set and the whole test set; the "
        "paper's \"computational time\" does not say which it measured.",
        "",
        f"The chained HMM is ours: each contact state is a left-to-right chain of {CHAIN_SUBSTATES} hidden "
        "sub-states (a training segment's sub-state is its place in its state's run), so the HMM counts "
        "segments instead of drawing a geometric duration. The paper's one-state-per-label HMM cannot tell "
        "the sim's early insertion (the peg pressed sideways on the hole wall, as strong as the chamfer's "
        "contact) from the chamfer; counting segments can. The sub-state count was chosen by a sweep "
        "(1 to 15) on these campaigns' splits, not on held-out data.",
        "",
        "### Clearance cross-test (model 1: trained tight, model 2: trained loose)",
        "",
        "| model | 1 on tight | 1 on loose | 2 on loose | 2 on tight |",
        "| --- | --- | --- | --- | --- |",
    ]
    keys = ("tight_on_tight", "tight_on_loose", "loose_on_loose", "loose_on_tight")
    for name, label in (("paa30", "hmm_sax PAA-30 (sim)"), ("paa30_chain", f"{chain} (sim)"),
                        ("baseline_rf", "window_rf (sim)")):
        lines.append(f"| {label} | " + " | ".join(_pct(c[name][k]) for k in keys) + " |")
    lines.append("| hmm_sax PAA-30 (paper) | " + " | ".join(_paper(k) for k in keys) + " |")
    lines += [
        "",
        f"### {n} random splits of the pooled series (tight and loose)",
        "",
        "| model | mean (sim) | sd over splits (sim) | sd over test series (sim) | mean (paper) | sd (paper) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, label in (("paa30", "hmm_sax PAA-30"), ("kmeans10", "hmm_sax k-means-10"), ("paa30_chain", chain),
                        ("baseline_rf", "window_rf")):
        s = sp[name]
        paper = (f"{_paper(f'splits.{name}.mean')} | {_paper(f'splits.{name}.sd')}" if f"splits.{name}.mean" in PAPER
                 else "— | —")
        lines.append(f"| {label} | {_pct(s['mean'])} | {_pct(s['sd'], 2)} | {_pct(s['series_sd'])} | {paper} |")
    lines += [
        "",
        "The paper gives two different sds for its 100 splits (1.38% in the text, 8.4% in Table 6) without "
        "saying what either is taken over; both sim spreads are shown.",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m experiments.seed004 --tight DIR --loose DIR [--splits N] [--out FILE]``:
    prints the figures as JSON; bad input is one line on stderr and exit 2."""
    ap = argparse.ArgumentParser(prog="python -m experiments.seed004", description=__doc__.splitlines()[0])
    ap.add_argument("--tight", required=True, type=Path, help="contact-campaign dataset at the tight clearance")
    ap.add_argument("--loose", required=True, type=Path, help="contact-campaign dataset at the loose clearance")
    ap.add_argument("--splits", type=int, default=100, help="random splits of the pooled series (default 100)")
    ap.add_argument("--seed", type=int, default=0, help="split seed (default 0)")
    ap.add_argument("--test-fraction", type=float, default=0.2, help="test share of the series (default 0.2)")
    ap.add_argument("--out", type=Path, default=None, help="also write the figures' JSON here")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the markdown section here")
    args = ap.parse_args(argv)
    if not 0.0 < args.test_fraction < 1.0:
        ap.error("--test-fraction must be between 0 and 1")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        figures, section = run(args.tight, args.loose, splits=args.splits, seed=args.seed,
                               test_fraction=args.test_fraction, log=log)
        text = write_outputs(figures, section, args.out, args.markdown, Seed004Error)
    except Seed004Error as exc:
        print(f"seed004: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
