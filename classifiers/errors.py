"""The error types of :mod:`classifiers`.

Every failure a user (or the controller) can cause is one of these, with a one-line message
naming the file and key, or the input, at fault. :class:`ClassifierInputError` is the one a guard
catches at predict time: the guard then fails safe (the transition does not fire).
"""

from __future__ import annotations


class ClassifierError(Exception):
    """Base of every error raised by :mod:`classifiers`."""


class ClassifierInputError(ClassifierError, ValueError):
    """A sample given to ``predict``/``predict_one``/``predict_readings`` is unusable.

    Wrong width, NaN/inf, a missing or unknown sensor, a non-numeric value. A subclass of
    ``ValueError`` so that scikit-learn tooling treats it as the usual input error.
    """


class ModelFormatError(ClassifierError):
    """A model directory cannot be loaded: missing or truncated ``model.json``, unknown type,
    wrong array shapes, weights whose sha256 disagrees with ``model.json``."""


class DatasetError(ClassifierError):
    """A dataset directory is malformed, or an append to it would make it so."""


class UnknownClassifierError(ClassifierError, KeyError):
    """``classifiers.create`` (or ``get``) was asked for a name that no classifier registered."""

    def __str__(self) -> str:  # KeyError quotes its message; ours is a sentence
        return str(self.args[0]) if self.args else ""
