"""Per-feature standardisation (seed 002 eq. 13) shared by the models that use it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from classifiers.errors import ModelFormatError


class StandardScaling:
    """Mixin: ``mean_`` and ``scale_`` of the training set, stored in ``model.json``.

    The host class has a ``standardize`` parameter (bool) and ``n_features_in_``.
    """

    standardize: bool
    mean_: np.ndarray | None
    scale_: np.ndarray | None

    def _learn_scaling(self, X: np.ndarray) -> np.ndarray:
        """Learn mean/std from ``X`` (if ``standardize``) and return ``X`` scaled."""
        if not self.standardize:
            self.mean_ = self.scale_ = None
            return X
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        scale[~(scale > 0)] = 1.0  # a constant column: leave it centred, unscaled
        self.mean_, self.scale_ = mean, scale
        return (X - mean) / scale

    def _apply_scaling(self, X: np.ndarray) -> np.ndarray:
        if self.mean_ is None:
            return X
        return (X - self.mean_) / self.scale_

    def _scaling(self) -> dict[str, list[float]] | None:
        if self.mean_ is None:
            return None
        return {"method": "standard", "mean": self.mean_.tolist(), "scale": self.scale_.tolist()}

    def _set_scaling(self, scaling: Mapping[str, Any] | None) -> None:
        if not self.standardize:
            if scaling is not None:
                raise ModelFormatError("scaling given but parameter standardize is false")
            self.mean_ = self.scale_ = None
            return
        if scaling is None or scaling.get("method") != "standard":
            raise ModelFormatError("key 'scaling' must be {'method': 'standard', 'mean': [...], 'scale': [...]}")
        n = self.n_features_in_  # type: ignore[attr-defined]
        try:
            mean = np.asarray(scaling["mean"], dtype=np.float64)
            scale = np.asarray(scaling["scale"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFormatError(f"key 'scaling': {exc}") from None
        if mean.shape != (n,) or scale.shape != (n,):
            raise ModelFormatError(
                f"key 'scaling': mean/scale have shapes {mean.shape}/{scale.shape}, expected ({n},)"
            )
        if not (np.isfinite(mean).all() and np.isfinite(scale).all() and (scale > 0).all()):
            raise ModelFormatError("key 'scaling': mean/scale must be finite and scale > 0")
        self.mean_, self.scale_ = mean, scale
