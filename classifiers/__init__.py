"""Classifiers used as transition guards: scikit-learn estimators with a fast guard path.

    import classifiers
    clf = classifiers.create("dnn", epochs=50).fit(X, y)    # X: (n, 12) dual F/T vectors
    classifiers.save(clf, "models/dual_ft")
    guard = classifiers.load("models/dual_ft")
    label, confidence = guard.predict_one(x)                 # x: (12,)

See ``docs/classifiers.md``. This package imports nothing else of petricell but the generic
:mod:`petri.registry`.

The camera's part masks come from :class:`MaskNet` (:mod:`classifiers.segmentation`, a
feature extractor rather than a guard: ``from classifiers import MaskNet, class_map``); its
names are resolved on first use, so that ``import classifiers`` does not import torch.
"""

import importlib
from typing import Any

from classifiers.base import GuardClassifier
from classifiers.binding import GuardModel, check_binding
from classifiers.errors import (
    ClassifierError,
    ClassifierInputError,
    DatasetError,
    ModelFormatError,
    UnknownClassifierError,
)
from classifiers.registry import CLASSIFIERS, create, get, names, register, schema
from classifiers.sequence import (
    SEQUENCES,
    SequenceModel,
    SeriesInputError,
    Streamer,
    load_sequence,
    model_type,
    save_sequence,
)
from classifiers.spec import WRENCH_CHANNELS, InputSpec, default_features, wrench_features
from classifiers.storage import load, save


def make(kind: str, /, **params: object) -> GuardClassifier | SequenceModel:
    """A new model of type ``kind`` with ``params``: a sequence model (:data:`SEQUENCES`,
    ``hmm_sax``, ``cnn_lstm``, ``window_rf``) or a snapshot classifier (:data:`CLASSIFIERS`);
    :class:`UnknownClassifierError` naming both lists for a type neither has."""
    if isinstance(kind, str) and kind in SEQUENCES:
        return SEQUENCES.create(kind, **params)
    if isinstance(kind, str) and kind in CLASSIFIERS:
        return CLASSIFIERS.create(kind, **params)
    raise UnknownClassifierError(f"no classifier or sequence model {kind!r} (classifiers: "
                                 f"{', '.join(CLASSIFIERS.names())}; sequence models: {', '.join(SEQUENCES.names())})")


#: names of modules that import torch, loaded when first asked for
_LAZY = {name: "classifiers.segmentation" for name in ("ImageInputError", "MaskNet", "class_map", "mask_iou")}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'classifiers' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = [
    "CLASSIFIERS",
    "SEQUENCES",
    "WRENCH_CHANNELS",
    "ClassifierError",
    "ClassifierInputError",
    "DatasetError",
    "GuardClassifier",
    "GuardModel",
    "ImageInputError",
    "InputSpec",
    "MaskNet",
    "ModelFormatError",
    "SequenceModel",
    "SeriesInputError",
    "Streamer",
    "UnknownClassifierError",
    "check_binding",
    "class_map",
    "create",
    "default_features",
    "get",
    "load",
    "load_sequence",
    "make",
    "mask_iou",
    "model_type",
    "names",
    "register",
    "save",
    "save_sequence",
    "schema",
    "wrench_features",
]
