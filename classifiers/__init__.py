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
    "make",
    "model_type",
    "names",
    "register",
    "save",
    "save_sequence",
    "schema",
    "wrench_features",
]
