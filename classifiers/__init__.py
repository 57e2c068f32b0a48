"""Classifiers used as transition guards: estimators, features, training, evaluation."""
