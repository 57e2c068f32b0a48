"""``window_rf``: the strong simple baseline of issue 17, a random forest on windowed statistics.

Every sample is described by the mean and the standard deviation of each channel over the
trailing window that ends at it (``window_s``; the first samples repeat the series' first
sample to fill it), and a random forest (:class:`classifiers.trees.RandomForestClassifier`:
scikit-learn's training, flat numpy trees for inference) labels it. Causal by construction:
the offline prediction is the streamed one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

import numpy as np

from classifiers.errors import ModelFormatError
from classifiers.sequence import DEFAULT_RATE_HZ, SequenceModel, StreamCore
from classifiers.trees import RandomForestClassifier


def window_stats(x: np.ndarray, width: int) -> np.ndarray:
    """``(T, 2C)``: per sample, the mean then the sd of each channel over the ``width`` samples
    ending at it; ``x`` holds ``width - 1`` samples of history before the first output."""
    win = np.lib.stride_tricks.sliding_window_view(x, width, axis=0)  # (T, C, width)
    mean = win.mean(axis=2)
    sd = np.sqrt(((win - mean[:, :, None]) ** 2).mean(axis=2))
    return np.hstack([mean, sd])


class WindowRFModel(SequenceModel):
    """Random forest on trailing-window mean and sd per channel (the issue's baseline).

    Parameters
    ----------
    sample_rate_hz: rate of the series (default: the cell's F/T rate).
    window_s: the trailing window.
    n_estimators, max_depth, min_samples_leaf: the forest's.
    max_train_samples: training rows kept (every k-th sample of the series), for speed.
    random_state: seed of the forest.
    features: ``sensor.channel`` names of the columns.
    """

    kind = "window_rf"
    offline_zero_phase = False
    # a leaf's threshold is +inf in the forest's arrays (classifiers.trees): finite elsewhere
    infinite_ok: ClassVar[tuple[str, ...]] = ("rf_threshold",)

    def __init__(
        self,
        sample_rate_hz: float = DEFAULT_RATE_HZ,
        window_s: float = 0.1,
        n_estimators: int = 50,
        max_depth: int | None = None,
        min_samples_leaf: int = 1,
        max_train_samples: int = 20000,
        random_state: int = 0,
        features: Sequence[str] | None = None,
    ) -> None:
        self.sample_rate_hz = sample_rate_hz
        self.window_s = window_s
        self.n_estimators = n_estimators
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.max_train_samples = max_train_samples
        self.random_state = random_state
        self.features = features

    def _width(self) -> int:
        if not self.window_s > 0:
            raise ValueError(f"window_s must be > 0, got {self.window_s}")
        return max(1, round(float(self.window_s) * self.model_rate_hz()))

    def _stats(self, x: np.ndarray) -> np.ndarray:
        w = self._width()
        return window_stats(np.vstack([np.repeat(x[:1], w - 1, axis=0), x]), w)

    def _forest(self) -> RandomForestClassifier:
        return RandomForestClassifier(n_estimators=self.n_estimators, max_depth=self.max_depth,
                                      min_samples_leaf=self.min_samples_leaf, random_state=self.random_state)

    def _fit(self, series: list[np.ndarray], labels: list[np.ndarray]) -> None:
        F = np.vstack([self._stats(x) for x in series])
        y = np.concatenate(labels)
        step = max(1, int(np.ceil(len(F) / max(1, int(self.max_train_samples)))))
        forest = self._forest()
        forest.fit(F[::step], self.classes_[y[::step]])
        # the forest's classes are those present after subsampling: map them to ours
        present = np.searchsorted(self.classes_, forest.classes_)
        arrays = dict(forest.tree_arrays_)
        value = np.zeros((len(arrays["value"]), len(self.classes_)))
        value[:, present] = arrays["value"]
        arrays["value"] = value
        self._set_weights({f"rf_{k}": v for k, v in arrays.items()})

    def _proba(self, series: list[np.ndarray]) -> list[np.ndarray]:
        return [self.forest_._proba(self._stats(x)) for x in series]

    def _core(self) -> StreamCore:
        return _WindowCore(self)

    def _weights(self) -> dict[str, np.ndarray]:
        return {f"rf_{k}": v for k, v in self.forest_.tree_arrays_.items()}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        inner = {k[3:]: v for k, v in arrays.items() if k.startswith("rf_")}
        if len(inner) != len(arrays):
            raise ModelFormatError(f"weights arrays must all be rf_*, got {sorted(arrays)}")
        forest = self._forest()
        forest.classes_ = np.arange(len(self.classes_))
        forest.n_features_in_ = 2 * self.n_features_in_
        forest._set_weights(inner)
        self.forest_ = forest


class _WindowCore(StreamCore):
    def __init__(self, m: WindowRFModel) -> None:
        self.m = m
        self.w = m._width()
        self.history: np.ndarray | None = None

    def current(self) -> tuple[int, float]:
        return 0, 0.0  # nothing seen yet: no state (confidence 0)

    def feed(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.history is None:
            self.history = np.repeat(x[:1], self.w - 1, axis=0)
        ext = np.vstack([self.history, x])
        p = self.m.forest_._proba(window_stats(ext, self.w))
        self.history = ext[len(ext) - (self.w - 1):] if self.w > 1 else ext[:0]
        return p.argmax(axis=1), p.max(axis=1)
