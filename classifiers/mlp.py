"""Multi-layer perceptron baseline (seed 002 Table 3): scikit-learn's training, numpy inference."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPClassifier as _SkMLP

from classifiers.base import GuardClassifier, check_shape, layer_arrays
from classifiers.errors import ModelFormatError
from classifiers.scaling import StandardScaling


def _relu(a: np.ndarray) -> np.ndarray:
    return np.maximum(a, 0.0)


def _logistic(a: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-a))


def _identity(a: np.ndarray) -> np.ndarray:
    return a


# Module-level functions, not lambdas, so a fitted model stays picklable for sklearn tooling.
_ACTIVATIONS = {"relu": _relu, "tanh": np.tanh, "logistic": _logistic, "identity": _identity}


class MLPClassifier(StandardScaling, GuardClassifier):
    """scikit-learn's ``MLPClassifier`` (default hidden (100,), relu, adam), run in numpy.

    ``standardize`` scales inputs first (as scikit-learn recommends for MLPs). A binary
    problem has one logistic output unit, as in scikit-learn.
    """

    kind = "mlp"

    def __init__(
        self,
        hidden_layer_sizes: Sequence[int] = (100,),
        activation: str = "relu",
        alpha: float = 1e-4,
        learning_rate_init: float = 1e-3,
        max_iter: int = 200,
        batch_size: int | str = "auto",
        random_state: int = 0,
        standardize: bool = True,
        features: Sequence[str] | None = None,
    ) -> None:
        self.hidden_layer_sizes = hidden_layer_sizes
        self.activation = activation
        self.alpha = alpha
        self.learning_rate_init = learning_rate_init
        self.max_iter = max_iter
        self.batch_size = batch_size
        self.random_state = random_state
        self.standardize = standardize
        self.features = features

    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}")
        Xs = self._learn_scaling(X)
        estimator = _SkMLP(
            hidden_layer_sizes=tuple(self.hidden_layer_sizes),
            activation=self.activation,
            alpha=self.alpha,
            learning_rate_init=self.learning_rate_init,
            max_iter=self.max_iter,
            batch_size=self.batch_size,
            random_state=self.random_state,
        )
        with warnings.catch_warnings():
            # Not converging within max_iter is a normal outcome of a baseline's budget.
            warnings.simplefilter("ignore", ConvergenceWarning)
            estimator.fit(Xs, y)
        self.estimator_ = estimator
        self.n_iter_ = int(estimator.n_iter_)
        self.layers_ = [
            (np.asarray(W, dtype=np.float64), np.asarray(b, dtype=np.float64))
            for W, b in zip(estimator.coefs_, estimator.intercepts_, strict=True)
        ]
        self._prepare()

    def _prepare(self) -> None:
        self._act = _ACTIVATIONS[self.activation]
        self._binary = self.layers_[-1][0].shape[1] == 1

    def _proba(self, X: np.ndarray) -> np.ndarray:
        h = self._apply_scaling(X)
        for W, b in self.layers_[:-1]:
            h = self._act(h @ W + b)
        W, b = self.layers_[-1]
        z = h @ W + b
        if self._binary:
            p = 1.0 / (1.0 + np.exp(-z))
            return np.concatenate([1.0 - p, p], axis=-1)
        z = z - z.max(axis=-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=-1, keepdims=True)

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        return self._proba(row)

    def _weights(self) -> dict[str, np.ndarray]:
        return layer_arrays(self.layers_)

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        if self.activation not in _ACTIVATIONS:
            raise ModelFormatError(f"unknown activation {self.activation!r}")
        n_out = 1 if len(self.classes_) == 2 else len(self.classes_)
        sizes = [self.n_features_in_, *map(int, self.hidden_layer_sizes), n_out]
        expected = {f"{p}{i}" for i in range(len(sizes) - 1) for p in "Wb"}
        if set(arrays) != expected:
            raise ModelFormatError(f"weights arrays are {sorted(arrays)}, expected {sorted(expected)}")
        self.layers_ = [
            (
                check_shape(arrays, f"W{i}", (a, b)).astype(np.float64),
                check_shape(arrays, f"b{i}", (b,)).astype(np.float64),
            )
            for i, (a, b) in enumerate(itertools.pairwise(sizes))
        ]
        self._prepare()
