"""The base of every petricell classifier: a scikit-learn estimator with a guard's fast path.

A subclass trains in :meth:`GuardClassifier._fit` with whatever library it likes (torch,
scikit-learn) and leaves behind plain numpy arrays (:meth:`_weights`) from which
:meth:`_proba` computes probabilities. Those arrays are all that is saved, so a loaded model
predicts exactly as the fitted one did, and without pickle.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from classifiers.errors import ClassifierInputError, ModelFormatError
from classifiers.spec import InputSpec, default_features, split_feature

Label = Any  # str, int, float or bool: whatever the training labels were


class GuardClassifier(ClassifierMixin, BaseEstimator, ABC):
    """Common behaviour of all classifiers in :mod:`classifiers`.

    Subclasses define ``__init__`` with explicit keyword parameters (scikit-learn reads them
    from the signature), one of which is ``features``: the names ``sensor.channel`` of the
    input columns, or ``None`` for the names of a DataFrame's columns, else
    :func:`classifiers.spec.default_features`. They implement the four abstract hooks
    :meth:`_fit`, :meth:`_proba`, :meth:`_weights` and :meth:`_set_weights`; a class missing one
    cannot be instantiated.
    """

    #: Registry name, written to ``model.json`` as ``type``.
    kind: ClassVar[str] = ""
    #: Version of the weights layout of this type; a model saved with another one is refused.
    type_version: ClassVar[int] = 1
    #: The labels this type requires, if any (e.g. the five centering actions).
    required_labels: ClassVar[tuple[str, ...] | None] = None

    features: Sequence[str] | None

    # -- scikit-learn API --------------------------------------------------------------------

    def fit(self, X: Any, y: Any, **fit_params: Any) -> GuardClassifier:
        """Fit on ``X`` (n_samples, n_features) and labels ``y``; returns ``self``."""
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        classes, y_idx = np.unique(y, return_inverse=True)
        if len(classes) < 2:
            raise ValueError(
                f"{type(self).__name__} needs at least 2 classes to train, got 1 class: {classes[0]!r}"
            )
        if self.required_labels is not None:
            extra = sorted(str(c) for c in classes if c not in self.required_labels)
            if extra:
                raise ValueError(
                    f"{self.kind}: labels must be among {list(self.required_labels)}, got {extra}"
                )
        self.classes_ = classes
        self.input_spec_ = self._spec_for(X.shape[1])
        self._fit(X, y_idx.astype(np.intp), **fit_params)
        self._bind()
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities, shape (n_samples, n_classes), columns in ``classes_`` order."""
        check_is_fitted(self)
        return self._proba(self._check_rows(X))

    def predict(self, X: Any) -> np.ndarray:
        """The most probable class of each row (first class on a tie)."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]

    # -- guard API ---------------------------------------------------------------------------

    @property
    def input_spec(self) -> InputSpec:
        """What the classifier reads (fixed at fit time)."""
        check_is_fitted(self)
        return self.input_spec_

    @property
    def labels(self) -> list[Label]:
        """The labels it can output, as plain Python values, in ``classes_`` order."""
        check_is_fitted(self)
        return list(self.labels_)

    def predict_one(self, x: Any) -> tuple[Label, float]:
        """Classify one sample fast: returns ``(label, probability of that label)``.

        Skips scikit-learn's validation but checks the shape ``(n_features_in_,)`` and that
        every value is finite; raises :class:`ClassifierInputError` otherwise.
        """
        try:
            row = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ClassifierInputError(f"sample is not a numeric vector: {exc}") from None
        if row.shape != self._row_shape:
            raise ClassifierInputError(
                f"sample has shape {row.shape}, {type(self).__name__} expects {self._row_shape}"
            )
        # NaN and inf propagate through a float sum, which is 4x cheaper than np.isfinite here.
        if not math.isfinite(sum(row.tolist())):
            if not np.isfinite(row).all():
                raise ClassifierInputError("sample contains NaN or infinity")
            raise ClassifierInputError("sample values are too large (their sum overflows)")
        i, p = self._best_one(row)
        return self.labels_[i], p

    def predict_readings(
        self, readings: Mapping[str, Mapping[str, float] | Sequence[float]]
    ) -> tuple[Label, float]:
        """Classify sensor readings ``{sensor: wrench or {channel: value}}`` (see ``InputSpec.assemble``)."""
        return self.predict_one(self.input_spec.assemble(readings))

    # -- what subclasses implement ---------------------------------------------------------

    @abstractmethod
    def _fit(self, X: np.ndarray, y: np.ndarray, **fit_params: Any) -> None:
        """Train on finite float64 ``X`` and class indices ``y``; set the weight attributes."""

    @abstractmethod
    def _proba(self, X: np.ndarray) -> np.ndarray:
        """Probabilities for validated float64 rows, from the weight arrays only."""

    def _proba_one(self, row: np.ndarray) -> np.ndarray:
        """Probabilities of one validated row (override for speed)."""
        return self._proba(row[None, :])[0]

    def _best_one(self, row: np.ndarray) -> tuple[int, float]:
        """Index and probability of the most probable class of one validated row."""
        proba = self._proba_one(row)
        i = int(proba.argmax())
        return i, float(proba[i])

    @abstractmethod
    def _weights(self) -> dict[str, np.ndarray]:
        """The arrays that fully determine predictions (saved as the weights file)."""

    @abstractmethod
    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Restore from :meth:`_weights` output; raise ``ModelFormatError`` on wrong shapes."""

    def _scaling(self) -> dict[str, list[float]] | None:
        """Feature scaling applied before the model (stored in ``model.json``), if any."""
        return None

    def _set_scaling(self, scaling: Mapping[str, Any] | None) -> None:
        if scaling is not None:
            raise ModelFormatError(f"{self.kind} models take no feature scaling")

    # -- helpers -----------------------------------------------------------------------------

    def _spec_for(self, width: int) -> InputSpec:
        if self.features is not None:
            names = tuple(self.features)
            if len(names) != width:
                raise ValueError(f"features names {len(names)} columns but X has {width}")
        else:
            columns = getattr(self, "feature_names_in_", None)
            names = default_features(width)
            if columns is not None:
                try:
                    for c in columns:
                        split_feature(str(c))
                    names = tuple(str(c) for c in columns)
                except ValueError:
                    pass
        return InputSpec(names)

    def _check_rows(self, X: Any) -> np.ndarray:
        try:
            return validate_data(self, X, reset=False, dtype=np.float64)
        except ValueError as exc:
            raise ClassifierInputError(str(exc)) from None

    def _bind(self) -> None:
        """Prepare the fast path after fit or load."""
        self.labels_ = [c.item() if isinstance(c, np.generic) else c for c in self.classes_]
        self._row_shape = (self.n_features_in_,)

    def __sklearn_tags__(self):  # type: ignore[no-untyped-def]
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = False
        return tags


def layer_arrays(layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    """Dense layers ``[(W, b), ...]`` as the named arrays a model directory stores
    (``W0``, ``b0``, ``W1``, ...)."""
    out: dict[str, np.ndarray] = {}
    for i, (W, b) in enumerate(layers):
        out[f"W{i}"] = W
        out[f"b{i}"] = b
    return out


def check_shape(arrays: Mapping[str, np.ndarray], name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``arrays[name]`` if it exists with ``shape`` (``None`` = any size), else raise."""
    if name not in arrays:
        raise ModelFormatError(f"weights lack array {name!r}")
    a = arrays[name]
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True)):
        want = tuple("*" if s is None else s for s in shape)
        raise ModelFormatError(f"weights array {name!r} has shape {a.shape}, expected {want}")
    return a

