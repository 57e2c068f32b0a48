"""Train and evaluate classifiers on datasets, writing JSON reports and PNG plots.

The engine of ``cell train`` and ``cell eval``; usable from Python and ``make report`` too.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.model_selection import train_test_split

from classifiers import registry, safeload, storage
from classifiers.base import GuardClassifier
from classifiers.dataset import Dataset
from classifiers.errors import ClassifierError, DatasetError
from classifiers.metrics import evaluate
from classifiers.plots import plot_confusion, plot_training_curve
from classifiers.spec import split_feature
from petri.durable import atomic_write_bytes


def select_features(dataset: Dataset, features: Sequence[str]) -> np.ndarray:
    """The columns of ``dataset.X`` named ``features``, in that order."""
    index = {name: i for i, name in enumerate(dataset.features)}
    missing = [f for f in features if f not in index]
    if missing:
        raise DatasetError(f"{dataset.path}: dataset has no feature(s) {missing} (it has {list(dataset.features)})")
    return dataset.X[:, [index[f] for f in features]]


def features_of_sensors(dataset: Dataset, sensors: Sequence[str] | None) -> tuple[str, ...]:
    """The dataset's features from ``sensors`` (all features if ``None``)."""
    if not sensors:
        return dataset.features
    chosen = tuple(f for f in dataset.features if split_feature(f)[0] in set(sensors))
    known = {split_feature(f)[0] for f in dataset.features}
    unknown = sorted(set(sensors) - known)
    if unknown:
        raise DatasetError(f"{dataset.path}: dataset has no sensor(s) {unknown} (it has {sorted(known)})")
    return chosen


def train(
    model_name: str,
    dataset: Dataset,
    out: str | os.PathLike[str],
    *,
    params: Mapping[str, Any] | None = None,
    test_fraction: float = 0.3,
    seed: int = 0,
    sensors: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Fit ``model_name`` on a stratified ``1 - test_fraction`` split, save it to ``out``, report.

    Writes ``out/model.json``, ``out/weights.npz``, ``out/train_report.json``,
    ``out/confusion.png`` and, for models that record one, ``out/training_curve.png``.
    Returns the report.
    """
    if not 0 <= test_fraction < 1:
        raise ClassifierError(f"test fraction must be in [0, 1), got {test_fraction}")
    params = dict(params or {})
    if params.get("features") is not None:
        # named columns (e.g. only the moments): ``--param features=[...]`` selects them
        named = params.pop("features")
        if not isinstance(named, list | tuple) or not named or not all(isinstance(f, str) for f in named):
            raise ClassifierError(f"features must be a non-empty list of feature names, got {named!r}")
        features = tuple(f for f in named if sensors is None or split_feature(f)[0] in set(sensors))
        if not features:
            raise ClassifierError(f"none of the features {list(named)} is from the sensors {list(sensors or [])}")
    else:
        params.pop("features", None)
        features = features_of_sensors(dataset, sensors)
    X = select_features(dataset, features)
    y = dataset.y
    labels, counts = np.unique(y, return_counts=True)
    if len(labels) < 2:
        raise DatasetError(f"{dataset.path}: needs samples of at least 2 labels to train, has {len(labels)}")
    if test_fraction > 0:
        stratify = y if counts.min() >= 2 else None
        try:
            X_tr, X_te, y_tr, y_te = train_test_split(
                X, y, test_size=test_fraction, random_state=seed, stratify=stratify
            )
        except ValueError as exc:
            raise DatasetError(f"{dataset.path}: cannot split {len(y)} samples {test_fraction:.0%} for testing: {exc}") from None
    else:
        X_tr, y_tr, X_te, y_te = X, y, None, None
    model = registry.CLASSIFIERS.create(model_name, features=features, **params)
    fit_params: dict[str, Any] = {}
    if getattr(model, "accepts_eval_set", False) and X_te is not None:
        fit_params["eval_set"] = (X_te, y_te)
    started = time.perf_counter()
    try:
        model.fit(X_tr, y_tr, **fit_params)
    except (ValueError, TypeError) as exc:
        raise ClassifierError(f"{model_name}: training failed: {exc}") from None
    fit_seconds = time.perf_counter() - started
    target = Path(out)
    report: dict[str, Any] = {
        "model": {"type": model.kind, "path": str(target), "params": storage.describe(model)["params"]},
        "dataset": _dataset_summary(dataset),
        "features": list(features),
        "split": {"test_fraction": test_fraction, "seed": seed, "n_train": len(y_tr), "n_test": 0 if y_te is None else len(y_te)},
        "fit_seconds": round(fit_seconds, 3),
        "train": evaluate(model, X_tr, y_tr),
        "test": None if X_te is None else evaluate(model, X_te, y_te),
    }
    files: dict[str, bytes] = {}
    history = getattr(model, "history_", None)
    if history:
        report["history"] = history
        files["training_curve.png"] = plot_training_curve(history, title=f"{model.kind} on {dataset.manifest['name']}")
    shown = report["test"] or report["train"]
    files["confusion.png"] = plot_confusion(
        shown["confusion"]["matrix"],
        shown["confusion"]["labels"],
        title=f"{model.kind}: {'test' if report['test'] else 'training'} set, accuracy {shown['accuracy']:.3f}",
    )
    files["train_report.json"] = _json_bytes(report)
    # a few held-out rows: storage.load refuses the model if it answers them all alike
    files[safeload.VALIDATION_FILE] = safeload.validation_sample(X_tr if X_te is None else X_te,
                                                                 y_tr if y_te is None else y_te)
    # Model, report and plots land together or not at all.
    storage.save(model, target, extra_files=files)
    return report


def evaluate_dataset(model: GuardClassifier, dataset: Dataset, out: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Evaluate a fitted model on a dataset (columns picked by feature name).

    With ``out``, writes ``out/eval_report.json`` and ``out/confusion.png``.
    """
    X = select_features(dataset, model.input_spec.features)
    if len(dataset) == 0:
        raise DatasetError(f"{dataset.path}: dataset has no samples to evaluate")
    report: dict[str, Any] = {
        "model": {"type": model.kind, "labels": model.labels},
        "dataset": _dataset_summary(dataset),
        "features": list(model.input_spec.features),
        "evaluation": evaluate(model, X, dataset.y),
    }
    if out is not None:
        target = Path(out)
        target.mkdir(parents=True, exist_ok=True)
        ev = report["evaluation"]
        png = plot_confusion(
            ev["confusion"]["matrix"],
            ev["confusion"]["labels"],
            title=f"{model.kind} on {dataset.manifest['name']}: exact match {ev['exact_match_ratio']:.3f}",
        )
        _write_atomic(target / "confusion.png", png)
        _write_atomic(target / "eval_report.json", _json_bytes(report))
    return report


def _dataset_summary(dataset: Dataset) -> dict[str, Any]:
    m = dataset.manifest
    return {"path": str(dataset.path), "name": m["name"], "task": m["task"], "n_samples": m["n_samples"], "counts": m["counts"]}


def _json_bytes(data: Any) -> bytes:
    return (json.dumps(data, indent=2) + "\n").encode("utf-8")


def _write_atomic(path: Path, data: bytes) -> None:
    # a unique temporary name, fsynced, renamed, the directory fsynced (was a fixed
    # ".<name>.tmp", never fsynced: two evaluations at once wrote into each other)
    atomic_write_bytes(path, data)
