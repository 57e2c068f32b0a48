"""Decision tree and random forest baselines, trained by scikit-learn, run as flat arrays.

After fitting, every tree is copied into concatenated node arrays (feature, threshold, left,
right, leaf class distribution). Prediction walks all trees at once in numpy, so a saved model
is plain arrays and single-row inference avoids scikit-learn's per-call overhead (~3 ms for a
50-tree forest, field notes).

Leaves point to themselves (feature 0, threshold +inf), so walking ``depth`` steps from the
roots lands every tree on its leaf without per-tree branching.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import RandomForestClassifier as _SkForest
from sklearn.tree import DecisionTreeClassifier as _SkTree

from classifiers.base import GuardClassifier, check_shape
from classifiers.errors import ModelFormatError


def flatten_trees(trees: Sequence[Any], n_classes: int) -> dict[str, np.ndarray]:
    """Concatenate fitted scikit-learn trees (``estimator.tree_``) into flat arrays."""
    features, thresholds, lefts, rights, values, roots, depths = [], [], [], [], [], [], []
    offset = 0
    for tree in trees:
        t = tree.tree_
        n = t.node_count
        leaf = t.children_left == -1
        idx = np.arange(n) + offset
        lefts.append(np.where(leaf, idx, t.children_left + offset))
        rights.append(np.where(leaf, idx, t.children_right + offset))
        features.append(np.where(leaf, 0, t.feature))
        thresholds.append(np.where(leaf, np.inf, t.threshold))
        v = t.value[:, 0, :].astype(np.float64)
        if v.shape[1] != n_classes:
            raise ValueError(f"tree has {v.shape[1]} classes, expected {n_classes}")
        total = v.sum(axis=1, keepdims=True)
        values.append(np.divide(v, total, out=np.zeros_like(v), where=total > 0))
        roots.append(offset)
        depths.append(t.max_depth)
        offset += n
    return {
        "feature": np.concatenate(features).astype(np.int64),
        "threshold": np.concatenate(thresholds).astype(np.float64),
        "left": np.concatenate(lefts).astype(np.int64),
        "right": np.concatenate(rights).astype(np.int64),
        "value": np.concatenate(values),
        "roots": np.asarray(roots, dtype=np.int64),
        "depth": np.asarray([max(depths)], dtype=np.int64),
    }


class _FlatTrees(GuardClassifier):
    """Shared numpy evaluation of flattened trees."""

    #: arrays where +inf is part of the format (a leaf's threshold), for the loader's finite check
    infinite_ok: ClassVar[tuple[str, ...]] = ("threshold",)

    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        estimator = self._sklearn_estimator().fit(X, y)
        self.estimator_ = estimator
        trees = getattr(estimator, "estimators_", [estimator])
        self._set_weights(flatten_trees(trees, len(self.classes_)))

    @abstractmethod
    def _sklearn_estimator(self) -> Any:
        """The unfitted scikit-learn tree or forest this type trains."""

    def _weights(self) -> dict[str, np.ndarray]:
        return dict(self.tree_arrays_)

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        n = check_shape(arrays, "feature", (None,)).shape[0]
        k = len(self.classes_)
        a = {
            "feature": arrays["feature"].astype(np.intp),
            "threshold": check_shape(arrays, "threshold", (n,)).astype(np.float64),
            "left": check_shape(arrays, "left", (n,)).astype(np.intp),
            "right": check_shape(arrays, "right", (n,)).astype(np.intp),
            "value": check_shape(arrays, "value", (n, k)).astype(np.float64),
            "roots": check_shape(arrays, "roots", (None,)).astype(np.intp),
            "depth": check_shape(arrays, "depth", (1,)).astype(np.intp),
        }
        if n == 0 or a["roots"].size == 0:
            raise ModelFormatError("weights hold no tree")
        for name, hi in (("left", n), ("right", n), ("roots", n), ("feature", self.n_features_in_)):
            if a[name].min() < 0 or a[name].max() >= hi:
                raise ModelFormatError(f"weights array {name!r} has indices outside 0..{hi - 1}")
        if a["depth"][0] < 0 or a["depth"][0] > n:
            raise ModelFormatError("weights array 'depth' is out of range")
        self.tree_arrays_ = a
        self._feature, self._threshold = a["feature"], a["threshold"]
        self._left, self._right, self._value = a["left"], a["right"], a["value"]
        self._roots, self._depth = a["roots"], int(a["depth"][0])
        self._n_trees = a["roots"].size

    def _walk(self, X32: np.ndarray) -> np.ndarray:
        """Leaf index of every (row, tree): shape (n_rows, n_trees)."""
        node = np.broadcast_to(self._roots, (X32.shape[0], self._n_trees)).copy()
        rows = np.arange(X32.shape[0])[:, None]
        for _ in range(self._depth):
            go_left = X32[rows, self._feature[node]] <= self._threshold[node]
            node = np.where(go_left, self._left[node], self._right[node])
        return node

    def _proba(self, X: np.ndarray) -> np.ndarray:
        # scikit-learn trees compare float32 inputs against their thresholds: do the same.
        X32 = X.astype(np.float32).astype(np.float64)
        leaves = self._walk(X32)
        return self._value[leaves].mean(axis=1)

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        x = row.astype(np.float32).astype(np.float64)
        node = self._roots
        feature, threshold, left, right = self._feature, self._threshold, self._left, self._right
        for _ in range(self._depth):
            node = np.where(x[feature[node]] <= threshold[node], left[node], right[node])
        return self._value[node].mean(axis=0)


class RandomForestClassifier(_FlatTrees):
    """Random forest (scikit-learn's training), evaluated as flat numpy arrays.

    Parameters are scikit-learn's; defaults: 50 trees (as measured in the field notes), square
    root feature subsets, fully grown trees, ``random_state=0``.
    """

    kind = "random_forest"

    def __init__(
        self,
        n_estimators: int = 50,
        criterion: str = "gini",
        max_depth: int | None = None,
        min_samples_split: int = 2,
        min_samples_leaf: int = 1,
        max_features: str | int | float | None = "sqrt",
        bootstrap: bool = True,
        random_state: int = 0,
        n_jobs: int = 1,
        features: Sequence[str] | None = None,
    ) -> None:
        self.n_estimators = n_estimators
        self.criterion = criterion
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.min_samples_leaf = min_samples_leaf
        self.max_features = max_features
        self.bootstrap = bootstrap
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.features = features

    def _sklearn_estimator(self) -> _SkForest:
        return _SkForest(
            n_estimators=self.n_estimators,
            criterion=self.criterion,
            max_depth=self.max_depth,
            min_samples_split=self.min_samples_split,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            bootstrap=self.bootstrap,
            random_state=self.random_state,
            n_jobs=self.n_jobs,
        )


class DecisionTreeClassifier(_FlatTrees):
    """A single CART tree (scikit-learn's training), evaluated as flat numpy arrays."""

    kind = "decision_tree"

    def __init__(
        self,
        criterion: str = "gini",
        max_depth: int | None = None,
        min_samples_split: int = 2,
        min_samples_leaf: int = 1,
        max_features: str | int | float | None = None,
        random_state: int = 0,
        features: Sequence[str] | None = None,
    ) -> None:
        self.criterion = criterion
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.min_samples_leaf = min_samples_leaf
        self.max_features = max_features
        self.random_state = random_state
        self.features = features

    def _sklearn_estimator(self) -> _SkTree:
        return _SkTree(
            criterion=self.criterion,
            max_depth=self.max_depth,
            min_samples_split=self.min_samples_split,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            random_state=self.random_state,
        )
