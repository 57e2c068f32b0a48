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
import json
import math
import time
from typing import Any

import numpy as np
from sklearn.model_selection import train_test_split

from classifiers.pct import PCTClassifier, pih_hierarchy
from experiments.clus import level_accuracy, pooled_auprc, run_clus, up_the_hierarchy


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
        if "skipped" in r or "failed" in r:
            why = r.get("skipped") or r["failed"]
            print(f"{name:6} {'skipped' if 'skipped' in r else 'failed'}: {why}")
            report[name] = {"level_accuracy": None, "skipped": why}
            continue
        acc = level_accuracy(h, r["P"], yte)
        auprc = pooled_auprc(h, r["P"], yte)
        print(f"{name:7} {acc[0]:8.3f} {acc[1]:8.3f} {acc[2]:8.3f} {auprc:7.3f} {r['fit_s']:8.2f} {r['predict_s']:10.3f}")
        report[name] = {"level_accuracy": acc, "auprc": auprc, "fit_s": r["fit_s"], "predict_s": r["predict_s"]}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
