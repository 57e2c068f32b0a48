"""The numpy inference paths agree with the torch / scikit-learn models they were compiled from."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from sklearn.neighbors import KNeighborsClassifier as SkKNN

import classifiers
from classifiers.synthetic import error_position_wrenches


@pytest.fixture(scope="module")
def data():
    X, y, features = error_position_wrenches(25, seed=11)
    X_test, _, _ = error_position_wrenches(10, seed=12)
    return X, y, features, X_test


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_numpy_dnn_equals_torch(data, activation: str) -> None:
    X, y, features, X_test = data
    model = classifiers.create("dnn", epochs=15, activation=activation, features=features).fit(X, y)
    net = model.network_.eval()
    with torch.no_grad():
        z = (X_test - model.mean_) / model.scale_
        torch_proba = torch.softmax(net(torch.from_numpy(z.astype(np.float32))), dim=1).numpy()
    ours = model.predict_proba(X_test)
    np.testing.assert_allclose(ours, torch_proba, atol=2e-6)
    np.testing.assert_array_equal(model.classes_[ours.argmax(1)], model.classes_[torch_proba.argmax(1)])
    assert [model.predict_one(x)[0] for x in X_test] == list(model.classes_[torch_proba.argmax(1)])


@pytest.mark.parametrize("name", ["random_forest", "decision_tree"])
def test_flat_trees_equal_sklearn(data, name: str) -> None:
    X, y, features, X_test = data
    model = classifiers.create(name, features=features).fit(X, y)
    sk = model.estimator_
    # The stored probabilities are the class fractions of the leaves, exactly sklearn's.
    np.testing.assert_allclose(model.predict_proba(X_test), sk.predict_proba(X_test), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(model.predict(X_test), sk.predict(X_test))
    np.testing.assert_array_equal([model.predict_one(x)[0] for x in X_test], sk.predict(X_test))


def test_flat_forest_handles_thresholds_at_float32_boundaries(data) -> None:
    # sklearn compares float32 inputs: a value between a float32 and the float64 threshold must
    # go the same way in both.
    X, y, features, _ = data
    model = classifiers.create("random_forest", n_estimators=5, features=features).fit(X, y)
    thr = model.tree_arrays_["threshold"]
    feat = model.tree_arrays_["feature"]
    split = np.flatnonzero(np.isfinite(thr))[:20]
    probes = np.repeat(X[:1], len(split), axis=0)
    probes[np.arange(len(split)), feat[split]] = thr[split] + 1e-12
    np.testing.assert_allclose(model.predict_proba(probes), model.estimator_.predict_proba(probes), atol=1e-12)


def test_mlp_equals_sklearn(data) -> None:
    X, y, features, X_test = data
    model = classifiers.create("mlp", max_iter=50, features=features).fit(X, y)
    sk_proba = model.estimator_.predict_proba(model._apply_scaling(X_test))
    np.testing.assert_allclose(model.predict_proba(X_test), sk_proba, atol=1e-10)


def test_binary_mlp_equals_sklearn(data) -> None:
    X, y, features, X_test = data
    keep = y < 2
    model = classifiers.create("mlp", max_iter=50, features=features).fit(X[keep], y[keep])
    assert model.layers_[-1][0].shape[1] == 1
    np.testing.assert_allclose(
        model.predict_proba(X_test), model.estimator_.predict_proba(model._apply_scaling(X_test)), atol=1e-10
    )


@pytest.mark.parametrize("weights", ["uniform", "distance"])
def test_knn_equals_sklearn(data, weights: str) -> None:
    X, y, features, X_test = data
    model = classifiers.create("knn", weights=weights, features=features).fit(X, y)
    sk = SkKNN(n_neighbors=5, weights=weights, algorithm="brute").fit(model._apply_scaling(X), y)
    np.testing.assert_allclose(model.predict_proba(X_test), sk.predict_proba(model._apply_scaling(X_test)), atol=1e-9)
    np.testing.assert_array_equal([model.predict_one(x)[0] for x in X_test], sk.predict(model._apply_scaling(X_test)))


def test_knn_single_row_breaks_distance_ties_like_the_batch_path() -> None:
    X = np.array([[0.0], [1.0], [-1.0], [1.0], [-1.0], [2.0]])
    y = np.array([0, 1, 0, 1, 0, 1])
    model = classifiers.create("knn", n_neighbors=2, standardize=False).fit(X, y)
    for x in ([0.0], [0.5], [-0.5], [1.5]):
        label, p = model.predict_one(np.array(x))
        proba = model.predict_proba(np.array([x]))[0]
        assert label == model.classes_[proba.argmax()] and p == proba.max()
