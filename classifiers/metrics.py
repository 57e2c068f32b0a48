"""Evaluation of a classifier on labelled data: the figures of seed 002 Tables 3 and 4."""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.metrics import confusion_matrix, f1_score, precision_recall_fscore_support


def exact_match_ratio(y_true: Any, y_pred: Any) -> float:
    """Seed 002 eq. 15-16: the fraction of samples whose prediction equals the label.

    For single-label classification this is the accuracy; the paper reports it for the
    validation sets (Table 4) and accuracy for the 70/30 test split (Table 3).
    """
    y_true, y_pred = np.asarray(y_true), np.asarray(y_pred)
    if y_true.shape != y_pred.shape or y_true.ndim != 1 or y_true.size == 0:
        raise ValueError(f"need two equal-length non-empty label vectors, got {y_true.shape} and {y_pred.shape}")
    return float(np.mean(y_true == y_pred))


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def evaluate(model: Any, X: Any, y: Any) -> dict[str, Any]:
    """Accuracy, macro F1, exact match ratio, per-class figures and confusion matrix.

    Labels of ``y`` the model does not know count as errors and get a row of their own.
    """
    y = np.asarray(y)
    pred = model.predict(X)
    labels = list(model.classes_)
    labels += [v for v in np.unique(y) if v not in set(labels)]
    labels_arr = np.asarray(labels)
    precision, recall, f1, support = precision_recall_fscore_support(
        y, pred, labels=labels_arr, zero_division=0
    )
    cm = confusion_matrix(y, pred, labels=labels_arr)
    return {
        "n_samples": int(y.size),
        "accuracy": float(np.mean(pred == y)),
        "f1_macro": float(f1_score(y, pred, labels=np.unique(y), average="macro", zero_division=0)),
        "exact_match_ratio": exact_match_ratio(y, pred),
        "per_class": {
            str(_plain(label)): {
                "precision": float(p),
                "recall": float(r),
                "f1": float(f),
                "support": int(s),
            }
            for label, p, r, f, s in zip(labels, precision, recall, f1, support, strict=True)
        },
        "confusion": {
            "labels": [_plain(v) for v in labels],
            "rows": "true label",
            "columns": "predicted label",
            "matrix": cm.tolist(),
        },
    }
