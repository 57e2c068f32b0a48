"""Predict-time input checks and the guard's fast path (predict_one, predict_readings)."""

from __future__ import annotations

import numpy as np
import pytest

import classifiers
from classifiers import ClassifierInputError
from classifiers.synthetic import error_position_wrenches

NAMES = ["threshold", "dnn", "centering_dnn", "random_forest", "decision_tree", "knn", "mlp"]


@pytest.fixture(scope="module")
def models():
    out = {}
    for name in NAMES:
        labels = ("+x", "-x", "-y", "+y", "insert") if name == "centering_dnn" else tuple(range(8))
        X, y, features = error_position_wrenches(10, labels=labels, moment_noise_nm=0.005)
        params = {"epochs": 5} if "dnn" in name else {}
        out[name] = (classifiers.create(name, features=features, **params).fit(X, y), X)
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (lambda X: X[:, :11], "11 features"),
        (lambda X: np.where(np.arange(12) == 3, np.nan, X), "NaN"),
        (lambda X: np.where(np.arange(12) == 0, np.inf, X), "infinity"),
    ],
)
def test_predict_rejects_bad_batches(models, name: str, bad, message: str) -> None:
    model, X = models[name]
    with pytest.raises(ClassifierInputError, match=message):
        model.predict(bad(X[:4]))
    with pytest.raises(ClassifierInputError, match=message):
        model.predict_proba(bad(X[:4]))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (lambda x: x[:6], r"shape \(6,\)"),
        (lambda x: x[None, :], r"shape \(1, 12\)"),
        (lambda x: np.where(np.arange(12) == 5, np.nan, x), "NaN or infinity"),
        (lambda x: np.where(np.arange(12) == 5, -np.inf, x), "NaN or infinity"),
        (lambda x: ["a"] * 12, "not a numeric vector"),
        (lambda x: np.full(12, 1e308), "too large"),
    ],
)
def test_predict_one_rejects_bad_samples(models, name: str, bad, message: str) -> None:
    model, X = models[name]
    with pytest.raises(ClassifierInputError, match=message):
        model.predict_one(bad(X[0]))


@pytest.mark.parametrize("name", NAMES)
def test_predict_one_matches_predict(models, name: str) -> None:
    model, X = models[name]
    proba = model.predict_proba(X)
    pred = model.predict(X)
    for i in range(len(X)):
        label, confidence = model.predict_one(X[i])
        assert label == pred[i]
        assert confidence == pytest.approx(proba[i].max(), rel=1e-12, abs=1e-12)
        assert type(label) in (int, str)  # plain Python values, for guard comparisons


def test_input_error_is_a_value_error() -> None:
    assert issubclass(ClassifierInputError, ValueError)


def test_predict_readings_builds_the_vector_by_sensor_name(models) -> None:
    model, X = models["dnn"]
    x = X[0]
    as_sequences = {"wrist": x[:6].tolist(), "fixture": x[6:].tolist()}
    as_channels = {s: dict(zip(classifiers.WRENCH_CHANNELS, v, strict=True)) for s, v in as_sequences.items()}
    assert model.predict_readings(as_sequences) == model.predict_one(x)
    assert model.predict_readings(as_channels) == model.predict_one(x)


@pytest.mark.parametrize(
    ("readings", "message"),
    [
        ({"wrist": [0.0] * 6}, "no reading from sensor 'fixture'"),
        ({"wrist": [0.0] * 6, "fixture": [0.0] * 6, "camera": [1.0] * 6}, r"unknown sensor\(s\) \['camera'\]"),
        ({"wrist": [0.0] * 5, "fixture": [0.0] * 6}, "has 5 values"),
        ({"wrist": {"fx": 0.0}, "fixture": [0.0] * 6}, "no channel 'fy'"),
        ({"wrist": [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0], "fixture": [0.0] * 6}, "wrist.fz is not finite"),
        ({"wrist": ["x"] * 6, "fixture": [0.0] * 6}, "wrist.fx is not a number"),
    ],
)
def test_predict_readings_errors(models, readings, message: str) -> None:
    model, _ = models["dnn"]
    with pytest.raises(ClassifierInputError, match=message):
        model.predict_readings(readings)


def test_threshold_reads_only_the_moments(models) -> None:
    model, _ = models["threshold"]
    assert [model.input_spec.features[i] for i in model.columns_] == ["wrist.mx", "wrist.my", "fixture.mx", "fixture.my"]


def test_guard_protocol_attributes(models) -> None:
    model, _ = models["centering_dnn"]
    assert model.labels == ["+x", "+y", "-x", "-y", "insert"]  # classes_ order (sorted)
    assert model.input_spec.width == 12
    assert model.input_spec.to_json()["sensors"]["fixture"] == list(classifiers.WRENCH_CHANNELS)
    with pytest.raises(Exception, match="not fitted"):
        _ = classifiers.create("dnn").labels


def test_check_binding_against_the_cell(models) -> None:
    model, _ = models["centering_dnn"]
    assert isinstance(model, classifiers.GuardModel)
    classifiers.check_binding(model, sensors=["wrist", "fixture"], labels=["+x", "insert"], name="center")
    with pytest.raises(classifiers.ClassifierError, match="reads sensor 'fixture', which the cell does not have"):
        classifiers.check_binding(model, sensors=["wrist"], name="center")
    with pytest.raises(classifiers.ClassifierError, match=r"reads wrist\.mx, which sensor 'wrist' does not give"):
        classifiers.check_binding(model, sensors={"wrist": ["fx", "fy", "fz"], "fixture": classifiers.WRENCH_CHANNELS})
    with pytest.raises(classifiers.ClassifierError, match="compares classifier 'center' with 'x\\+', which is not one of its labels"):
        classifiers.check_binding(model, sensors=["wrist", "fixture"], labels=["x+"], name="center")
