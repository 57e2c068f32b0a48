"""Evaluation figures: accuracy, macro F1, exact match ratio (seed 002 eq. 15-16), confusion."""

from __future__ import annotations

import numpy as np
import pytest

import classifiers
from classifiers.metrics import evaluate, exact_match_ratio


def test_exact_match_ratio_is_the_fraction_of_exact_predictions() -> None:
    assert exact_match_ratio([0, 1, 2, 3], [0, 1, 0, 0]) == 0.5
    assert exact_match_ratio(["a"], ["a"]) == 1.0
    with pytest.raises(ValueError):
        exact_match_ratio([], [])
    with pytest.raises(ValueError):
        exact_match_ratio([1, 2], [1])


def test_evaluate_reports_confusion_and_per_class() -> None:
    X = np.array([[0.0], [0.1], [1.0], [1.1], [0.9]])
    model = classifiers.create("knn", n_neighbors=1, standardize=False).fit(X, ["a", "a", "b", "b", "b"])
    report = evaluate(model, np.array([[0.0], [1.0], [0.05], [1.05]]), ["a", "b", "b", "c"])
    assert report["accuracy"] == 0.5 and report["exact_match_ratio"] == 0.5
    assert report["confusion"]["labels"] == ["a", "b", "c"]  # an unknown label gets its own row
    assert report["confusion"]["matrix"] == [[1, 0, 0], [1, 1, 0], [0, 1, 0]]
    assert report["per_class"]["b"] == {"precision": 0.5, "recall": 0.5, "f1": 0.5, "support": 2}
    # macro F1 over the true labels a, b, c: (2/3 + 1/2 + 0) / 3
    assert report["f1_macro"] == pytest.approx((2 / 3 + 0.5 + 0) / 3)
