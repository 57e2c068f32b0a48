"""k-nearest-neighbours baseline (seed 002 Table 3), brute force in numpy.

The model is the (standardised) training set itself: predictions are the vote fractions of
the ``n_neighbors`` nearest training rows (Euclidean), ties in distance broken by training
order, ties in votes by the first class, as scikit-learn's ``KNeighborsClassifier`` does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from classifiers.base import GuardClassifier, check_shape
from classifiers.errors import ModelFormatError
from classifiers.scaling import StandardScaling


class KNeighborsClassifier(StandardScaling, GuardClassifier):
    """Majority vote of the ``n_neighbors`` nearest training samples.

    Parameters
    ----------
    n_neighbors: number of neighbours (scikit-learn's default 5).
    weights: ``"uniform"`` votes or ``"distance"`` (inverse distance) votes.
    standardize: compare standardised features (N and Nm have different scales).
    features: names of the input columns.
    """

    kind = "knn"

    def __init__(
        self,
        n_neighbors: int = 5,
        weights: str = "uniform",
        standardize: bool = True,
        features: Sequence[str] | None = None,
    ) -> None:
        self.n_neighbors = n_neighbors
        self.weights = weights
        self.standardize = standardize
        self.features = features

    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        if int(self.n_neighbors) != self.n_neighbors or self.n_neighbors < 1:
            raise ValueError(f"n_neighbors must be a positive integer, got {self.n_neighbors!r}")
        if self.weights not in ("uniform", "distance"):
            raise ValueError(f"weights must be 'uniform' or 'distance', got {self.weights!r}")
        self.samples_ = self._learn_scaling(X)
        self.sample_labels_ = y.astype(np.int64)
        self._prepare()

    def _prepare(self) -> None:
        self._k = min(int(self.n_neighbors), len(self.samples_))
        self._sq = (self.samples_**2).sum(axis=1)
        self._y = self.sample_labels_.astype(np.intp)

    def _votes(self, d2: np.ndarray, nearest: np.ndarray) -> np.ndarray:
        n_classes = len(self.classes_)
        labels = self._y[nearest]  # (n, k)
        if self.weights == "uniform":
            w = np.ones(labels.shape)
        else:
            dist = np.sqrt(np.take_along_axis(d2, nearest, axis=1))
            exact = dist == 0
            w = np.where(exact.any(axis=1, keepdims=True), exact.astype(float), 1.0 / np.where(exact, 1, dist))
        votes = np.zeros((labels.shape[0], n_classes))
        np.add.at(votes, (np.arange(labels.shape[0])[:, None], labels), w)
        return votes / votes.sum(axis=1, keepdims=True)

    def _proba(self, X: np.ndarray) -> np.ndarray:
        Z = self._apply_scaling(X)
        d2 = (Z**2).sum(axis=1)[:, None] - 2.0 * Z @ self.samples_.T + self._sq[None, :]
        np.maximum(d2, 0.0, out=d2)
        nearest = np.argsort(d2, axis=1, kind="stable")[:, : self._k]
        return self._votes(d2, nearest)

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        z = self._apply_scaling(row)
        diff = self.samples_ - z
        d2 = np.einsum("ij,ij->i", diff, diff)
        if self._k < d2.size:
            part = np.argpartition(d2, self._k - 1)[: self._k]
            # argpartition does not keep training order among equal distances: re-sort them.
            nearest = part[np.lexsort((part, d2[part]))]
            cutoff = d2[nearest[-1]]
            tied = np.flatnonzero(d2 == cutoff)
            if tied.size > 1:
                nearest = np.concatenate([nearest[d2[nearest] < cutoff], tied])[: self._k]
        else:
            nearest = np.argsort(d2, kind="stable")
        return self._votes(d2[None, :], nearest[None, :])[0]

    def _weights(self) -> dict[str, np.ndarray]:
        return {"samples": self.samples_, "labels": self.sample_labels_}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        samples = check_shape(arrays, "samples", (None, self.n_features_in_)).astype(np.float64)
        labels = check_shape(arrays, "labels", (samples.shape[0],))
        if samples.shape[0] == 0:
            raise ModelFormatError("weights array 'samples' is empty")
        if labels.min() < 0 or labels.max() >= len(self.classes_):
            raise ModelFormatError("weights array 'labels' has class indices out of range")
        self.samples_ = samples
        self.sample_labels_ = labels.astype(np.int64)
        self._prepare()
