"""The threshold classifier of seed 002 (eq. 7, Table 2): one box mu +/- sigma per class.

For each class and each selected feature (by default the moments Mx and My of every sensor),
``lim_inf = mu - sigma`` and ``lim_sup = mu + sigma`` over that class's training samples.
A sample belongs to the classes whose box contains it on every selected feature.

Tie/none rule (the paper does not give one): if several boxes contain the sample, or none does,
the answer is the class whose box centre ``mu`` is nearest in sigma units,
``d_c = sum_j ((x_j - mu_cj) / sigma_cj)^2``, among the containing classes if any, else among
all. ``predict_proba`` is ``softmax(-d_c / 2)`` over those candidates (0 for the others), so
its argmax is the prediction. Equal distances go to the first class in ``classes_``.

This is a weak baseline on purpose: the paper reports 22% (one sensor) and 31% (two sensors)
accuracy for it against 91% / 98% for the DNN (Table 3), because the per-class boxes of
Mx/My overlap heavily (classes 0, 6 and 7 in Table 2 are almost the same box).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from classifiers.base import GuardClassifier, check_shape
from classifiers.errors import ModelFormatError
from classifiers.spec import split_feature


class ThresholdClassifier(GuardClassifier):
    """Per-class mu +/- k sigma boxes on selected channels (seed 002 eq. 7).

    Parameters
    ----------
    channels:
        Channels used (on every sensor), default the moments ``("mx", "my")`` as in Table 2;
        ``None`` uses all input features.
    k:
        Box half-width in standard deviations (eq. 7: 1).
    features:
        Names of the input columns (see :class:`GuardClassifier`).
    """

    kind = "threshold"

    def __init__(
        self,
        channels: Sequence[str] | None = ("mx", "my"),
        k: float = 1.0,
        features: Sequence[str] | None = None,
    ) -> None:
        self.channels = channels
        self.k = k
        self.features = features

    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        if not self.k > 0:
            raise ValueError(f"k must be > 0, got {self.k}")
        if self.channels is None:
            columns = np.arange(X.shape[1])
        else:
            wanted = set(self.channels)
            columns = np.array(
                [i for i, f in enumerate(self.input_spec_.features) if split_feature(f)[1] in wanted],
                dtype=np.intp,
            )
            if columns.size == 0:
                raise ValueError(
                    f"no input feature has a channel in {sorted(wanted)}: features are "
                    f"{list(self.input_spec_.features)} (use channels=None for all)"
                )
        n_classes = len(self.classes_)
        mu = np.empty((n_classes, columns.size))
        sigma = np.empty((n_classes, columns.size))
        for c in range(n_classes):
            rows = X[y == c][:, columns]
            mu[c] = rows.mean(axis=0)
            sigma[c] = rows.std(axis=0)
        self.columns_ = columns
        self.mu_ = mu
        self.sigma_ = sigma
        self._prepare()

    @property
    def limits_(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lim_inf, lim_sup)``, each (n_classes, n_columns), as in Table 2."""
        return self.mu_ - self.k * self.sigma_, self.mu_ + self.k * self.sigma_

    def _prepare(self) -> None:
        positive = self.sigma_ > 0
        # A zero-spread feature makes a point box and its distance is measured unscaled.
        self._inv_sigma = np.where(positive, 1.0 / np.where(positive, self.sigma_, 1.0), 1.0)
        self._k2 = np.where(positive, float(self.k) ** 2, 0.0)
        # The single-row path's boxes as plain floats: per class, (column, mu, 1/sigma, k^2).
        cols = self.columns_.tolist()
        self._boxes = [list(zip(cols, mu, inv, k2, strict=True))
                       for mu, inv, k2 in zip(self.mu_.tolist(), self._inv_sigma.tolist(),
                                              np.broadcast_to(self._k2, self.mu_.shape).tolist(), strict=True)]

    # Box test: ((x - mu) / sigma)^2 <= k^2 on every column, the same expression in both paths
    # so that predict_one and predict agree to the last bit.

    def _proba(self, X: np.ndarray) -> np.ndarray:
        z = (X[:, self.columns_][:, None, :] - self.mu_) * self._inv_sigma  # (n, classes, m)
        z2 = z * z
        inside = (z2 <= self._k2).all(axis=2)
        d = z2.sum(axis=2)
        candidates = np.where(inside.any(axis=1, keepdims=True), inside, True)
        score = np.where(candidates, -0.5 * d, -np.inf)
        score -= score.max(axis=1, keepdims=True)
        e = np.exp(score)
        return e / e.sum(axis=1, keepdims=True)

    def _best_one(self, row: np.ndarray) -> tuple[int, float]:
        # plain floats: a handful of columns and classes is several times cheaper in Python
        # than in numpy's per-call overhead; the same operations in the same order as _proba
        v = row.tolist()
        inside: list[int] = []
        d: list[float] = []
        for c, boxes in enumerate(self._boxes):
            total = 0.0
            ok = True
            for col, mu, inv, k2 in boxes:
                z = (v[col] - mu) * inv
                z2 = z * z
                total += z2
                if z2 > k2:
                    ok = False
            d.append(total)
            if ok:
                inside.append(c)
        if len(inside) == 1:
            return inside[0], 1.0
        candidates: Sequence[int] = inside or range(len(d))
        best = min(candidates, key=d.__getitem__)
        dmin = d[best]
        return best, 1.0 / sum(math.exp(-0.5 * (d[c] - dmin)) for c in candidates)

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        return self._proba(row[None, :])[0]

    def _weights(self) -> dict[str, np.ndarray]:
        return {"columns": self.columns_.astype(np.int64), "mu": self.mu_, "sigma": self.sigma_}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        columns = check_shape(arrays, "columns", (None,))
        m = columns.shape[0]
        k = len(self.classes_)
        self.mu_ = check_shape(arrays, "mu", (k, m)).astype(np.float64)
        self.sigma_ = check_shape(arrays, "sigma", (k, m)).astype(np.float64)
        if m == 0 or columns.min() < 0 or columns.max() >= self.n_features_in_:
            raise ModelFormatError(f"weights array 'columns' out of range 0..{self.n_features_in_ - 1}")
        self.columns_ = columns.astype(np.intp)
        self._prepare()
