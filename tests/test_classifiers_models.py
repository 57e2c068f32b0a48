"""Model semantics: threshold boxes of eq. 7 and their tie rule; DNN training (eq. 8-13), determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import classifiers
from classifiers.dnn import CENTERING_ACTIONS, TABLE1_PATTERN
from classifiers.synthetic import error_position_wrenches


def test_threshold_limits_are_mu_plus_minus_sigma_of_mx_my_per_class() -> None:
    X, y, features = error_position_wrenches(30, sensors=("wrist",), seed=5)
    model = classifiers.create("threshold", features=features).fit(X, y)
    low, high = model.limits_
    mx, my = features.index("wrist.mx"), features.index("wrist.my")
    for c in range(8):
        rows = X[y == c][:, [mx, my]]
        np.testing.assert_allclose(low[c], rows.mean(0) - rows.std(0))
        np.testing.assert_allclose(high[c], rows.mean(0) + rows.std(0))


def test_threshold_single_row_path_agrees_with_the_batch_path() -> None:
    X, y, features = error_position_wrenches(40, sensors=("wrist", "fixture"), seed=9)
    model = classifiers.create("threshold", features=features).fit(X, y)
    rng = np.random.default_rng(1)
    rows = np.vstack([X, X + rng.normal(0, 0.05, X.shape), rng.normal(0, 1, (50, X.shape[1]))])
    proba = model.predict_proba(rows)
    for row, p in zip(rows, proba, strict=True):
        label, conf = model.predict_one(row)
        assert label == model.classes_[int(np.argmax(p))]
        assert conf == pytest.approx(float(p.max()), rel=1e-12)


def _two_boxes():
    # Class "a" around (0, 0) with sigma 1, class "b" around (1, 0) with sigma 1 (Mx, My).
    X = np.array([[-1.0, -1.0], [1.0, 1.0], [0.0, 2.0], [2.0, -2.0]])
    y = np.array(["a", "a", "b", "b"])
    return classifiers.create("threshold", features=("wrist.mx", "wrist.my")).fit(X, y)


def test_threshold_one_box_contains_the_sample() -> None:
    model = _two_boxes()
    assert model.predict_one(np.array([-0.9, -0.9])) == ("a", 1.0)
    assert model.predict_one(np.array([1.9, 1.9]))[0] == "b"


def test_threshold_several_boxes_nearest_centre_wins() -> None:
    model = _two_boxes()
    label, p = model.predict_one(np.array([0.3, 0.0]))  # inside both; nearer a's centre
    assert label == "a" and 0.5 < p < 1.0
    assert model.predict_one(np.array([0.7, 0.0]))[0] == "b"


def test_threshold_no_box_nearest_centre_wins() -> None:
    model = _two_boxes()
    assert model.predict_one(np.array([-5.0, 0.0]))[0] == "a"
    assert model.predict_one(np.array([6.0, 0.1]))[0] == "b"


def test_threshold_equal_distance_goes_to_first_class() -> None:
    X = np.array([[-1.0], [1.0], [3.0], [5.0]])
    model = classifiers.create("threshold", channels=None).fit(X, ["a", "a", "b", "b"])
    assert model.predict_one(np.array([2.0]))[0] == "a"
    assert model.predict(np.array([[2.0]]))[0] == "a"


def test_threshold_zero_spread_class_is_a_point_box() -> None:
    X = np.array([[0.0], [0.0], [5.0], [7.0]])
    model = classifiers.create("threshold", channels=None).fit(X, [0, 0, 1, 1])
    assert model.predict_one(np.array([0.0])) == (0, 1.0)
    assert model.predict_one(np.array([6.0]))[0] == 1
    assert np.isfinite(model.predict_proba(np.array([[0.1], [100.0]]))).all()


def test_dnn_architecture_is_12_24_48_48_24_8_tanh() -> None:
    X, y, features = error_position_wrenches(5)
    model = classifiers.create("dnn", epochs=1, features=features).fit(X, y)
    assert [W.shape for W, _ in model.layers_] == [(12, 24), (24, 48), (48, 48), (48, 24), (24, 8)]
    assert [type(m).__name__ for m in model.network_][:2] == ["Linear", "Tanh"]
    X1, _, f1 = error_position_wrenches(5, sensors=("wrist",))
    assert classifiers.create("dnn", epochs=1, features=f1).fit(X1, y).layers_[0][0].shape == (6, 24)


def test_dnn_standardises_with_training_mean_and_std() -> None:
    X, y, features = error_position_wrenches(5)
    model = classifiers.create("dnn", epochs=1, features=features).fit(X, y)
    np.testing.assert_allclose(model.mean_, X.mean(0))
    np.testing.assert_allclose(model.scale_, X.std(0))


def test_dnn_is_deterministic_with_a_seed_and_restores_torch_threads() -> None:
    X, y, features = error_position_wrenches(10)
    threads = torch.get_num_threads()
    a = classifiers.create("dnn", epochs=4, random_state=7, features=features).fit(X, y)
    b = classifiers.create("dnn", epochs=4, random_state=7, features=features).fit(X, y)
    c = classifiers.create("dnn", epochs=4, random_state=8, features=features).fit(X, y)
    assert torch.get_num_threads() == threads
    np.testing.assert_array_equal(a.predict_proba(X), b.predict_proba(X))
    assert not np.array_equal(a.predict_proba(X), c.predict_proba(X))


def test_dnn_learns_and_records_history_on_eval_set() -> None:
    X, y, features = error_position_wrenches(30, moment_noise_nm=0.005, seed=1)
    Xv, yv, _ = error_position_wrenches(10, moment_noise_nm=0.005, seed=2)
    model = classifiers.create("dnn", epochs=40, learning_rate=0.01, features=features).fit(X, y, eval_set=(Xv, yv))
    h = model.history_
    assert len(h["train_accuracy"]) == len(h["val_accuracy"]) == 40
    assert h["train_loss"][-1] < h["train_loss"][0]
    assert h["val_accuracy"][-1] > 0.8


def test_dnn_validation_fraction_holds_rows_out() -> None:
    X, y, features = error_position_wrenches(10)
    model = classifiers.create("dnn", epochs=2, validation_fraction=0.3, features=features).fit(X, y)
    assert len(model.history_["val_accuracy"]) == 2
    assert not np.allclose(model.mean_, X.mean(0))  # scaling learnt from the 70% only


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"activation": "sigmoid"}, "activation"),
        ({"hidden_layer_sizes": ()}, "hidden_layer_sizes"),
        ({"epochs": 0}, "epochs"),
        ({"learning_rate": 0}, "learning_rate"),
        ({"validation_fraction": 1.0}, "validation_fraction"),
    ],
)
def test_dnn_bad_parameters(params, message: str) -> None:
    X, y, features = error_position_wrenches(3)
    with pytest.raises(ValueError, match=message):
        classifiers.create("dnn", features=features, **params).fit(X, y)


def test_centering_actions_map_to_table_1() -> None:
    assert CENTERING_ACTIONS == ("+x", "-x", "-y", "+y", "insert")
    assert TABLE1_PATTERN == {"+x": 1, "-x": 2, "-y": 3, "+y": 4, "insert": 5}
    X, y, features = error_position_wrenches(8, labels=CENTERING_ACTIONS, moment_noise_nm=0.005)
    model = classifiers.create("centering_dnn", epochs=30, learning_rate=0.01, features=features).fit(X, y)
    assert set(model.labels) == set(CENTERING_ACTIONS)
    assert model.score(X, y) > 0.8
