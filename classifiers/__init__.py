"""Classifiers used as transition guards: scikit-learn estimators with a fast guard path.

    import classifiers
    clf = classifiers.make("dnn", epochs=50).fit(X, y)      # X: (n, 12) dual F/T vectors
    classifiers.save(clf, "models/dual_ft")
    guard = classifiers.load("models/dual_ft")
    label, confidence = guard.predict_one(x)                 # x: (12,)

See ``docs/classifiers.md``. This package imports nothing else of petricell.
"""

from classifiers.base import GuardClassifier
from classifiers.binding import GuardModel, check_binding
from classifiers.errors import (
    ClassifierError,
    ClassifierInputError,
    DatasetError,
    ModelFormatError,
    UnknownClassifierError,
)
from classifiers.registry import ENTRY_POINT_GROUP, available, get, make, register
from classifiers.spec import WRENCH_CHANNELS, InputSpec, default_features, wrench_features
from classifiers.storage import load, save

__all__ = [
    "ENTRY_POINT_GROUP",
    "WRENCH_CHANNELS",
    "ClassifierError",
    "ClassifierInputError",
    "DatasetError",
    "GuardClassifier",
    "GuardModel",
    "InputSpec",
    "ModelFormatError",
    "UnknownClassifierError",
    "available",
    "check_binding",
    "default_features",
    "get",
    "load",
    "make",
    "register",
    "save",
    "wrench_features",
]
