"""The DNNs of seed 002: trained with torch, run in numpy.

``dnn`` (section 3.5, 4.5): the dual F/T vector of eq. 8 (12 inputs; 6 with one sensor),
hidden layers 24-48-48-24 with tanh, softmax over the classes (the 8 error positions),
categorical cross-entropy, Adam, inputs standardised with the training set's mu and sigma
(eq. 13). ``centering_dnn`` (section 3.5, 3.7, Table 1): the same network over the five
centering actions.

Training uses torch; at the end the weights are copied into numpy arrays and every prediction,
before and after saving, runs in numpy (a 12-24-48-48-24-8 MLP costs ~20 us per row in numpy
against ~44 us in torch, field notes).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from classifiers.base import GuardClassifier, check_shape, layer_arrays
from classifiers.errors import ModelFormatError
from classifiers.scaling import StandardScaling
from classifiers.torchutil import threads


def _relu(a: np.ndarray) -> np.ndarray:
    return np.maximum(a, 0.0)


_ACTIVATIONS = {"tanh": (torch.nn.Tanh, np.tanh), "relu": (torch.nn.ReLU, _relu)}

#: The five actions of the centering DNN in the cell's frame, in Table 1 pattern order.
#: Seed 002 inserts along -Y with the error plane X-Z; our cell inserts along world -z with the
#: plane x/y. With the right-handed map paper (X, Y, Z) -> ours (x, z, -y):
#: pattern 1 +X -> "+x", 2 -X -> "-x", 3 +Z -> "-y", 4 -Z -> "+y", 5 -Y (insert) -> "insert".
CENTERING_ACTIONS: tuple[str, ...] = ("+x", "-x", "-y", "+y", "insert")
#: Table 1 pattern number of each action.
TABLE1_PATTERN: dict[str, int] = {a: i + 1 for i, a in enumerate(CENTERING_ACTIONS)}




class DNNClassifier(StandardScaling, GuardClassifier):
    """Fully connected classifier of seed 002 (default 12-24-48-48-24-n, tanh, softmax).

    Parameters
    ----------
    hidden_layer_sizes: units of each hidden layer.
    activation: ``"tanh"`` (the paper) or ``"relu"``.
    epochs: passes over the training data (paper: 180).
    learning_rate: Adam step size.
    batch_size: mini-batch size.
    validation_fraction: held out of ``X`` (stratified) to record validation accuracy per epoch
        in ``history_``; 0 trains on all of ``X``. ``fit(X, y, eval_set=(Xv, yv))`` records on
        a given set instead. Either way, training never sees the held-out rows.
    random_state: seed of weight init, shuffling and the split (same seed -> same model).
    n_threads: torch threads during training (small: the machine is shared).
    standardize: eq. 13 standardisation with the training set's mean and std.
    features: names of the input columns.
    """

    kind = "dnn"
    #: ``fit`` takes ``eval_set=(X, y)`` to record held-out curves in ``history_``.
    accepts_eval_set = True

    def __init__(
        self,
        hidden_layer_sizes: Sequence[int] = (24, 48, 48, 24),
        activation: str = "tanh",
        epochs: int = 180,
        learning_rate: float = 1e-3,
        batch_size: int = 32,
        validation_fraction: float = 0.0,
        random_state: int = 0,
        n_threads: int = 1,
        standardize: bool = True,
        features: Sequence[str] | None = None,
    ) -> None:
        self.hidden_layer_sizes = hidden_layer_sizes
        self.activation = activation
        self.epochs = epochs
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.validation_fraction = validation_fraction
        self.random_state = random_state
        self.n_threads = n_threads
        self.standardize = standardize
        self.features = features

    # -- training --------------------------------------------------------------------------

    def _fit(
        self, X: np.ndarray, y: np.ndarray, eval_set: tuple[Any, Any] | None = None, **fit_params: Any
    ) -> None:
        if fit_params:
            raise TypeError(f"unexpected fit parameters {sorted(fit_params)}")
        self._check_params()
        X_val = y_val = None
        if eval_set is not None:
            X_val, y_val = self._encode_eval_set(eval_set)
        elif self.validation_fraction > 0:
            from sklearn.model_selection import train_test_split

            counts = np.bincount(y)
            stratify = y if counts.min() >= 2 else None
            X, X_val, y, y_val = train_test_split(
                X, y, test_size=self.validation_fraction, random_state=self.random_state, stratify=stratify
            )
        Xs = self._learn_scaling(X)
        with threads(self.n_threads):
            network = self._train(Xs, y, None if X_val is None else self._apply_scaling(X_val), y_val)
        self.network_ = network
        self.layers_ = [
            (
                np.ascontiguousarray(m.weight.detach().numpy().T, dtype=np.float64),
                m.bias.detach().numpy().astype(np.float64),
            )
            for m in network
            if isinstance(m, torch.nn.Linear)
        ]
        self._prepare()

    def _check_params(self) -> None:
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}")
        sizes = tuple(self.hidden_layer_sizes)
        if not sizes or any(int(s) != s or s < 1 for s in sizes):
            raise ValueError(f"hidden_layer_sizes must be positive integers, got {sizes}")
        for name in ("epochs", "batch_size", "n_threads"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")
        if not 0 <= self.validation_fraction < 1:
            raise ValueError(f"validation_fraction must be in [0, 1), got {self.validation_fraction}")

    def _encode_eval_set(self, eval_set: tuple[Any, Any]) -> tuple[np.ndarray, np.ndarray]:
        X_val = np.asarray(eval_set[0], dtype=np.float64)
        labels = np.asarray(eval_set[1])
        if X_val.ndim != 2 or X_val.shape[1] != self.n_features_in_ or len(X_val) != len(labels):
            raise ValueError(f"eval_set X has shape {X_val.shape}, expected (n, {self.n_features_in_})")
        if not np.isfinite(X_val).all():
            raise ValueError("eval_set X contains NaN or infinity")
        idx = np.searchsorted(self.classes_, labels)
        idx = np.clip(idx, 0, len(self.classes_) - 1)
        if not (self.classes_[idx] == labels).all():
            raise ValueError("eval_set has labels that are not in the training labels")
        return X_val, idx.astype(np.intp)

    def _train(
        self, X: np.ndarray, y: np.ndarray, X_val: np.ndarray | None, y_val: np.ndarray | None
    ) -> torch.nn.Sequential:
        act = _ACTIVATIONS[self.activation][0]
        sizes = [X.shape[1], *map(int, self.hidden_layer_sizes)]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self.random_state))
            modules: list[torch.nn.Module] = []
            for a, b in itertools.pairwise(sizes):
                modules += [torch.nn.Linear(a, b), act()]
            modules.append(torch.nn.Linear(sizes[-1], len(self.classes_)))
            network = torch.nn.Sequential(*modules)
        generator = torch.Generator().manual_seed(int(self.random_state))
        optimizer = torch.optim.Adam(network.parameters(), lr=float(self.learning_rate))
        loss_fn = torch.nn.CrossEntropyLoss()  # softmax + categorical cross-entropy (eq. 11-12)
        Xt = torch.from_numpy(X.astype(np.float32))
        yt = torch.from_numpy(y.astype(np.int64))
        Xv = None if X_val is None else torch.from_numpy(X_val.astype(np.float32))
        yv = None if y_val is None else torch.from_numpy(y_val.astype(np.int64))
        history: dict[str, list[float]] = {"train_loss": [], "train_accuracy": []}
        if Xv is not None:
            history.update(val_loss=[], val_accuracy=[])
        batch = int(self.batch_size)
        for _ in range(int(self.epochs)):
            network.train()
            order = torch.randperm(len(Xt), generator=generator)
            for start in range(0, len(Xt), batch):
                idx = order[start : start + batch]
                optimizer.zero_grad()
                loss = loss_fn(network(Xt[idx]), yt[idx])
                loss.backward()
                optimizer.step()
            network.eval()
            with torch.no_grad():
                for prefix, xs, ys in (("train", Xt, yt), ("val", Xv, yv)):
                    if xs is None:
                        continue
                    logits = network(xs)
                    history[f"{prefix}_loss"].append(float(loss_fn(logits, ys)))
                    history[f"{prefix}_accuracy"].append(float((logits.argmax(1) == ys).float().mean()))
        self.history_ = history
        return network

    # -- numpy inference -------------------------------------------------------------------

    def _prepare(self) -> None:
        self._act = _ACTIVATIONS[self.activation][1]
        self._hidden = self.layers_[:-1]
        self._out = self.layers_[-1]
        if self.mean_ is not None:
            # Fold eq. 13 into the first layer: ((x - mu) / s) W + b = x (W / s) + (b - (mu / s) W)
            W, b = self.layers_[0]
            W1 = W / self.scale_[:, None]
            b1 = b - (self.mean_ / self.scale_) @ W
            self._first = (W1, b1)
        else:
            self._first = self.layers_[0]

    def _forward(self, X: np.ndarray) -> np.ndarray:
        W, b = self._first
        h = X @ W + b
        if len(self.layers_) == 1:
            z = h
        else:
            h = self._act(h)
            for W, b in self._hidden[1:]:
                h = self._act(h @ W + b)
            W, b = self._out
            z = h @ W + b
        z = z - z.max(axis=-1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(axis=-1, keepdims=True)

    def _proba(self, X: np.ndarray) -> np.ndarray:
        return self._forward(X)

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        return self._forward(row)

    def _weights(self) -> dict[str, np.ndarray]:
        return layer_arrays(self.layers_)

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        self._check_params()
        sizes = [self.n_features_in_, *map(int, self.hidden_layer_sizes), len(self.classes_)]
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


class CenteringDNNClassifier(DNNClassifier):
    """The second DNN of seed 002: F/T vector -> one of :data:`CENTERING_ACTIONS` (Table 1).

    Same network and parameters as :class:`DNNClassifier`; training labels must be a subset of
    ``("+x", "-x", "-y", "+y", "insert")``.
    """

    kind = "centering_dnn"
    required_labels = CENTERING_ACTIONS
