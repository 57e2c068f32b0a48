"""``pct`` against CLUS (the reference implementation of PCT ensembles) on the same data.

Both learn a random forest of predictive clustering trees for hierarchical multi-label
classification with seed 000's settings (50 trees, class weights w0^depth with w0 = 0.75,
floor(sqrt(features)) + 1 features per node, bootstrap, the same minimal leaf size) on one
synthetic peg-in-hole-like data set, and are scored the same way:

- per-level accuracy: the label path is read from each model's per-class probabilities with
  one rule (from level 1, always descend to the most probable child), and level k is right
  when the path's first k classes are the true ones (examples whose true path reaches k);
- pooled AUPRC: average precision over all (example, class) pairs (micro-averaged);
- training time and batch prediction time of the test set (CLUS: the JVM runs, files
  included, as pyclus drives it).

CLUS comes from the PyPI package ``pyclus`` 1.0.1 (the jar and a Python wrapper; ``bench``
extra) and needs a Java runtime; where either is missing, its row says why and the bench still
prints pct's.

    .venv/bin/python bench/pct_vs_clus.py [--rows 1000] [--features 30] [--seed 0]
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import shutil
import time
from typing import Any

import numpy as np
from sklearn.metrics import average_precision_score
from sklearn.model_selection import train_test_split

from classifiers.pct import Hierarchy, PCTClassifier, pih_hierarchy


def synthetic_pih(rows: int, n_features: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seed 000's PiH cases (none; x/y, +/-, 1..10 mm), a fifth of the rows successes.

    Informative columns, like the paper's features, see the error through noise: a contact
    point that saturates beyond the hole's chamfer (F/T), a mask centre that moves with the
    error and a difference area that grows with its magnitude (vision); the rest is noise.
    """
    rng = np.random.default_rng(seed)
    cases = [(f"{a}/{a}{s}/{m}", a, (1 if s == "+" else -1) * m) for a in "xy" for s in "+-" for m in range(1, 11)]
    n_none = rows // 5
    labels = ["none"] * n_none + [cases[i % len(cases)][0] for i in range(rows - n_none)]
    X = rng.normal(0, 1, (rows, n_features))
    for r, label in enumerate(labels):
        ex = ey = 0.0
        if label != "none":
            _, axis, e = next(c for c in cases if c[0] == label)
            ex, ey = (e, 0.0) if axis == "x" else (0.0, e)
        X[r, 0] = np.clip(ex, -4, 4) + rng.normal(0, 0.4)  # contact rx (mm): saturates
        X[r, 1] = np.clip(ey, -4, 4) + rng.normal(0, 0.4)
        X[r, 2] = 45 - 0.3 * (abs(ex) + abs(ey)) + rng.normal(0, 0.5)  # contact rz
        X[r, 3] = 320 + 3.0 * ex + rng.normal(0, 2.0)  # peg mask centre (px)
        X[r, 4] = 240 + 3.0 * ey + rng.normal(0, 2.0)
        X[r, 5] = 40 * (abs(ex) + abs(ey)) + rng.normal(0, 25)  # positive difference area (px)
    return X, np.asarray(labels)


def level_accuracy(h: Hierarchy, P: np.ndarray, truth: np.ndarray) -> list[float]:
    """Per-level accuracy of the full-descent path of probabilities ``P`` (module doc)."""
    pred = [h.nodes[h.descend(p, 0.0)[-1]].split("/") for p in P.tolist()]
    true = [t.split("/") for t in truth]
    out = []
    for k in range(1, h.max_depth + 1):
        hits = [p[:k] == t[:k] for p, t in zip(pred, true, strict=True) if len(t) >= k]
        out.append(float(np.mean(hits)) if hits else math.nan)
    return out


def pooled_auprc(h: Hierarchy, P: np.ndarray, truth: np.ndarray) -> float:
    """Average precision over every (example, class) pair."""
    return float(average_precision_score(h.label_matrix(list(truth)).ravel(), P.ravel()))


def _clus_name(path: str) -> str:
    # CLUS reads class names from ARFF: keep them alphanumeric
    return path.replace("+", "p").replace("-", "n")


#: with CLUS's default Ensemble Optimize = Yes, the predictions pyclus 1.0.1 drives come back all
#: zero on this data (measured); Optimize = No writes the forest's probabilities
CLUS_EXTRA: dict[str, Any] = {"Ensemble_Optimize": "No"}


def up_the_hierarchy(h: Hierarchy, P: np.ndarray) -> np.ndarray:
    """Each class at least the sum of its children's probabilities, children first.

    CLUS's probabilities, as pyclus 1.0.1 gets them here, put the whole mass on the leaf
    classes and leave their ancestors at 0 (measured: an ``x/x+/1`` row reads ``x`` = 0); for
    single-path labels an ancestor's probability is the sum of its children's, which this
    restores so that the path rule can read CLUS's output at all."""
    P = P.copy()
    for i in sorted(range(len(h)), key=lambda i: -int(h.depth[i])):
        if h.children[i]:
            P[:, i] = np.maximum(P[:, i], P[:, h.children[i]].sum(axis=1))
    return P


