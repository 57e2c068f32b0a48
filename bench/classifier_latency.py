"""Single-row inference latency of every classifier: petricell's predict_one vs the library it
was trained with, on the same rows.

Peers: torch (the DNNs' own network, forward on a 1-row tensor), scikit-learn
(``predict`` on a 1-row array: forest, tree, k-NN, MLP). The threshold model has no library
peer; it is compared with its own scikit-learn-validated ``predict`` path.

Data: 2056 synthetic dual F/T samples (the size of seed 002's data set, ``classifiers.synthetic``),
8 error positions (5 actions for the centering DNN); 70% to train. The DNNs train for a few
epochs only: latency does not depend on the weights' values.

    .venv/bin/python bench/classifier_latency.py [--calls 5000] [--repeats 3] [--models threshold,dnn]

``pct`` (hierarchical PCT forest, 50 trees) runs on ``bench.pct_vs_clus.synthetic_pih`` (1000
rows x 30 features, 47 classes; 80% to train) against scikit-learn's RandomForestClassifier(50)
trained on the same rows' leaf labels, ``predict`` on one row; its goal is a ratio (>= 10x).

Prints JSON: per model, p50/p99/mean in microseconds for ours and the peer, the p99 ratio
peer/ours, the goal for ours (p99) and whether it was met.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch
from sklearn.neighbors import KNeighborsClassifier

import classifiers
from classifiers.dnn import CENTERING_ACTIONS
from classifiers.synthetic import error_position_wrenches

GOAL_P99_US = {
    "threshold": 10,
    "dnn": 50,
    "centering_dnn": 50,
    "random_forest": 250,
    "decision_tree": 250,
    "knn": None,
    "mlp": None,
    "pct": None,
}
#: goals stated as peer/ours p99 ratios
GOAL_RATIO = {"pct": 10.0}


def timings(fn: Callable[[np.ndarray], object], rows: np.ndarray, calls: int) -> dict[str, float]:
    for i in range(min(500, calls)):
        fn(rows[i % len(rows)])
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        row = rows[i % len(rows)]
        t = clock()
        fn(row)
        out[i] = clock() - t
    us = out / 1000.0
    return {"p50_us": round(float(np.percentile(us, 50)), 2), "p99_us": round(float(np.percentile(us, 99)), 2), "mean_us": round(float(us.mean()), 2)}


def peer_for(name: str, model, X_train: np.ndarray, y_train: np.ndarray) -> tuple[str, Callable]:
    if name in ("dnn", "centering_dnn"):
        net = model.network_.eval()
        mean, scale = model.mean_, model.scale_

        def torch_one(x: np.ndarray) -> object:
            with torch.no_grad():
                z = torch.from_numpy(((x - mean) / scale).astype(np.float32))[None, :]
                return int(torch.softmax(net(z), dim=1).argmax())

        return f"torch {torch.__version__} forward, 1-row tensor", torch_one
    if name == "pct":
        from sklearn.ensemble import RandomForestClassifier

        sk = RandomForestClassifier(n_estimators=50, random_state=0, n_jobs=1).fit(X_train, y_train)
        return "sklearn RandomForestClassifier(50).predict, 1 row (same rows, leaf labels)", lambda x: sk.predict(x[None, :])
    if name in ("random_forest", "decision_tree"):
        sk = model.estimator_
        return f"sklearn {type(sk).__name__}.predict, 1 row", lambda x: sk.predict(x[None, :])
    if name == "mlp":
        sk = model.estimator_
        return "sklearn MLPClassifier.predict, 1 row (standardised input)", lambda x: sk.predict(model._apply_scaling(x)[None, :])
    if name == "knn":
        sk = KNeighborsClassifier(n_neighbors=5).fit(model._apply_scaling(X_train), y_train)
        return "sklearn KNeighborsClassifier.predict, 1 row", lambda x: sk.predict(model._apply_scaling(x)[None, :])
    return "petricell ThresholdClassifier.predict (sklearn-validated batch path), 1 row", lambda x: model.predict(x[None, :])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="timed calls per repeat")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per side (default 3)")
    parser.add_argument("--models", default=",".join(GOAL_P99_US), help="comma-separated subset (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {}
    chosen = [m for m in args.models.split(",") if m]
    unknown = sorted(set(chosen) - set(GOAL_P99_US))
    if unknown:
        parser.error(f"unknown models {unknown}")
    for name in chosen:
        labels = CENTERING_ACTIONS if name == "centering_dnn" else tuple(range(8))
        if name == "pct":
            from bench.pct_vs_clus import synthetic_pih

            X, y = synthetic_pih(1000, 30, seed=0)
            order = np.random.default_rng(0).permutation(len(X))
            X, y, features = X[order], y[order], None
            n_train = int(0.8 * len(X))
        else:
            X, y, features = error_position_wrenches(2056 // len(labels), labels=labels, seed=0)
            n_train = int(0.7 * len(X))
        params = {"epochs": 5} if "dnn" in name else {}
        model = classifiers.create(name, features=features, **params).fit(X[:n_train], y[:n_train])
        rows = X[n_train:]
        peer_name, peer = peer_for(name, model, X[:n_train], y[:n_train])
        # Repeats alternate ours and the peer; each side reports its least-disturbed repeat
        # (lowest p99): on this shared 2-core machine a repeat can catch another process's
        # time slice (~4 ms stalls), which says nothing about either implementation.
        runs_ours, runs_peer = [], []
        for _ in range(args.repeats):
            runs_ours.append(timings(model.predict_one, rows, args.calls))
            runs_peer.append(timings(peer, rows, args.calls))
        ours = min(runs_ours, key=lambda r: r["p99_us"]) | {"p99_us_all_repeats": [r["p99_us"] for r in runs_ours]}
        theirs = min(runs_peer, key=lambda r: r["p99_us"]) | {"p99_us_all_repeats": [r["p99_us"] for r in runs_peer]}
        goal = GOAL_P99_US[name]
        results[name] = {
            "ours": {"what": "predict_one (numpy; threshold: plain floats)", **ours},
            "peer": {"what": peer_name, **theirs},
            "ratio_p99_peer_over_ours": round(theirs["p99_us"] / ours["p99_us"], 2),
            "ratio_p50_peer_over_ours": round(theirs["p50_us"] / ours["p50_us"], 2),
            "goal_p99_us": goal,
            "meets_goal": None if goal is None else ours["p99_us"] < goal,
        }
        if name in GOAL_RATIO:
            ratio = results[name]["ratio_p99_peer_over_ours"]
            results[name] |= {"goal_ratio_p99": GOAL_RATIO[name], "meets_goal": ratio >= GOAL_RATIO[name]}
        if name == "random_forest":
            results[name]["trees"] = int(model.tree_arrays_["roots"].size)
            results[name]["max_depth"] = int(model.tree_arrays_["depth"][0])
    print(json.dumps({"benchmark": "classifier_latency", "calls": args.calls, "repeats": args.repeats, "python": platform.python_version(), "features": 12, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
