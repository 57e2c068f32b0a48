"""Classifiers used as transition guards: scikit-learn estimators with a fast guard path.

    import classifiers
    clf = classifiers.create("dnn", epochs=50).fit(X, y)    # X: (n, 12) dual F/T vectors
    classifiers.save(clf, "models/dual_ft")
    guard = classifiers.load("models/dual_ft")
    label, confidence = guard.predict_one(x)                 # x: (12,)

See ``docs/classifiers.md``. This package imports nothing else of petricell but the generic
:mod:`petri.registry`.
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

__all__ = [
    "CLASSIFIERS",
    "SEQUENCES",
    "WRENCH_CHANNELS",
    "ClassifierError",
    "ClassifierInputError",
    "DatasetError",
    "GuardClassifier",
    "GuardModel",
    "InputSpec",
    "ModelFormatError",
    "SequenceModel",
    "SeriesInputError",
    "Streamer",
    "UnknownClassifierError",
    "check_binding",
    "create",
    "default_features",
    "get",
    "load",
    "load_sequence",
    "model_type",
    "names",
    "register",
    "save",
    "save_sequence",
    "schema",
    "wrench_features",
]