def run_clus(h: Hierarchy, Xtr: np.ndarray, ytr: np.ndarray, Xte: np.ndarray, *, trees: int, k: int,
             min_leaf: int, seed: int) -> dict[str, Any]:
    """Train and test CLUS through pyclus; ``{"skipped": reason}`` where it cannot run."""
    if shutil.which("java") is None:
        return {"skipped": "no Java runtime (java not on PATH): install a JRE (e.g. openjdk-17-jre-headless)"}
    try:
        # imported by name: the distribution is pyclus, the module clus (an optional bench peer)
        hmlc = importlib.import_module("clus.models.hmlc.classes")
    except ImportError:
        return {"skipped": "pyclus is not installed: pip install -r bench/requirements.txt"}
    except Exception as exc:  # pyclus runs `java -version` on import
        return {"skipped": f"pyclus cannot start Java: {exc}"}

    names: list[str] = []

    class Ensemble(hmlc.HMLCEnsemble):  # type: ignore[name-defined,misc]
        """Reads CLUS's prediction file itself: pyclus 1.0.1 drops the class names and
        refuses the file's extra columns (a class attribute) with some settings."""

        def _read_predictions(self, pred_file: str) -> dict[str, list[list[Any]]]:
            with open(pred_file) as f:
                lines = f.read().splitlines()
            attrs = [ln.split(None, 1)[1].rsplit(None, 1) for ln in lines if ln.upper().startswith("@ATTRIBUTE")]
            start = next(i for i, ln in enumerate(lines) if ln.strip().upper() == "@DATA") + 1
            cols = [i for i, (name, kind) in enumerate(attrs) if "-p-" in name and kind.lower() == "numeric"]
            names[:] = [attrs[i][0].split("-p-", 1)[1] for i in cols]
            rows = [ln.split(",") for ln in lines[start:] if ln.strip()]
            return {"forest": [[float(r[i]) for i in cols] for r in rows]}

    model = Ensemble(n_trees=trees, feature_subset=k, min_leaf_size=min_leaf, random_state=seed, verbose=0,
                     ensemble_method="RForest", Hierarchical_WType="ExpAvgParentWeight",
                     Hierarchical_WParam=0.75, **CLUS_EXTRA)
    t0 = time.perf_counter()
    model.fit(Xtr.tolist(), [[_clus_name(p)] for p in ytr], hierarchy_shape="Tree",
              hierarchy=[_clus_name(n) for n in h.nodes])
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = model.predict(Xte.tolist())
    predict_s = time.perf_counter() - t0
    key = "forest"
    raw = np.asarray(out[key], dtype=np.float64)
    order = [h.index[n] for n in (next(p for p in h.nodes if _clus_name(p) == c) for c in names)]
    P = np.zeros((raw.shape[0], len(h)))
    P[:, order] = raw
    return {"P": P, "fit_s": fit_s, "predict_s": predict_s, "model": key}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1000)
    ap.add_argument("--features", type=int, default=30)
    ap.add_argument("--trees", type=int, default=50)
    ap.add_argument("--min-leaf", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    h = pih_hierarchy()
    X, y = synthetic_pih(args.rows, args.features, args.seed)
    Xtr, Xte, ytr, yte = train_test_split(X, y, test_size=0.2, random_state=args.seed, stratify=y)
    k = math.isqrt(args.features) + 1
    print(f"data: {len(ytr)} train / {len(yte)} test rows, {args.features} features, {len(h)} classes; "
          f"{args.trees} trees, {k} features per node, w0 = 0.75, min leaf {args.min_leaf}")

    rows: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    pct = PCTClassifier(n_estimators=args.trees, max_features=k, min_samples_leaf=args.min_leaf,
                        hierarchy=h.nodes, random_state=args.seed).fit(Xtr, ytr)
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    P = pct.predict_proba(Xte)
    rows["pct"] = {"P": P, "fit_s": fit_s, "predict_s": time.perf_counter() - t0}
    rows["clus"] = run_clus(h, Xtr, ytr, Xte, trees=args.trees, k=k, min_leaf=args.min_leaf, seed=args.seed)
    if "P" in rows["clus"]:
        rows["clus_up"] = {**rows["clus"], "P": up_the_hierarchy(h, rows["clus"]["P"])}

    report: dict[str, Any] = {}
    print("clus_up: CLUS's probabilities with each ancestor set to the sum of its children (see up_the_hierarchy)")
    print(f"{'model':7} {'level 1':>8} {'level 2':>8} {'level 3':>8} {'AUPRC':>7} {'train s':>8} {'predict s':>10}")
    for name, r in rows.items():
        if "skipped" in r:
            print(f"{name:6} skipped: {r['skipped']}")
            report[name] = {"level_accuracy": None, "skipped": r["skipped"]}
            continue
        acc = level_accuracy(h, r["P"], yte)
        auprc = pooled_auprc(h, r["P"], yte)
        print(f"{name:7} {acc[0]:8.3f} {acc[1]:8.3f} {acc[2]:8.3f} {auprc:7.3f} {r['fit_s']:8.2f} {r['predict_s']:10.3f}")
        report[name] = {"level_accuracy": acc, "auprc": auprc, "fit_s": r["fit_s"], "predict_s": r["predict_s"]}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
